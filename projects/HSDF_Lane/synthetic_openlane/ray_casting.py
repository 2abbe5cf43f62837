# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Step 4a, ray casting: the road height field seen by each pixel, vectorised.

Each image column ``u`` back-projects to a plane through the camera. Inside that plane the camera
looks at the surface along lines of constant camera depth ``alpha`` (parallel to the camera's
y axis, nearly vertical). For a fan of depths, uniform in ``1 / alpha`` so that consecutive
samples are ``row_step`` pixels apart, the surface point of every (column, depth) pair is found by
a fixed-point iteration on the height field (start: the vehicle's tangent plane), and its image
row follows from the pinhole model. Scanning the samples from near to far, a row is covered by the
first sample that reaches it (the running minimum of the rows), which is exactly the first
ray/surface intersection: samples hidden behind a crest never reach a new row. Every pixel row is
then located between its two bracketing samples with one ``searchsorted`` over all columns at
once and the road coordinates are interpolated. Columns are cast at a stride and the buffers are
resized to full width (the road coordinates are smooth along rows).

No Python loop runs over pixels or samples: the cost is a few NumPy passes over
``columns x depths`` (about 192 x 190 for a 960 x 640 image) and over the pixels below the
horizon.
"""
from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np

from ..hsdf_lane_core.camera_frames import OPENCV_TO_WAYMO_CAM
from .frame_geometry import FrameGeometry
from .segment_sampling import SegmentScene

#: Direction to the light in road coordinates (along s, along d, up), for slope shading.
LIGHT_DIRECTION = np.array([0.35, 0.3, 0.89]) / np.linalg.norm([0.35, 0.3, 0.89])


@dataclass
class SurfaceBuffers:
    """Per-pixel surface attributes of rows ``top .. H - 1``.

    Args:
        top (int): first image row covered by the buffers (rows above are all sky).
        station (np.ndarray): (H - top, W) float32 arc length ``s`` of the visible surface.
        offset (np.ndarray): (H - top, W) float32 lateral offset ``d``.
        depth (np.ndarray): (H - top, W) float32 OpenCV camera depth (m).
        shade (np.ndarray): (H - top, W) float32 slope-shading factor (1 on flat road).
        sky (np.ndarray): (H - top, W) bool, True where no surface is hit within range.
        horizon (np.ndarray): (W,) float32 row of the map horizon per column.
    """

    top: int
    station: np.ndarray
    offset: np.ndarray
    depth: np.ndarray
    shade: np.ndarray
    sky: np.ndarray
    horizon: np.ndarray


def _surface_samples(scene: SegmentScene, geom: FrameGeometry, columns: np.ndarray,
                     depths: np.ndarray):
    """Surface points of every (column, depth) pair: rows, ``s``, ``d`` and shade, (C, K)."""
    road, intrinsic = scene.road, geom.intrinsic
    fx, fy, cx, cy = intrinsic[0, 0], intrinsic[1, 1], intrinsic[0, 2], intrinsic[1, 2]
    # Samples are computed in float32: map coordinates stay within a few km of the origin.
    depth = depths.astype(np.float32)[None, :]
    lateral = depth * ((columns - cx) / fx).astype(np.float32)[:, None]
    rotation = geom.opencv_to_map[:3, :3].astype(np.float32)
    position = (geom.opencv_to_map[:3, 3]).astype(np.float32)
    to_vehicle = (scene.extrinsic[:3, :3] @ OPENCV_TO_WAYMO_CAM).astype(np.float32)
    height = np.float32(scene.extrinsic[2, 3])
    # Start on the vehicle's tangent plane (vehicle z = 0).
    cam_y = -(height + to_vehicle[2, 0] * lateral + to_vehicle[2, 2] * depth) / to_vehicle[2, 1]
    base = [rotation[i, 0] * lateral + rotation[i, 2] * depth + position[i] for i in range(3)]
    ray = rotation[:, 1]
    sub = (slice(None, None, 4), slice(None, None, 8))
    s_coarse = road.coarse_station(base[0][sub] + cam_y[sub] * ray[0],
                                   base[1][sub] + cam_y[sub] * ray[1], geom.station - 40.0,
                                   geom.station + 1.6 * depths[-1] + 60.0, 4.0)
    s = cv2.resize(s_coarse.astype(np.float32), (len(depths), len(columns)),
                   interpolation=cv2.INTER_LINEAR)
    for iteration in range(2):
        x = base[0] + cam_y * ray[0]
        y = base[1] + cam_y * ray[1]
        s, d = road.world_to_road(x,
                                  y,
                                  s,
                                  iterations=3 if iteration == 0 else 1,
                                  final_offset=False)
        surface = road.surface_height(s, d)
        cam_y = cam_y - (base[2] + cam_y * ray[2] - surface) / ray[2]
    rows = cy + fy * cam_y / depth
    slope_s, slope_d = road.surface_slopes(s, d)
    normal_z = 1.0 / np.sqrt(1.0 + slope_s * slope_s + slope_d * slope_d)
    shade = normal_z * (LIGHT_DIRECTION[2] - slope_s * LIGHT_DIRECTION[0] -
                        slope_d * LIGHT_DIRECTION[1]) / LIGHT_DIRECTION[2]
    return rows, s, d, np.clip(shade, 0.2, 1.4)


def _nearest_depth(scene: SegmentScene, geom: FrameGeometry) -> float:
    """Camera depth a little nearer than where the bottom image corners meet the road plane."""
    width, height = scene.image_size
    intrinsic = geom.intrinsic
    corners = np.array([[0.0, width - 1.0], [height - 1.0, height - 1.0], [1.0, 1.0]])
    rays = np.linalg.inv(intrinsic) @ corners
    vertical = (scene.extrinsic[:3, :3] @ OPENCV_TO_WAYMO_CAM)[2] @ rays
    if np.any(vertical >= 0):
        raise ValueError(f'segment {scene.name}: the bottom image row does not see the road '
                         '(camera pitched too far up); check camera_pitch_range')
    return float(0.85 * np.min(scene.extrinsic[2, 3] / -vertical))


def horizon_rows(geom: FrameGeometry, width: int) -> np.ndarray:
    """(W,) image row where each column sees the horizontal direction of the map frame."""
    intrinsic, rotation = geom.intrinsic, geom.opencv_to_map[:3, :3]
    columns = (np.arange(width) - intrinsic[0, 2]) / intrinsic[0, 0]
    vertical = rotation[2, 0] * columns + rotation[2, 2]
    return (intrinsic[1, 2] - intrinsic[1, 1] * vertical / rotation[2, 1]).astype(np.float32)


def _row_lookup(rows: np.ndarray, height: int):
    """Where every image row below the road's top meets the depth samples of each column.

    A pixel row is covered by the first depth sample whose running minimum row reaches it;
    the surface attributes there are interpolated between that sample and the one before.

    Args:
        rows (np.ndarray): (C, K) image rows of the depth samples per cast column (near first).
        height (int): image height.

    Returns:
        tuple: ``top`` (first road row), (C, R) ``sky`` mask, (C, R) flat ``low`` and ``high``
        sample indices and (C, R) float32 ``frac`` between them; R rows, bottom row first.
    """
    num_columns, count_k = rows.shape
    reach = np.minimum.accumulate(rows, axis=1)
    top = int(np.clip(np.floor(reach[:, -1].min()), 0, height))
    pixel_rows = np.arange(height - 1, top - 1, -1, dtype=np.float64)
    big = 8.0 * (height + 16)
    offsets = big * np.arange(num_columns)[:, None]
    keys = (offsets - np.clip(reach, -0.3 * big, 0.3 * big)).ravel()
    queries = (offsets - pixel_rows[None, :]).ravel()
    hit = np.searchsorted(keys, queries, side='left').reshape(num_columns, -1) - \
        np.arange(num_columns)[:, None] * count_k
    sky = hit >= count_k
    upper = np.clip(hit, 1, count_k - 1)
    lower = np.where(sky, count_k - 1, upper - 1)
    base = np.arange(num_columns)[:, None] * count_k
    flat_rows = rows.ravel()
    row_low, row_high = flat_rows.take(base + lower), flat_rows.take(base + upper)
    frac = np.clip((row_low - pixel_rows[None, :].astype(np.float32)) /
                   np.maximum(row_low - row_high, np.float32(1e-6)), 0, 1).astype(np.float32)
    frac[hit <= 0] = 0.0
    lower[hit <= 0] = 0
    return top, sky, base + lower, base + upper, frac


def cast_surface(scene: SegmentScene,
                 geom: FrameGeometry,
                 column_stride: Optional[int] = None,
                 row_step: float = 2.0) -> SurfaceBuffers:
    """Ray-cast the road height field for one frame.

    Args:
        scene (SegmentScene): the segment.
        geom (FrameGeometry): the frame's poses.
        column_stride (int, optional): cast every n-th column (default: about 192 columns).
        row_step (float): target row spacing of consecutive depth samples (px). Defaults to 2.

    Returns:
        SurfaceBuffers: per-pixel surface attributes.
    """
    width, height = scene.image_size
    intrinsic = geom.intrinsic
    stride = column_stride or max(1, int(round(width / 192)))
    num_columns = -(-width // stride)
    columns = stride * np.arange(num_columns) + 0.5 * (stride - 1)
    focal_height = intrinsic[1, 1] * scene.extrinsic[2, 3]
    near = _nearest_depth(scene, geom)
    far = scene.config.render_range
    count = int(np.ceil(focal_height * (1.0 / near - 1.0 / far) / row_step)) + 1
    inverse_depth = np.linspace(1.0 / near, 1.0 / far, count)
    depths = 1.0 / inverse_depth
    rows, s, d, shade = _surface_samples(scene, geom, columns, depths)
    top, sky, low, high, frac = _row_lookup(rows, height)

    def pick(values: np.ndarray) -> np.ndarray:
        flat = values.ravel()
        first = flat.take(low)
        picked = first + frac * (flat.take(high) - first)
        image = np.ascontiguousarray(picked[:, ::-1].T.astype(np.float32))
        if stride == 1:
            return image
        return cv2.resize(image, (num_columns * stride, image.shape[0]),
                          interpolation=cv2.INTER_LINEAR)[:, :width]

    inverse = pick(np.broadcast_to(inverse_depth.astype(np.float32)[None, :], rows.shape))
    sky_rows = np.ascontiguousarray(sky[:, ::-1].T.astype(np.float32))
    if stride > 1:
        sky_rows = cv2.resize(sky_rows, (num_columns * stride, sky_rows.shape[0]),
                              interpolation=cv2.INTER_LINEAR)[:, :width]
    return SurfaceBuffers(top=top,
                          station=pick(s),
                          offset=pick(d),
                          depth=1.0 / inverse,
                          shade=pick(shade),
                          sky=sky_rows > 0.5,
                          horizon=horizon_rows(geom, width))
