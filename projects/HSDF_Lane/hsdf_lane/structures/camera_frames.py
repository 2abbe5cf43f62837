# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Camera and ground frames of OpenLane and Apollo-Sim (see ``docs/frames_and_cameras.md``).

The implementation lives in the torch-free :mod:`projects.HSDF_Lane.hsdf_lane_core.camera_frames`
(shared with the evaluation core); this module re-exports it for the plugin.
"""
from ...hsdf_lane_core.camera_frames import (OPENCV_TO_WAYMO_CAM, R_GC, R_VG,  # noqa: F401
                                             apollo_ground2cam, check_matrix, check_rigid,
                                             ground_to_openlane_lane, openlane_ground2cam,
                                             openlane_lane_to_ground,
                                             openlane_opencv_cam_to_ground, project_to_image,
                                             scale_intrinsic)

__all__ = [
    'OPENCV_TO_WAYMO_CAM', 'R_GC', 'R_VG', 'apollo_ground2cam', 'check_matrix', 'check_rigid',
    'ground_to_openlane_lane', 'openlane_ground2cam', 'openlane_lane_to_ground',
    'openlane_opencv_cam_to_ground', 'project_to_image', 'scale_intrinsic'
]
