# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Step 2, a frame's geometry: the vehicle pose of one frame and its coordinate frames.

Frames (all right-handed):

* **map**: the segment's local world frame, z up (the road model's frame).
* **vehicle** (Waymo convention): x forward, y left, z up, origin on the road surface below the
  rear axle. The vehicle sits on the road: its z axis is the road normal at the origin, so the road
  near the car is at ``z ~ 0`` and further away follows the vertical profile relative to the car.
  A small body pitch/roll (suspension) is added on top.
* **Waymo camera**: the JSON ``extrinsic`` maps it to the vehicle frame.
* **ground** (OpenLane evaluation, height maps): x right, y forward, z up, axes of the vehicle
  frame, origin straight below the camera at vehicle ``z = 0``
  (``hsdf_lane_core.camera_frames.openlane_lane_to_ground``).
"""
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..hsdf_lane_core.camera_frames import OPENCV_TO_WAYMO_CAM, openlane_ground2cam
from .segment_sampling import SegmentScene, rotation_rpy


@dataclass
class FrameGeometry:
    """Poses and camera of one frame.

    Args:
        frame_index (int): index within the segment.
        time (float): seconds since the first frame.
        station (float): arc length of the vehicle origin.
        lateral (float): lateral offset of the vehicle origin.
        vehicle_to_map (np.ndarray): (4, 4) vehicle -> map transform.
        intrinsic (np.ndarray): (3, 3) K.
        extrinsic (np.ndarray): (4, 4) Waymo camera -> vehicle.
        map_to_global (np.ndarray): (4, 4) map -> global.
        camera_station (float, optional): arc length of the road point below the camera (set
            by :func:`frame_geometry`).
    """

    frame_index: int
    time: float
    station: float
    lateral: float
    vehicle_to_map: np.ndarray
    intrinsic: np.ndarray
    extrinsic: np.ndarray
    map_to_global: np.ndarray
    camera_station: Optional[float] = None

    def __post_init__(self) -> None:
        opencv_to_vehicle = np.eye(4)
        opencv_to_vehicle[:3, :3] = self.extrinsic[:3, :3] @ OPENCV_TO_WAYMO_CAM
        opencv_to_vehicle[:3, 3] = self.extrinsic[:3, 3]
        self.opencv_to_map = self.vehicle_to_map @ opencv_to_vehicle
        self.map_to_opencv = np.linalg.inv(self.opencv_to_map)
        self.map_to_vehicle = np.linalg.inv(self.vehicle_to_map)
        self.map_to_camera = np.linalg.inv(self.vehicle_to_map @ self.extrinsic)
        self.ground2cam = openlane_ground2cam(self.extrinsic)
        self.camera_position = self.opencv_to_map[:3, 3]

    @property
    def pose(self) -> np.ndarray:
        """(4, 4) vehicle -> global, the JSON ``pose``."""
        return self.map_to_global @ self.vehicle_to_map

    def map_to_ground(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) map points -> (n, 3) ground-frame points."""
        vehicle = points @ self.map_to_vehicle[:3, :3].T + self.map_to_vehicle[:3, 3]
        shift = self.extrinsic[:3, 3]
        return np.stack([-(vehicle[:, 1] - shift[1]), vehicle[:, 0] - shift[0], vehicle[:, 2]],
                        axis=1)

    def ground_to_map(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) ground-frame points -> (n, 3) map points."""
        shift = self.extrinsic[:3, 3]
        vehicle = np.stack([points[:, 1] + shift[0], -points[:, 0] + shift[1], points[:, 2]],
                           axis=1)
        return vehicle @ self.vehicle_to_map[:3, :3].T + self.vehicle_to_map[:3, 3]

    def map_to_waymo_camera(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) map points -> (3, n) Waymo camera frame (the JSON ``xyz`` layout)."""
        return self.map_to_camera[:3, :3] @ points.T + self.map_to_camera[:3, 3:4]


def frame_geometry(scene: SegmentScene, frame_index: int) -> FrameGeometry:
    """Vehicle pose of frame ``frame_index``: driving the ego lane with a small wander.

    Args:
        scene (SegmentScene): the segment.
        frame_index (int): frame index within the segment.

    Returns:
        FrameGeometry: poses and camera, and the arc length below the camera.
    """
    drive, road = scene.drive, scene.road
    time = frame_index * scene.config.frame_interval
    station = drive['start_s'] + drive['speed'] * time
    omega = 2.0 * np.pi / drive['wander_period']
    wander = drive['wander_amplitude'] * np.sin(omega * time + drive['wander_phase'])
    lateral = float(road.sample(scene.layout.ego_lane_centre, station)) + wander
    yaw = np.arctan2(
        drive['wander_amplitude'] * omega * np.cos(omega * time + drive['wander_phase']),
        drive['speed'])
    step = 0.5
    origin = road.road_to_world(np.array([station]), np.array([lateral]))[0]
    ahead, behind = road.road_to_world(np.array([station + step, station - step]),
                                       np.array([lateral, lateral]))
    left, right = road.road_to_world(np.array([station, station]),
                                     np.array([lateral + step, lateral - step]))
    normal = np.cross(ahead - behind, left - right)
    normal /= np.linalg.norm(normal)
    heading = float(road.sample(road.heading, station)) + yaw
    horizontal = np.array([np.cos(heading), np.sin(heading), 0.0])
    forward = horizontal - normal * (horizontal @ normal)
    forward /= np.linalg.norm(forward)
    rotation = np.stack([forward, np.cross(normal, forward), normal], axis=1)
    body_phase = 2.0 * np.pi * time / drive['body_period'] + drive['body_phase']
    rotation = rotation @ rotation_rpy(drive['body_roll'] * np.sin(body_phase + 1.0),
                                       drive['body_pitch'] * np.sin(body_phase), 0.0)
    vehicle_to_map = np.eye(4)
    vehicle_to_map[:3, :3] = rotation
    vehicle_to_map[:3, 3] = origin
    geom = FrameGeometry(frame_index=int(frame_index),
                         time=float(time),
                         station=float(station),
                         lateral=float(lateral),
                         vehicle_to_map=vehicle_to_map,
                         intrinsic=scene.intrinsic,
                         extrinsic=scene.extrinsic,
                         map_to_global=scene.map_to_global)
    position = geom.camera_position
    below, _ = road.world_to_road(position[:1], position[1:2],
                                  np.array([geom.station + scene.extrinsic[0, 3]]))
    geom.camera_station = float(below[0])
    return geom
