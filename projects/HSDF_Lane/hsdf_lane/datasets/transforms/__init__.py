# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .bev_lane_targets import GenerateBEVLaneTargets
from .formatting import PackLaneInputs
from .height_map_loading import LoadLaneHeightMap
from .image_lane_targets import GenerateImageLaneTargets
from .lane_transforms import LaneResize
from .loading import LoadLaneImageFromFile
from .photometric_aug import LanePhotoMetricAug

__all__ = [
    'GenerateBEVLaneTargets', 'GenerateImageLaneTargets', 'LaneResize', 'LanePhotoMetricAug',
    'LoadLaneHeightMap', 'LoadLaneImageFromFile', 'PackLaneInputs'
]
