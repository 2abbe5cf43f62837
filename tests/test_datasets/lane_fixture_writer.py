# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Write tiny OpenLane / Apollo-Sim folders with hand-known geometry for the dataset tests."""
import json
import os
import os.path as osp
from typing import List, Optional, Sequence

import cv2
import numpy as np

from projects.HSDF_Lane.hsdf_lane.structures.camera_frames import ground_to_openlane_lane

BEV_GRID = dict(forward_range=(3., 103.), lateral_range=(-12., 12.), resolution=0.5)
IMAGE_SIZE = (32, 48)
#: K of the tiny fixture image (h, w) = IMAGE_SIZE.
INTRINSIC = np.array([[40., 0., 24.], [0., 40., 16.], [0., 0., 1.]])


def waymo_extrinsic(height: float = 1.6, pitch: float = 0.02, forward: float = 1.5) -> np.ndarray:
    """Waymo camera -> vehicle (4, 4): camera ``height`` above the origin, pitched down."""
    cos, sin = np.cos(pitch), np.sin(pitch)
    extrinsic = np.eye(4)
    extrinsic[:3, :3] = [[cos, 0., sin], [0., 1., 0.], [-sin, 0., cos]]
    extrinsic[:3, 3] = [forward, 0.02, height]
    return extrinsic


def straight_lane(x: float,
                  y_start: float,
                  y_end: float,
                  num: int = 12,
                  z: float = -0.3) -> np.ndarray:
    """(num, 3) ground-frame points of a straight lane at lateral ``x``."""
    y = np.linspace(y_start, y_end, num)
    return np.stack([np.full(num, x), y, np.full(num, z)], axis=1)


def default_lanes() -> List[dict]:
    """Two lanes: a white-dash one (category 1) and a right curb (21), half of it invisible."""
    curb_vis = np.r_[np.ones(6), np.zeros(6)]
    return [
        dict(points=straight_lane(-1.7, 5., 60.), visibility=np.ones(12), category=1),
        dict(points=straight_lane(5.3, 4., 50.), visibility=curb_vis, category=21)
    ]


def openlane_json(file_path: str,
                  lanes: Sequence[dict],
                  extrinsic: np.ndarray,
                  intrinsic: np.ndarray = INTRINSIC) -> dict:
    """The annotation JSON of a frame whose lanes are given in the ground frame."""
    lane_lines = []
    for lane in lanes:
        xyz = ground_to_openlane_lane(lane['points'], extrinsic)
        lane_lines.append(
            dict(xyz=xyz.tolist(),
                 visibility=np.asarray(lane['visibility']).tolist(),
                 category=lane['category'],
                 attribute=0,
                 track_id=1,
                 uv=[[0.0], [0.0]]))
    return dict(file_path=file_path,
                intrinsic=intrinsic.tolist(),
                extrinsic=extrinsic.tolist(),
                lane_lines=lane_lines)


def write_image(path: str, size: Sequence[int] = IMAGE_SIZE) -> None:
    """A small PNG-encoded image with a known gradient (saved under ``path``)."""
    os.makedirs(osp.dirname(path), exist_ok=True)
    rows = np.arange(size[0], dtype=np.uint8)[:, None]
    img = np.stack([
        np.broadcast_to(rows * 3, size),
        np.full(size, 100, np.uint8),
        np.full(size, 200, np.uint8)
    ],
                   axis=2)
    ok, data = cv2.imencode('.png', np.ascontiguousarray(img))
    assert ok
    with open(path, 'wb') as handle:
        handle.write(data.tobytes())


def height_map(fill: float = -0.3) -> np.ndarray:
    """(2, 200, 48) float64 height map: rows >= 100 valid at ``fill`` metres."""
    array = np.zeros((2, 200, 48))
    array[0, 100:] = fill
    array[1, 100:] = 1.0
    return array


def write_openlane_frame(root: str,
                         split: str,
                         segment: str,
                         timestamp: str,
                         lanes: Optional[Sequence[dict]] = None,
                         extrinsic: Optional[np.ndarray] = None,
                         version: str = 'lane3d_1000',
                         annotation: Optional[dict] = None,
                         with_image: bool = True,
                         heights: Optional[np.ndarray] = None,
                         with_height_map: bool = True) -> str:
    """Write image, annotation JSON and height map of one OpenLane frame.

    Returns:
        str: the frame's ``<split>/<segment>/<timestamp>.jpg``.
    """
    file_path = f'{split}/{segment}/{timestamp}.jpg'
    if annotation is None:
        annotation = openlane_json(file_path,
                                   default_lanes() if lanes is None else lanes,
                                   waymo_extrinsic() if extrinsic is None else extrinsic)
    json_path = osp.join(root, version, split, segment, f'{timestamp}.json')
    os.makedirs(osp.dirname(json_path), exist_ok=True)
    with open(json_path, 'w') as handle:
        json.dump(annotation, handle)
    if with_image:
        write_image(osp.join(root, 'images', file_path))
    if with_height_map:
        npy = osp.join(root, f'heightmap_{split}', segment, f'{timestamp}.npy')
        os.makedirs(osp.dirname(npy), exist_ok=True)
        np.save(npy, height_map() if heights is None else heights)
    return file_path


def apollo_record(raw_file: str, cam_height: float = 1.7, cam_pitch: float = 0.05) -> dict:
    """One Apollo-Sim JSONL record with two ground-frame lanes."""
    lanes = [straight_lane(-1.8, 5., 60., z=0.0), straight_lane(1.8, 5., 40., num=6, z=0.1)]
    return dict(raw_file=raw_file,
                cam_height=cam_height,
                cam_pitch=cam_pitch,
                laneLines=[lane.tolist() for lane in lanes],
                laneLines_visibility=[[1.0] * 12, [1.0, 1.0, 1.0, 1.0, 0.0, 0.0]],
                centerLines=[],
                centerLines_visibility=[])


def write_apollo_frame(root: str,
                       raw_file: str,
                       with_image: bool = True,
                       heights: Optional[np.ndarray] = None) -> None:
    """Write the image and the height map ``map/<folder>/<id>.npy`` of one Apollo frame."""
    if with_image:
        write_image(osp.join(root, raw_file))
    folder, name = raw_file.split('/')[-2:]
    npy = osp.join(root, 'map', folder, name.replace('.jpg', '.npy'))
    os.makedirs(osp.dirname(npy), exist_ok=True)
    np.save(npy, (height_map() if heights is None else heights).astype(np.float32))


def write_jsonl(path: str, records: Sequence) -> None:
    """Write records (dicts, or raw strings for malformed lines) one per line."""
    os.makedirs(osp.dirname(path), exist_ok=True)
    with open(path, 'w') as handle:
        for record in records:
            handle.write((record if isinstance(record, str) else json.dumps(record)) + '\n')
