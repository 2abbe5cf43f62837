# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .bev_grid import BEVGrid
from .camera_frames import (apollo_ground2cam, ground_to_openlane_lane, openlane_ground2cam,
                            openlane_lane_to_ground, openlane_opencv_cam_to_ground,
                            project_to_image, scale_intrinsic)
from .lane_data_sample import LaneDataSample, LaneSampleList

__all__ = [
    'BEVGrid', 'LaneDataSample', 'LaneSampleList', 'apollo_ground2cam', 'ground_to_openlane_lane',
    'openlane_ground2cam', 'openlane_lane_to_ground', 'openlane_opencv_cam_to_ground',
    'project_to_image', 'scale_intrinsic'
]
