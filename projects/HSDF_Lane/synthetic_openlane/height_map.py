# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Step 5, the height map: dense road-height ground truth in the HSDF-Lane/HeightLane layout.

The map is ``(2, H, W)`` float32 on the shared BEV grid (row 0 farthest, column 0 leftmost):
channel 0 the ground-frame height of the road surface at each cell centre (the same frame and
z origin as the OpenLane evaluation lanes: docs/frames_and_cameras.md and the height maps of
docs/data_preparation.md), channel 1 a 0/1
mask of the cells where the modelled surface (road, shoulders, sidewalks and verges) exists.
Invalid cells hold height 0 and mask 0, as in the official maps.
"""
from typing import Mapping, Optional, Tuple, Union

import numpy as np

from ..hsdf_lane_core.bev_grid import BEVGrid
from .frame_geometry import FrameGeometry
from .segment_sampling import SegmentScene


def compute_height_map(scene: SegmentScene,
                       geom: FrameGeometry,
                       bev_grid: Optional[Union[Mapping, BEVGrid]] = None) -> np.ndarray:
    """Height map of one frame.

    Args:
        scene (SegmentScene): the segment.
        geom (FrameGeometry): the frame's poses.
        bev_grid (dict | BEVGrid, optional): the BEV grid; the paper grid when None.

    Returns:
        np.ndarray: (2, H, W) float32, channel 0 height (m), channel 1 mask.
    """
    grid = BEVGrid() if bev_grid is None else BEVGrid.from_cfg(bev_grid)
    x, y = grid.cell_centers()
    height, station, offset = ground_surface_height(scene, geom, x, y)
    valid = scene.road.in_corridor(station, offset) & np.isfinite(height)
    heights = np.where(valid, height, 0.0).reshape(grid.shape)
    return np.stack([heights, valid.reshape(grid.shape)]).astype(np.float32)


def ground_surface_height(scene: SegmentScene,
                          geom: FrameGeometry,
                          x: np.ndarray,
                          y: np.ndarray,
                          iterations: int = 3) -> Tuple[np.ndarray, ...]:
    """Height of the road surface above ground-frame ``(x, y)`` along the ground z axis.

    Args:
        scene (SegmentScene): the segment (its road model).
        geom (FrameGeometry): the frame's poses.
        x (np.ndarray): ground x (right), shape (n,) or a smooth (h, w) grid.
        y (np.ndarray): ground y (forward), same shape.
        iterations (int): fixed-point steps along the ground vertical (each contracts the
            error by about tilt * slope < 0.01). Defaults to 3.

    Returns:
        tuple[np.ndarray, ...]: ground-frame heights ``z``, and the road coordinates ``s``
        and ``d`` of the surface points, each flattened to (n,).
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    shape = x.shape
    x, y = x.ravel(), y.ravel()
    base = geom.ground_to_map(np.stack([x, y, np.zeros_like(x)], axis=1))
    up = geom.vehicle_to_map[:3, 2]
    road = scene.road
    s_range = (geom.station - 30.0, geom.station + 3.0 * np.max(np.abs(y)) + 60.0)
    if len(shape) == 2 and min(shape) >= 8:
        s, d = road.locate(base[:, 0].reshape(shape),
                           base[:, 1].reshape(shape),
                           *s_range,
                           spacing=2.0,
                           subsample=4)
        s, d = s.ravel(), d.ravel()
    else:
        s, d = road.locate(base[:, 0], base[:, 1], *s_range, spacing=2.0)
    z = np.zeros_like(x)
    for _ in range(iterations):
        point = base + z[:, None] * up
        s, d = road.world_to_road(point[:, 0], point[:, 1], s, iterations=1)
        z = z - (point[:, 2] - road.surface_height(s, d)) / up[2]
    return z, s, d
