# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Step 6, scenario tags of a frame (the OpenLane ``lane3d_1000/test/1000_<case>.txt`` lists).

Every condition is computed from the frame's own outputs (annotation, height map, weather), so
a list names a frame only when the frame satisfies it:

* ``up_down``: the road rises or falls strongly relative to the car: some valid height-map cell
  within ``up_down_max_forward`` ahead and ``up_down_max_lateral`` of the camera is at least
  ``up_down_min_height`` above or below the ground plane.
* ``curve``: an ego-lane line (attribute 2 or 3) bends: over the forward window
  ``curve_forward_range`` its points deviate at least ``curve_min_deviation`` from their chord.
* ``night``: the segment is rendered at night.
* ``extreme_weather``: fog or rain.
* ``merge_split``: a lane line (not a curb) starts or ends inside ``merge_split_forward_range``
  (a lane appears or disappears ahead).

``intersection`` is not generated: the synthetic roads have no intersections.
"""
from dataclasses import dataclass
from typing import Dict, Mapping, Optional, Tuple, Union

import numpy as np

from ..hsdf_lane_core.bev_grid import BEVGrid
from ..hsdf_lane_core.camera_frames import openlane_lane_to_ground
from .lane_layout import CURB_CATEGORIES

SCENARIO_NAMES = ('up_down', 'curve', 'night', 'extreme_weather', 'merge_split')


@dataclass
class ScenarioThresholds:
    """Thresholds of the scenario conditions (metres)."""

    up_down_min_height: float = 1.0
    up_down_max_forward: float = 60.0
    up_down_max_lateral: float = 4.0
    curve_min_deviation: float = 1.5
    curve_forward_range: Tuple[float, float] = (3.0, 60.0)
    curve_min_span: float = 40.0
    merge_split_forward_range: Tuple[float, float] = (3.0, 80.0)


def chord_deviation(points: np.ndarray) -> float:
    """Largest distance (m) of (n, 2) xy points from the chord joining the first and last."""
    if len(points) < 3:
        return 0.0
    chord = points[-1] - points[0]
    length = float(np.hypot(*chord))
    if length == 0.0:
        return 0.0
    relative = points - points[0]
    return float(np.max(np.abs(relative[:, 0] * chord[1] - relative[:, 1] * chord[0])) / length)


def scenario_flags(annotation: Mapping,
                   height_map: np.ndarray,
                   weather: str,
                   thresholds: Optional[ScenarioThresholds] = None,
                   bev_grid: Optional[Union[Mapping, BEVGrid]] = None) -> Dict[str, bool]:
    """Which scenarios a frame belongs to.

    Args:
        annotation (dict): the frame's OpenLane JSON content.
        height_map (np.ndarray): (2, H, W) height map of the frame.
        weather (str): the segment's weather kind.
        thresholds (ScenarioThresholds, optional): defaults when None.
        bev_grid (dict | BEVGrid, optional): grid of the height map; the paper grid when None.

    Returns:
        dict[str, bool]: one flag per name in :data:`SCENARIO_NAMES`.
    """
    thresholds = thresholds or ScenarioThresholds()
    grid = BEVGrid() if bev_grid is None else BEVGrid.from_cfg(bev_grid)
    x, y = grid.cell_centers()
    window = ((y <= thresholds.up_down_max_forward) & (np.abs(x) <= thresholds.up_down_max_lateral)
              & (height_map[1] > 0.5))
    up_down = bool(window.any()
                   and np.abs(height_map[0][window]).max() >= thresholds.up_down_min_height)
    curve = merge_split = False
    low, high = thresholds.curve_forward_range
    split_low, split_high = thresholds.merge_split_forward_range
    for lane in annotation['lane_lines']:
        ground = openlane_lane_to_ground(lane['xyz'], annotation['extrinsic'])
        if lane['category'] not in CURB_CATEGORIES:
            ends = (ground[:, 1].min(), ground[:, 1].max())
            merge_split |= any(split_low < end < split_high for end in ends)
        if lane['attribute'] in (2, 3):
            inside = ground[(ground[:, 1] >= low) & (ground[:, 1] <= high)]
            if len(inside) and np.ptp(inside[:, 1]) >= thresholds.curve_min_span:
                curve |= chord_deviation(inside[:, :2]) >= thresholds.curve_min_deviation
    return dict(up_down=up_down,
                curve=bool(curve),
                night=weather == 'night',
                extreme_weather=weather in ('fog', 'rain'),
                merge_split=bool(merge_split))
