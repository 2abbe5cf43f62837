# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Step 3, annotations: a frame's dense 3D lanes, visibility, uv, timestamp and OpenLane JSON.

Lanes are sampled densely along the road (``lane_point_spacing``, 0.75 m by default) from just
ahead of the camera to ``lane_max_range``, on the road surface. A point is *visible* as in
OpenLane when it is in front of the camera, projects inside the image, lies within the frame's
visible range (weather) and is not hidden by the road itself: the segment from the camera to the
point is ray-marched and must stay above the height field (points behind a crest are invisible).
``uv`` is the projection of the visible points.

The JSON holds only OpenLane keys; the generator's own ground-frame lanes are returned alongside
it (:class:`FrameLane`) for in-process checks.
"""
from dataclasses import dataclass
from typing import List, Tuple

import numpy as np

from ..hsdf_lane_core.camera_frames import project_to_image
from .frame_geometry import FrameGeometry
from .lane_layout import LaneLineSpec
from .segment_sampling import SegmentScene

#: Ray-march samples between the camera and a lane point (fractions of the segment).
MARCH_STEPS = np.linspace(0.03, 0.975, 24)
#: A march sample this far below the surface (m) counts as an occlusion.
OCCLUSION_MARGIN = 0.02


@dataclass
class FrameLane:
    """One annotated lane of a frame.

    Args:
        line (LaneLineSpec): the segment line it samples.
        stations (np.ndarray): (n,) arc lengths of the points.
        ground (np.ndarray): (n, 3) points in the ground frame (the generator's own lane).
        xyz (np.ndarray): (3, n) points in the Waymo camera frame (the JSON ``xyz``).
        visibility (np.ndarray): (n,) 0/1 visibility.
        uv (np.ndarray): (2, m) pixel projections of the visible points.
        attribute (int): 1-4 for the four lanes nearest the ego vehicle, else 0.
    """

    line: LaneLineSpec
    stations: np.ndarray
    ground: np.ndarray
    xyz: np.ndarray
    visibility: np.ndarray
    uv: np.ndarray
    attribute: int = 0


def occluded_by_surface(scene: SegmentScene, geom: FrameGeometry, points: np.ndarray,
                        stations: np.ndarray, start_station: float) -> np.ndarray:
    """Ray-march from the camera to each point; True where the road surface blocks the view.

    Args:
        scene (SegmentScene): the segment.
        geom (FrameGeometry): the frame's poses.
        points (np.ndarray): (n, 3) map points on the surface.
        stations (np.ndarray): (n,) their arc lengths (initial guesses along the ray).
        start_station (float): arc length below the camera.

    Returns:
        np.ndarray: (n,) bool.
    """
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    camera = geom.camera_position
    t = MARCH_STEPS[None, :, None]
    samples = camera + t * (points[:, None, :] - camera)
    guess = start_station + MARCH_STEPS[None, :] * (stations[:, None] - start_station)
    s, d = scene.road.world_to_road(samples[..., 0], samples[..., 1], guess, iterations=2)
    below = samples[..., 2] < scene.road.surface_height(s, d) - OCCLUSION_MARGIN
    return below.any(axis=1)


def _assign_attributes(lanes: List[FrameLane], scene: SegmentScene, geom: FrameGeometry,
                       station: float) -> None:
    """OpenLane attributes: 2/1 for the nearest/next line on the left, 3/4 on the right."""
    left, right = [], []
    for lane in lanes:
        line = lane.line
        if line.is_curb or not line.s_begin <= station + 5.0 <= line.s_end:
            continue
        lateral = float(line.offset_at(scene.road, np.array([station]))[0]) - geom.lateral
        (left if lateral > 0 else right).append((abs(lateral), lane))
    for group, codes in ((left, (2, 1)), (right, (3, 4))):
        group.sort(key=lambda item: item[0])
        for (_, lane), code in zip(group, codes):
            lane.attribute = code


def frame_lanes(scene: SegmentScene, geom: FrameGeometry) -> List[FrameLane]:
    """Dense lanes of every line with at least two visible points.

    Args:
        scene (SegmentScene): the segment.
        geom (FrameGeometry): the frame's poses.

    Returns:
        list[FrameLane]: the frame's lanes in the segment's line order.
    """
    cfg = scene.config
    width, height = scene.image_size
    station = geom.camera_station
    lanes = []
    for line in scene.layout.lines:
        start = max(line.s_begin, station + 1.0)
        stop = min(line.s_end, station + cfg.lane_max_range, scene.road.s_end)
        if stop - start < cfg.lane_point_spacing:
            continue
        stations = np.arange(start, stop, cfg.lane_point_spacing)
        points = scene.road.road_to_world(stations, line.offset_at(scene.road, stations))
        ground = geom.map_to_ground(points)
        uv, depth = project_to_image(ground, geom.intrinsic, geom.ground2cam)
        visible = ((depth > 0.1) & (uv[:, 0] >= 0) & (uv[:, 0] <= width - 1) & (uv[:, 1] >= 0) &
                   (uv[:, 1] <= height - 1) & (ground[:, 1] <= scene.weather.visible_range))
        candidates = np.flatnonzero(visible)
        visible[candidates] = ~occluded_by_surface(scene, geom, points[candidates],
                                                   stations[candidates], station)
        if visible.sum() < 2:
            continue
        lanes.append(
            FrameLane(line=line,
                      stations=stations,
                      ground=ground,
                      xyz=geom.map_to_waymo_camera(points),
                      visibility=visible.astype(np.float64),
                      uv=uv[visible].T))
    _assign_attributes(lanes, scene, geom, station)
    return lanes


def _matrix(value: np.ndarray, decimals: int) -> list:
    return np.round(np.asarray(value, dtype=np.float64), decimals).tolist()


def openlane_json(scene: SegmentScene, geom: FrameGeometry, lanes: List[FrameLane],
                  file_path: str) -> dict:
    """The frame's annotation as OpenLane writes it.

    Args:
        scene (SegmentScene): the segment.
        geom (FrameGeometry): the frame's poses.
        lanes (list[FrameLane]): from :func:`frame_lanes`.
        file_path (str): ``<split>/<segment>/<timestamp>.jpg``.

    Returns:
        dict: ``extrinsic``, ``intrinsic``, ``pose``, ``lane_lines`` and ``file_path``.
    """
    lane_lines = [
        dict(category=int(lane.line.category),
             visibility=lane.visibility.tolist(),
             uv=_matrix(lane.uv, 2),
             xyz=_matrix(lane.xyz, 6),
             attribute=int(lane.attribute),
             track_id=int(lane.line.track_id)) for lane in lanes
    ]
    return dict(extrinsic=_matrix(scene.extrinsic, 9),
                intrinsic=_matrix(scene.intrinsic, 6),
                pose=_matrix(geom.pose, 9),
                lane_lines=lane_lines,
                file_path=file_path)


def frame_timestamp(scene: SegmentScene, frame_index: int) -> str:
    """OpenLane-style timestamp (18 digits, units of 1e-8 s) of a frame, with capture jitter."""
    step = int(round(scene.config.frame_interval * 1e8))
    jitter = int(
        np.random.default_rng(scene.seed_key + (4, int(frame_index))).integers(
            -step // 50, step // 50 + 1))
    return str(scene.base_timestamp + frame_index * step + jitter)


def annotate_frame(scene: SegmentScene, geom: FrameGeometry) -> Tuple[List[FrameLane], str, dict]:
    """The frame's lanes, timestamp and OpenLane JSON.

    Args:
        scene (SegmentScene): the segment.
        geom (FrameGeometry): the frame's poses.

    Returns:
        tuple: the lanes (:func:`frame_lanes`), the timestamp (the files' stem) and the JSON
        content (:func:`openlane_json`, ``file_path`` ``<split>/<segment>/<timestamp>.jpg``).
    """
    lanes = frame_lanes(scene, geom)
    timestamp = frame_timestamp(scene, geom.frame_index)
    file_path = f'{scene.split}/{scene.name}/{timestamp}.jpg'
    return lanes, timestamp, openlane_json(scene, geom, lanes, file_path)
