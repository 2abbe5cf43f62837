# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .apollo_dataset import ApolloLaneDataset
from .base_lane_dataset import BaseLaneDataset
from .lane_parsing import LaneDataError
from .openlane_dataset import OpenLaneDataset
from .transforms import (GenerateBEVLaneTargets, GenerateImageLaneTargets, LanePhotoMetricAug,
                         LaneResize, LoadLaneHeightMap, LoadLaneImageFromFile, PackLaneInputs)

__all__ = [
    'ApolloLaneDataset', 'BaseLaneDataset', 'GenerateBEVLaneTargets', 'GenerateImageLaneTargets',
    'LaneDataError', 'LanePhotoMetricAug', 'LaneResize', 'LoadLaneHeightMap',
    'LoadLaneImageFromFile', 'OpenLaneDataset', 'PackLaneInputs'
]
