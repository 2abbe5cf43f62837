# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Parsing and validation of OpenLane / Apollo-Sim lane annotations.

Shared by the datasets (scan mode) and the info-file converters, so both accept and reject
exactly the same frames. Every problem raises :class:`LaneDataError` whose message starts with
the file (and JSONL line) and names the offending field.

One parsed frame (a *raw info*, the unit stored in the info files) holds ground-frame lanes in
a packed form, one array for all points of the frame, which keeps the info file and mmengine's
serialised ``data_list`` small and fast:

* ``file_path`` (str): evaluation join key (OpenLane ``<split>/<segment>/<ts>.jpg``, Apollo
  ``raw_file``); ``img_path`` and ``height_map_path`` (str): relative to the dataset's image and
  height-map prefixes; ``segment``, ``timestamp`` (str).
* ``intrinsic`` (3, 3) float64 K of the original image; ``ground2cam`` (4, 4) float64;
  ``extrinsic`` (4, 4) float64 (OpenLane only, the raw Waymo camera -> vehicle matrix).
* ``lane_points_packed`` (M, 3) float32 ground-frame points (x right, y forward, z up) of all
  lanes, ``lane_visibility_packed`` (M,) float32, ``lane_point_counts`` (N,) int64,
  ``lane_labels`` (N,) int64 raw category ids.

:func:`unpack_lanes` turns the packed arrays into the per-lane lists the pipeline reads.
"""
import json
import os.path as osp
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from ..structures.camera_frames import (apollo_ground2cam, check_rigid, openlane_ground2cam,
                                        openlane_lane_to_ground)

#: The 14 annotated OpenLane categories (docs/data_preparation.md "OpenLane"), id -> name.
OPENLANE_CATEGORIES = {
    1: 'white-dash',
    2: 'white-solid',
    3: 'double-white-dash',
    4: 'double-white-solid',
    5: 'white-ldash-rsolid',
    6: 'white-lsolid-rdash',
    7: 'yellow-dash',
    8: 'yellow-solid',
    9: 'double-yellow-dash',
    10: 'double-yellow-solid',
    11: 'yellow-ldash-rsolid',
    12: 'yellow-lsolid-rdash',
    20: 'left-curbside',
    21: 'right-curbside'
}
#: Id 0 is the spec's ``unkown`` (sic) category: accepted and kept as label 0.
OPENLANE_UNKNOWN_CATEGORY = 0
#: ``merge_curb_categories``: right curb (21) becomes left curb (20), as PersFormer/LATR do.
CURB_MERGE_SOURCE, CURB_MERGE_TARGET = 21, 20

#: Apollo-Sim has one lane-line class; its lanes get this label.
APOLLO_LANE_CATEGORY = 1
#: Fixed Apollo-Sim intrinsics of the 1920 x 1080 images (docs/frames_and_cameras.md "Apollo-Sim").
APOLLO_INTRINSIC = np.array([[2015., 0., 960.], [0., 2015., 540.], [0., 0., 1.]])

#: Version of the raw-info layout written into info files (``metainfo['info_version']``).
INFO_VERSION = 1


class LaneDataError(ValueError):
    """A frame whose annotation or files are invalid; the message names the file and field."""


class LaneFileMissingError(LaneDataError, FileNotFoundError):
    """A file a frame names does not exist (also a ``FileNotFoundError``)."""


def check_intrinsic(value: Any, source: str) -> np.ndarray:
    """Validate a camera matrix K.

    Args:
        value: the JSON value, expected (3, 3) numeric.
        source (str): file (and line) used in the error message.

    Returns:
        np.ndarray: (3, 3) float64 K with finite entries, positive focal lengths and
        last row (0, 0, 1).
    """
    try:
        intrinsic = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise LaneDataError(f'{source}: field "intrinsic" is not a numeric 3x3 matrix') from None
    if intrinsic.shape != (3, 3):
        raise LaneDataError(f'{source}: field "intrinsic" must have shape (3, 3), '
                            f'got {intrinsic.shape}')
    if not np.all(np.isfinite(intrinsic)):
        raise LaneDataError(f'{source}: field "intrinsic" contains NaN or inf values')
    if intrinsic[0, 0] <= 0 or intrinsic[1, 1] <= 0 or abs(np.linalg.det(intrinsic)) < 1e-9:
        raise LaneDataError(f'{source}: field "intrinsic" is singular or has a non-positive '
                            f'focal length (fx={intrinsic[0, 0]}, fy={intrinsic[1, 1]})')
    if not np.allclose(intrinsic[2], [0., 0., 1.]):
        raise LaneDataError(f'{source}: field "intrinsic" must have last row [0, 0, 1], got '
                            f'{intrinsic[2].tolist()}')
    return intrinsic


def _check_extrinsic(value: Any, source: str) -> np.ndarray:
    """Validate the OpenLane extrinsic (4, 4) rigid transform; LaneDataError otherwise."""
    try:
        return check_rigid(value, 'extrinsic')
    except ValueError as err:
        raise LaneDataError(f'{source}: field "extrinsic": {err}') from None


def _numeric_array(value: Any, source: str, field: str) -> np.ndarray:
    """Float64 array of a JSON value, LaneDataError naming ``field`` for ragged/non-numeric."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise LaneDataError(f'{source}: field "{field}" is not a numeric array') from None
    if not np.all(np.isfinite(array)):
        raise LaneDataError(f'{source}: field "{field}" contains NaN or inf values')
    return array


def _check_visibility(value: Any, num_points: int, source: str, field: str) -> np.ndarray:
    """Visibility array of ``num_points`` entries in [0, 1]."""
    visibility = _numeric_array(value, source, field).reshape(-1)
    if visibility.shape[0] != num_points:
        raise LaneDataError(f'{source}: field "{field}" has {visibility.shape[0]} entries '
                            f'for {num_points} points')
    if np.any((visibility < 0) | (visibility > 1)):
        raise LaneDataError(f'{source}: field "{field}" has values outside [0, 1]')
    return visibility


def pack_lanes(points: Sequence[np.ndarray],
               visibility: Sequence[np.ndarray],
               labels: Sequence[int],
               drop_invisible_points: bool = False) -> Dict[str, Any]:
    """Pack per-lane arrays into the raw-info layout (see the module docstring).

    Args:
        points (Sequence[np.ndarray]): N arrays (n_i, 3), ground frame.
        visibility (Sequence[np.ndarray]): N arrays (n_i,).
        labels (Sequence[int]): N category ids.
        drop_invisible_points (bool): drop points with visibility <= 0 (the points the
            evaluator and the target generators never read). A lane without visible points is
            kept, with 0 points. Defaults to False.

    Returns:
        dict: ``lane_points_packed`` (M, 3) float32, ``lane_visibility_packed`` (M,) float32,
        ``lane_point_counts`` (N,) int64, ``lane_labels`` (N,) int64.
    """
    if drop_invisible_points:
        keep = [vis > 0 for vis in visibility]
        points = [pts[k] for pts, k in zip(points, keep)]
        visibility = [vis[k] for vis, k in zip(visibility, keep)]
    counts = np.array([len(pts) for pts in points], dtype=np.int64)
    if len(points):
        packed_points = np.concatenate(points).astype(np.float32).reshape(-1, 3)
        packed_vis = np.concatenate(visibility).astype(np.float32)
    else:
        packed_points = np.zeros((0, 3), np.float32)
        packed_vis = np.zeros((0, ), np.float32)
    return dict(lane_points_packed=packed_points,
                lane_visibility_packed=packed_vis,
                lane_point_counts=counts,
                lane_labels=np.asarray(labels, np.int64).reshape(-1))


def unpack_lanes(info: Dict[str, Any]) -> Dict[str, Any]:
    """Replace the packed lane arrays of ``info`` (in place) by per-lane lists.

    Args:
        info (dict): a raw info or data info holding the packed keys.

    Returns:
        dict: the same dict with ``lanes_3d`` (list of (n_i, 3) float32), ``lane_visibility``
        (list of (n_i,) float32) and ``lane_labels`` (N,) int64, packed keys removed.
    """
    points = info.pop('lane_points_packed')
    visibility = info.pop('lane_visibility_packed')
    splits = np.cumsum(info.pop('lane_point_counts'))[:-1]
    info['lanes_3d'] = np.split(points, splits) if len(info['lane_labels']) else []
    info['lane_visibility'] = (np.split(visibility, splits) if len(info['lane_labels']) else [])
    return info


def merge_curb_labels(labels: np.ndarray) -> np.ndarray:
    """Map right-curb (21) to left-curb (20) labels, returning a new (N,) int64 array."""
    labels = np.array(labels, dtype=np.int64)
    labels[labels == CURB_MERGE_SOURCE] = CURB_MERGE_TARGET
    return labels


def _split_frame_path(file_path: str, source: str) -> List[str]:
    """Components of ``<...>/<segment>/<name>.jpg``, LaneDataError when too short."""
    parts = file_path.replace('\\', '/').split('/')
    if len(parts) < 2 or not parts[-1]:
        raise LaneDataError(f'{source}: frame path "{file_path}" must look like '
                            '<folder>/<file>.jpg')
    return parts


def parse_openlane_annotation(data: Any,
                              source: str,
                              expected_file_path: Optional[str] = None,
                              drop_invisible_points: bool = False) -> Dict[str, Any]:
    """Validate one OpenLane annotation JSON and convert its lanes to the ground frame.

    Args:
        data: the decoded JSON object.
        source (str): the JSON file, used in error messages.
        expected_file_path (str, optional): ``<split>/<segment>/<ts>.jpg`` derived from the
            JSON's location; the ``file_path`` field must equal it.
        drop_invisible_points (bool): see :func:`pack_lanes`.

    Returns:
        dict: a raw info (module docstring); ``height_map_path`` is
        ``heightmap_<split>/<segment>/<ts>.npy``.
    """
    if not isinstance(data, dict):
        raise LaneDataError(f'{source}: the JSON root must be an object, got '
                            f'{type(data).__name__}')
    for field in ('file_path', 'intrinsic', 'extrinsic', 'lane_lines'):
        if field not in data:
            raise LaneDataError(f'{source}: missing field "{field}"')
    file_path = data['file_path']
    if not isinstance(file_path, str):
        raise LaneDataError(f'{source}: field "file_path" must be a string')
    if expected_file_path is not None and file_path != expected_file_path:
        raise LaneDataError(f'{source}: field "file_path" is "{file_path}" but the annotation '
                            f'location implies "{expected_file_path}"')
    parts = _split_frame_path(file_path, source)
    intrinsic = check_intrinsic(data['intrinsic'], source)
    extrinsic = _check_extrinsic(data['extrinsic'], source)
    lanes = data['lane_lines']
    if not isinstance(lanes, list):
        raise LaneDataError(f'{source}: field "lane_lines" must be a list')
    points, visibility, labels = [], [], []
    for index, lane in enumerate(lanes):
        prefix = f'lane_lines[{index}]'
        if not isinstance(lane, dict):
            raise LaneDataError(f'{source}: field "{prefix}" must be an object')
        for field in ('xyz', 'visibility', 'category'):
            if field not in lane:
                raise LaneDataError(f'{source}: missing field "{prefix}.{field}"')
        xyz = _numeric_array(lane['xyz'], source, f'{prefix}.xyz')
        if xyz.size == 0:
            xyz = xyz.reshape(3, 0)
        if xyz.ndim != 2 or xyz.shape[0] != 3:
            raise LaneDataError(f'{source}: field "{prefix}.xyz" must have shape (3, n), '
                                f'got {xyz.shape}')
        vis = _check_visibility(lane['visibility'], xyz.shape[1], source, f'{prefix}.visibility')
        category = lane['category']
        if (isinstance(category, bool) or not isinstance(category, (int, float))
                or category != int(category)):
            raise LaneDataError(f'{source}: field "{prefix}.category" must be an integer, '
                                f'got {category!r}')
        category = int(category)
        if category not in OPENLANE_CATEGORIES and category != OPENLANE_UNKNOWN_CATEGORY:
            raise LaneDataError(f'{source}: field "{prefix}.category" has unknown category '
                                f'{category}; valid ids are 0 and {sorted(OPENLANE_CATEGORIES)}')
        points.append(openlane_lane_to_ground(xyz, extrinsic))
        visibility.append(vis)
        labels.append(category)
    info = dict(file_path=file_path,
                img_path=file_path,
                height_map_path=osp.join(f'heightmap_{parts[0]}', *parts[1:-1],
                                         osp.splitext(parts[-1])[0] + '.npy'),
                segment=parts[-2],
                timestamp=osp.splitext(parts[-1])[0],
                intrinsic=intrinsic,
                extrinsic=extrinsic,
                ground2cam=openlane_ground2cam(extrinsic))
    info.update(pack_lanes(points, visibility, labels, drop_invisible_points))
    return info


def load_openlane_json(json_path: str,
                       expected_file_path: Optional[str] = None,
                       drop_invisible_points: bool = False) -> Dict[str, Any]:
    """Read and parse one OpenLane annotation file (see :func:`parse_openlane_annotation`).

    Args:
        json_path (str): path of the annotation JSON.
        expected_file_path (str, optional): the frame's ``<split>/<segment>/<ts>.jpg``.
        drop_invisible_points (bool): see :func:`pack_lanes`.

    Returns:
        dict: the raw info.
    """
    try:
        with open(json_path, 'r') as handle:
            data = json.load(handle)
    except FileNotFoundError:
        raise LaneDataError(f'{json_path}: annotation file does not exist') from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise LaneDataError(f'{json_path}: malformed JSON ({err})') from None
    return parse_openlane_annotation(data, json_path, expected_file_path, drop_invisible_points)


def _finite_scalar(record: dict, field: str, source: str) -> float:
    """A finite float field of an Apollo record."""
    value = record[field]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise LaneDataError(f'{source}: field "{field}" must be a finite number, got {value!r}')
    return float(value)


def parse_apollo_record(record: Any,
                        source: str,
                        drop_invisible_points: bool = False) -> Dict[str, Any]:
    """Validate one Apollo-Sim JSONL record (``laneline_label.json`` / split-file line).

    Args:
        record: the decoded JSON object of one line.
        source (str): ``<file>:<line>``, used in error messages.
        drop_invisible_points (bool): see :func:`pack_lanes`.

    Returns:
        dict: a raw info; ``img_path`` is ``raw_file``, ``height_map_path`` is
        ``<folder>/<id>.npy`` (relative to the ``map`` prefix), ``segment`` the image folder,
        ``timestamp`` the image id, plus ``cam_height`` and ``cam_pitch``.
    """
    if not isinstance(record, dict):
        raise LaneDataError(f'{source}: a record must be a JSON object, got '
                            f'{type(record).__name__}')
    for field in ('raw_file', 'cam_height', 'cam_pitch', 'laneLines', 'laneLines_visibility'):
        if field not in record:
            raise LaneDataError(f'{source}: missing field "{field}"')
    raw_file = record['raw_file']
    if not isinstance(raw_file, str):
        raise LaneDataError(f'{source}: field "raw_file" must be a string')
    parts = _split_frame_path(raw_file, source)
    cam_height = _finite_scalar(record, 'cam_height', source)
    cam_pitch = _finite_scalar(record, 'cam_pitch', source)
    lanes, lanes_vis = record['laneLines'], record['laneLines_visibility']
    if not isinstance(lanes, list) or not isinstance(lanes_vis, list):
        raise LaneDataError(f'{source}: fields "laneLines" and "laneLines_visibility" must be '
                            'lists')
    if len(lanes) != len(lanes_vis):
        raise LaneDataError(f'{source}: field "laneLines_visibility" has {len(lanes_vis)} '
                            f'entries for {len(lanes)} lanes')
    points, visibility = [], []
    for index, (lane, vis) in enumerate(zip(lanes, lanes_vis)):
        field = f'laneLines[{index}]'
        lane = _numeric_array(lane, source, field)
        if lane.size == 0:
            lane = lane.reshape(0, 3)
        if lane.ndim != 2 or lane.shape[1] != 3:
            raise LaneDataError(f'{source}: field "{field}" must have shape (n, 3), got '
                                f'{lane.shape}')
        points.append(lane)
        visibility.append(
            _check_visibility(vis, lane.shape[0], source, f'laneLines_visibility[{index}]'))
    info = dict(file_path=raw_file,
                img_path=raw_file,
                height_map_path=osp.join(parts[-2],
                                         osp.splitext(parts[-1])[0] + '.npy'),
                segment=parts[-2],
                timestamp=osp.splitext(parts[-1])[0],
                intrinsic=APOLLO_INTRINSIC.copy(),
                ground2cam=apollo_ground2cam(cam_height, cam_pitch),
                cam_height=cam_height,
                cam_pitch=cam_pitch)
    info.update(
        pack_lanes(points, visibility, [APOLLO_LANE_CATEGORY] * len(points), drop_invisible_points))
    return info


def parse_apollo_line(line: str,
                      source: str,
                      drop_invisible_points: bool = False) -> Dict[str, Any]:
    """Decode one JSONL line and parse it with :func:`parse_apollo_record`."""
    try:
        record = json.loads(line)
    except json.JSONDecodeError as err:
        raise LaneDataError(f'{source}: malformed JSON ({err})') from None
    return parse_apollo_record(record, source, drop_invisible_points)
