# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Synthetic OpenLane-format data: rendered images, 3D lanes on non-planar roads, height maps.

A set of OpenLane's layout (docs/data_preparation.md) that the plugin's ``OpenLaneDataset``
reads like any OpenLane data. The package needs NumPy and OpenCV only (no torch, mmengine or
the plugin); ``tools/create_synthetic_openlane.py`` is its command line.

The modules follow the making of one frame, in this order:

* ``scene_config.py``, ``styles.py``: the distributions every draw comes from, and named sets
  of overrides; ``road_model.py``: the road surface all steps evaluate.
* 1. ``segment_sampling.py``: a segment's road (``road_sampling.py``: alignment;
  ``lane_layout.py``: lane lines and cross-section), camera, weather and drive.
* ``frame.py``: ``render_frame``, the steps of one frame in order:
  2. ``frame_geometry.py`` the pose; 3. ``annotations.py`` the lanes and OpenLane JSON;
  4. ``ray_casting.py``, ``paint_coverage.py``, ``render_assets.py``, ``shading.py`` the image;
  5. ``height_map.py`` the height map; 6. ``scenarios.py`` the scenario tags.
* 7. ``split_writer.py``: the files of a split, its lists and the worker processes;
  ``set_record.py``: the root's record of each split and the check before writing into it.
"""
from .annotations import FrameLane, frame_lanes, openlane_json
from .frame import SyntheticFrame, render_frame
from .frame_geometry import FrameGeometry, frame_geometry
from .height_map import compute_height_map
from .lane_layout import LaneLayout, LaneLineSpec
from .road_model import RoadModel, RoadProfile
from .scenarios import SCENARIO_NAMES, ScenarioThresholds, scenario_flags
from .scene_config import (SyntheticSceneConfig, apply_config_options, apply_overrides,
                           config_from_overrides)
from .segment_sampling import SegmentScene, sample_segment, split_code
from .set_record import (SPLIT_RECORD, ExistingSetError, check_root, recorded_splits,
                         split_entry)
from .split_writer import generate_synthetic_openlane, planned_splits, write_frame
from .styles import (SCENE_STYLES, SHIFTED_FACTORS, STYLE_MIXTURES, STYLE_RECORD, record_styles,
                     recorded_styles, style_config, style_mixture)

__all__ = [
    'ExistingSetError', 'FrameGeometry', 'FrameLane', 'LaneLayout', 'LaneLineSpec', 'RoadModel',
    'RoadProfile', 'SCENARIO_NAMES', 'SCENE_STYLES', 'SHIFTED_FACTORS', 'SPLIT_RECORD',
    'STYLE_MIXTURES', 'STYLE_RECORD', 'ScenarioThresholds', 'SegmentScene', 'SyntheticFrame',
    'SyntheticSceneConfig', 'apply_config_options', 'apply_overrides', 'check_root',
    'compute_height_map', 'config_from_overrides', 'frame_geometry', 'frame_lanes',
    'generate_synthetic_openlane', 'openlane_json', 'planned_splits', 'record_styles',
    'recorded_splits', 'recorded_styles', 'render_frame', 'sample_segment', 'scenario_flags',
    'split_code', 'split_entry', 'style_config', 'style_mixture', 'write_frame'
]
