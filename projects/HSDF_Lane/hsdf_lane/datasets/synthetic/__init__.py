# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Synthetic OpenLane-format data: rendered images, 3D lanes on non-planar roads, height maps."""
from .annotations import FrameLane, frame_lanes, openlane_json
from .frame_geometry import FrameGeometry, frame_geometry
from .generator import (SyntheticFrame, generate_synthetic_openlane, render_frame, write_frame)
from .heightmap import compute_height_map
from .lane_layout import LaneLayout, LaneLineSpec
from .road_model import RoadModel, RoadProfile
from .scenarios import SCENARIO_NAMES, ScenarioThresholds, scenario_flags
from .scene_config import SyntheticSceneConfig, apply_overrides, config_from_overrides
from .scene_sampler import SegmentScene, sample_segment, split_code
from .styles import (SCENE_STYLES, STYLE_MIXTURES, record_styles, recorded_styles, style_config,
                     style_mixture)

__all__ = [
    'FrameGeometry', 'FrameLane', 'LaneLayout', 'LaneLineSpec', 'RoadModel', 'RoadProfile',
    'SCENARIO_NAMES', 'SCENE_STYLES', 'STYLE_MIXTURES', 'ScenarioThresholds', 'SegmentScene', 'SyntheticFrame',
    'SyntheticSceneConfig', 'apply_overrides', 'compute_height_map', 'config_from_overrides',
    'frame_geometry', 'frame_lanes',
    'generate_synthetic_openlane', 'openlane_json', 'render_frame', 'sample_segment',
    'record_styles', 'recorded_styles', 'scenario_flags', 'split_code', 'style_config',
    'style_mixture', 'write_frame'
]
