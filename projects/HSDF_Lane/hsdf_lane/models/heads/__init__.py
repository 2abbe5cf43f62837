# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .bev_lane_head import BEVLaneHead
from .image_lane_aux_head import ImageLaneAuxHead
from .lane_heatmap_head import LaneHeatmapHead

__all__ = ['BEVLaneHead', 'ImageLaneAuxHead', 'LaneHeatmapHead']
