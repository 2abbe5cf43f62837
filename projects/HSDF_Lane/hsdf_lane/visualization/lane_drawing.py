# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Drawing 3D lanes on the camera image with OpenCV (the image panel of the lane figures).

Lanes are ground-frame polylines (x right, y forward, z up; ``docs/inference_and_visualization.md``).
They are projected with :func:`~projects.HSDF_Lane.hsdf_lane.structures.project_to_image`,
the model's own camera model (``K`` of the image that is drawn on, ``ground2cam``), and drawn
with ``cv2.polylines``; the parts behind the camera (depth <= ``min_depth``) are cut out.
"""
from typing import List, Optional, Sequence, Tuple

import cv2
import numpy as np
from matplotlib import colormaps

from ..structures.camera_frames import project_to_image, scale_intrinsic

#: Colour of GT lanes in every panel (the paper's figures draw GT in red, dashed).
GT_COLOR = (255, 0, 0)
#: Colour of predictions when they are not coloured by category or instance (the paper's blue).
PRED_COLOR = (51, 102, 255)
#: OpenLane category ids in the order of the category palette.
_CATEGORY_ORDER = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 20, 21)


def lane_color(index: int, label: Optional[int], color_by: str) -> Tuple[int, int, int]:
    """RGB colour of a predicted lane.

    Args:
        index (int): position of the lane in its sample.
        label (int, optional): OpenLane category id.
        color_by (str): ``'category'`` (tab20 over the OpenLane ids), ``'instance'`` (tab10
            over the lane index) or ``'single'`` (:data:`PRED_COLOR`).

    Returns:
        tuple[int, int, int]: RGB in 0..255.
    """
    if color_by == 'single':
        return PRED_COLOR
    if color_by == 'instance':
        rgba = colormaps['tab10'](index % 10)
    elif color_by == 'category':
        slot = _CATEGORY_ORDER.index(label) if label in _CATEGORY_ORDER else 0
        rgba = colormaps['tab20'](slot % 20)
    else:
        raise ValueError(f"color_by must be 'category', 'instance' or 'single', got {color_by!r}")
    return tuple(int(round(255 * c)) for c in rgba[:3])


def intrinsic_for_image(metainfo: dict, image_shape: Sequence[int]) -> np.ndarray:
    """K (3, 3) of an image of ``image_shape`` (H, W) showing the frame of ``metainfo``.

    The original image uses ``ori_intrinsic`` when the sample has it; any other size gets the
    network-input ``intrinsic`` rescaled from ``img_shape`` (what ``LaneResize`` does).

    Args:
        metainfo (dict): sample metainfo with ``intrinsic`` and ``img_shape`` (and optionally
            ``ori_intrinsic`` / ``ori_shape``).
        image_shape (Sequence[int]): (H, W[, C]) of the image drawn on.

    Returns:
        np.ndarray: (3, 3) float64.
    """
    height, width = int(image_shape[0]), int(image_shape[1])
    ori_shape = metainfo.get('ori_shape')
    if metainfo.get('ori_intrinsic') is not None and ori_shape is not None and \
            tuple(ori_shape[:2]) == (height, width):
        return np.asarray(metainfo['ori_intrinsic'], np.float64)
    for key in ('intrinsic', 'img_shape'):
        if key not in metainfo:
            raise KeyError(f'the data sample metainfo has no {key!r}: cannot project lanes')
    net_h, net_w = metainfo['img_shape'][:2]
    return scale_intrinsic(metainfo['intrinsic'], width / net_w, height / net_h)


def project_lane(points: np.ndarray, intrinsic: np.ndarray, ground2cam: np.ndarray,
                 min_depth: float = 0.5) -> List[np.ndarray]:
    """Project a ground-frame polyline to the image, split where it leaves the front half space.

    Args:
        points (np.ndarray): (n, 3) ground-frame points.
        intrinsic (np.ndarray): (3, 3) K of the image.
        ground2cam (np.ndarray): (4, 4) ground -> OpenCV camera.
        min_depth (float): points closer than this (camera z, metres) are dropped.

    Returns:
        list[np.ndarray]: runs of consecutive visible points, each (m, 2) float64 pixels (u, v).
    """
    points = np.asarray(points, np.float64).reshape(-1, 3)
    if points.shape[0] == 0:
        return []
    uv, depth = project_to_image(points, intrinsic, ground2cam)
    visible = depth > min_depth
    runs, start = [], None
    for idx, flag in enumerate(np.append(visible, False)):
        if flag and start is None:
            start = idx
        elif not flag and start is not None:
            runs.append(uv[start:idx])
            start = None
    return runs


def _dashes(run: np.ndarray, dash: float) -> List[np.ndarray]:
    """Cut a pixel polyline into alternating on/off pieces of ``dash`` pixels (the on ones)."""
    step = np.linalg.norm(np.diff(run, axis=0), axis=1)
    arc = np.concatenate(([0.0], np.cumsum(step)))
    if arc[-1] <= dash:
        return [run]
    samples = np.arange(0.0, arc[-1], dash / 4.0)
    dense = np.stack([np.interp(samples, arc, run[:, k]) for k in range(2)], axis=1)
    phase = (samples // dash).astype(int) % 2 == 0
    pieces, start = [], None
    for idx, flag in enumerate(np.append(phase, False)):
        if flag and start is None:
            start = idx
        elif not flag and start is not None:
            if idx - start > 1:
                pieces.append(dense[start:idx])
            start = None
    return pieces


def draw_lanes_on_image(image: np.ndarray,
                        lanes: Sequence[np.ndarray],
                        intrinsic: np.ndarray,
                        ground2cam: np.ndarray,
                        colors: Sequence[Tuple[int, int, int]],
                        thickness: int = 3,
                        dash: Optional[float] = None) -> np.ndarray:
    """Draw ground-frame lanes on a copy of ``image`` with ``cv2.polylines``.

    Args:
        image (np.ndarray): (H, W, 3) uint8 image (any channel order; ``colors`` use it too).
        lanes (Sequence[np.ndarray]): per lane (n_i, 3) ground-frame points.
        intrinsic (np.ndarray): (3, 3) K of ``image``.
        ground2cam (np.ndarray): (4, 4) ground -> OpenCV camera.
        colors (Sequence[tuple]): one colour per lane.
        thickness (int): line width in pixels.
        dash (float, optional): draw dashed lines with dashes of this many pixels.

    Returns:
        np.ndarray: (H, W, 3) uint8, the drawn copy.
    """
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f'image must be an (H, W, 3) uint8 array, got {image.shape} {image.dtype}')
    canvas = np.ascontiguousarray(image).copy()
    for points, color in zip(lanes, colors):
        for run in project_lane(points, intrinsic, ground2cam):
            pieces = _dashes(run, dash) if dash else [run]
            for piece in pieces:
                if piece.shape[0] < 2 or not np.all(np.abs(piece) < 1e6):
                    continue
                polyline = np.round(piece).astype(np.int32).reshape(-1, 1, 2)
                cv2.polylines(canvas, [polyline], False, tuple(int(c) for c in color),
                              thickness=thickness, lineType=cv2.LINE_AA)
    return canvas
