# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .bev_lane_targets import GenerateBEVLaneTargets
from .formatting import PackLaneInputs
from .height_map_loading import LoadLaneHeightMap
from .image_lane_targets import GenerateImageLaneTargets
from .lane_random_camera_rotation import LaneRandomCameraRotation
from .lane_random_flip import LaneRandomFlip
from .lane_random_scale_crop import LaneRandomScaleCrop
from .lane_transforms import LaneResize
from .loading import LoadLaneImageFromFile
from .photometric_aug import LanePhotoMetricAug

__all__ = [
    'GenerateBEVLaneTargets', 'GenerateImageLaneTargets', 'LaneResize', 'LanePhotoMetricAug',
    'LoadLaneHeightMap', 'LoadLaneImageFromFile', 'PackLaneInputs', 'LaneRandomCameraRotation',
    'LaneRandomFlip', 'LaneRandomScaleCrop'
]
