# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Dense road-height ground truth in the HSDF-Lane/HeightLane layout.

The map is ``(2, H, W)`` float32 on the shared BEV grid (row 0 farthest, column 0 leftmost):
channel 0 the ground-frame height of the road surface at each cell centre (the same frame and
z origin as the OpenLane evaluation lanes: docs/frames_and_cameras.md and the height maps of
docs/data_preparation.md), channel 1 a 0/1
mask of the cells where the modelled surface (road, shoulders, sidewalks and verges) exists.
Invalid cells hold height 0 and mask 0, as in the official maps.
"""
from typing import Mapping, Optional, Union

import numpy as np

from ...structures.bev_grid import BEVGrid
from .frame_geometry import FrameGeometry
from .scene_sampler import SegmentScene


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
    height, station, offset = geom.ground_surface_height(scene, x, y)
    valid = scene.road.in_corridor(station, offset) & np.isfinite(height)
    heights = np.where(valid, height, 0.0).reshape(grid.shape)
    return np.stack([heights, valid.reshape(grid.shape)]).astype(np.float32)
