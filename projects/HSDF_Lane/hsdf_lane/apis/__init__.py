# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .inference import check_ground2cam, inference_lane3d, init_lane_model

__all__ = ['check_ground2cam', 'inference_lane3d', 'init_lane_model']
