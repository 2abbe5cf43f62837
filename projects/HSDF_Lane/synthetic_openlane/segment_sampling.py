# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Step 1, road and camera sampling: one segment's road, lane layout, camera, weather and drive.

A *segment* is a short drive along one continuous road, like a Waymo/OpenLane segment. Everything
about it is drawn from one generator seeded with ``(seed, split, segment)``, so a segment is the
same whichever worker builds it and however many frames are generated. :func:`sample_segment`
draws, in this order: name and time, the road's alignment (``road_sampling.py``), its lane
layout and cross-section (``lane_layout.py``), the camera, the map pose, the weather, the drive
and the materials.
"""
import re
import zlib
from dataclasses import dataclass, field, replace
from typing import Optional, Tuple

import numpy as np

from .lane_layout import LaneLayout, build_road
from .road_model import RoadModel
from .road_sampling import sample_alignment
from .scene_config import SyntheticSceneConfig

#: Split codes used in seeds (so training and validation never share a scene); other split
#: names (e.g. ``validation_shifted``) get :func:`split_code`'s code.
SPLIT_CODES = {'training': 0, 'validation': 1}
_SPLIT_NAME = re.compile(r'^[a-z][a-z0-9_]*$')
WEATHERS = ('day', 'dusk', 'night', 'fog', 'rain')
#: Sky top, sky horizon and fog colours (BGR) of the daylight kinds; the sky ones get a jitter.
DAYLIGHT_COLOURS = dict(day=((200, 140, 80), (235, 215, 200), (225, 220, 215)),
                        dusk=((140, 90, 70), (120, 160, 235), (150, 160, 190)))


@dataclass
class WeatherParams:
    """Lighting and atmosphere of a segment.

    Args:
        kind (str): one of :data:`WEATHERS`.
        visible_range (float): distance up to which markings stay visible (m).
        fog_distance (float): extinction length of the atmosphere (m).
        ambient (float): overall light level (1 = bright day).
        sun_shadows (float): strength of cast shadows in [0, 1].
        sky_top (tuple): BGR colour at the top of the sky.
        sky_horizon (tuple): BGR colour at the horizon.
        fog_colour (tuple): BGR colour the scene fades to.
        wet (float): road wetness in [0, 1] (rain).
        headlights (bool): headlight illumination (night).
        streetlight_spacing (float): spacing of street lights along the road (0: none).
    """

    kind: str
    visible_range: float
    fog_distance: float
    ambient: float
    sun_shadows: float
    sky_top: Tuple[float, float, float]
    sky_horizon: Tuple[float, float, float]
    fog_colour: Tuple[float, float, float]
    wet: float = 0.0
    headlights: bool = False
    streetlight_spacing: float = 0.0


@dataclass
class SegmentScene:
    """Everything constant over one segment.

    Args:
        split (str): 'training', 'validation' or another split name.
        index (int): segment index within the split.
        name (str): ``segment-<id>_with_camera_labels``.
        base_timestamp (int): timestamp of frame 0 (OpenLane units of 1e-8 s).
        road (RoadModel): the road surface.
        layout (LaneLayout): lines and boundaries.
        intrinsic (np.ndarray): (3, 3) camera matrix for the rendered image size.
        extrinsic (np.ndarray): (4, 4) Waymo camera -> vehicle.
        map_to_global (np.ndarray): (4, 4) local map frame -> global frame (for ``pose``).
        weather (WeatherParams): lighting and atmosphere.
        image_size (tuple[int, int]): (width, height).
        drive (dict): speed, start station, lateral wander and body-motion parameters.
        materials (dict): colours and texture parameters of the surfaces.
        config (SyntheticSceneConfig): the configuration it was drawn from.
        seed_key (tuple[int, ...]): the seed words of the segment generator.
        assets (dict): lazily built render assets (``render_assets.segment_assets``).
    """

    split: str
    index: int
    name: str
    base_timestamp: int
    road: RoadModel
    layout: LaneLayout
    intrinsic: np.ndarray
    extrinsic: np.ndarray
    map_to_global: np.ndarray
    weather: WeatherParams
    image_size: Tuple[int, int]
    drive: dict
    materials: dict
    config: SyntheticSceneConfig
    seed_key: Tuple[int, ...]
    assets: dict = field(default_factory=dict, repr=False)


def split_code(split: str) -> int:
    """The seed word of a split: :data:`SPLIT_CODES`, or ``2 + crc32(name)`` for another name
    (lower-case letters, digits and ``_``; not ``test``, OpenLane's folder of frame lists), so
    every split draws its own scenes."""
    if split in SPLIT_CODES:
        return SPLIT_CODES[split]
    if not isinstance(split, str) or not _SPLIT_NAME.match(split) or split == 'test':
        raise ValueError(f'split must be "training", "validation" or a name of lower-case '
                         f'letters, digits and "_" other than "test" (e.g. '
                         f'"validation_shifted"), got {split!r}')
    return 2 + zlib.crc32(split.encode('utf-8'))


def rotation_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (3, 3) for x-forward/y-left/z-up frames."""
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw),
                              np.sin(yaw))
    rot_x = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    rot_y = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rot_z = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rot_z @ rot_y @ rot_x


def sample_weather(rng: np.random.Generator, cfg: SyntheticSceneConfig) -> WeatherParams:
    """Draw the weather kind from ``cfg.weather_probabilities``, then its parameters."""
    kinds = list(cfg.weather_probabilities)
    probs = np.asarray([cfg.weather_probabilities[k] for k in kinds], dtype=np.float64)
    kind = kinds[int(rng.choice(len(kinds), p=probs / probs.sum()))]
    if kind not in WEATHERS:
        raise ValueError(f'weather_probabilities has unknown weather "{kind}"; '
                         f'expected one of {WEATHERS}')
    ranges = cfg.weather_ranges[kind]
    full = cfg.max_visible_range
    jitter = rng.uniform(-1.0, 1.0, 3) * cfg.sky_colour_jitter
    if kind in ('day', 'dusk'):
        sky_top, sky_horizon, fog_colour = DAYLIGHT_COLOURS[kind]
        return WeatherParams(kind, full, rng.uniform(*ranges['fog_distance']),
                             rng.uniform(*ranges['ambient']), rng.uniform(*ranges['sun_shadows']),
                             tuple(np.array(sky_top) + jitter),
                             tuple(np.array(sky_horizon) + jitter), fog_colour)
    if kind == 'night':
        return WeatherParams(kind,
                             min(full, rng.uniform(*ranges['visible_range'])),
                             rng.uniform(*ranges['fog_distance']),
                             rng.uniform(*ranges['ambient']),
                             0.0, (25, 12, 8), (55, 40, 35), (30, 25, 25),
                             headlights=True,
                             streetlight_spacing=float(
                                 rng.choice([0.0, rng.uniform(*ranges['streetlight_spacing'])])))
    visible = min(full, rng.uniform(*ranges['visible_range']))
    grey = rng.uniform(*ranges['grey'])
    if kind == 'fog':
        return WeatherParams(kind, visible, visible / 2.0, rng.uniform(*ranges['ambient']), 0.0,
                             (grey, grey, grey), (grey, grey, grey), (grey, grey, grey))
    return WeatherParams(kind,
                         visible,
                         visible * 2.5,
                         rng.uniform(*ranges['ambient']),
                         0.0, (grey + 10, grey, grey - 5), (grey + 25, grey + 20, grey + 15),
                         (grey + 10, grey + 8, grey + 5),
                         wet=rng.uniform(*ranges['wet']))


def _segment_name(rng: np.random.Generator) -> str:
    high = int(rng.integers(10**8, 10**9))
    low = int(rng.integers(10**9, 10**10))
    start = int(rng.integers(0, 9000))
    return f'segment-{high}{low}_{start}_000_{start + 20}_000_with_camera_labels'


def _sample_camera(rng: np.random.Generator, cfg: SyntheticSceneConfig, width: int,
                   height: int) -> Tuple[np.ndarray, np.ndarray]:
    """(3, 3) intrinsic for the image size and (4, 4) Waymo camera -> vehicle extrinsic."""
    focal = width * cfg.focal_to_width * rng.uniform(*cfg.focal_jitter_range)
    # Rounded once here, so the matrices written to the JSON are exactly the ones used.
    intrinsic = np.round(
        np.array([[focal, 0.0, width * rng.uniform(*cfg.principal_x_range)],
                  [0.0, focal, height * rng.uniform(*cfg.principal_y_range)], [0.0, 0.0, 1.0]]),
        6)
    extrinsic = np.eye(4)
    extrinsic[:3, :3] = rotation_rpy(rng.uniform(*cfg.camera_roll_range),
                                     rng.uniform(*cfg.camera_pitch_range),
                                     rng.uniform(*cfg.camera_yaw_range))
    extrinsic[:3, 3] = (rng.uniform(*cfg.camera_forward_range),
                        rng.uniform(*cfg.camera_lateral_range),
                        rng.uniform(*cfg.camera_height_range))
    return intrinsic, np.round(extrinsic, 9)


def _sample_map_pose(rng: np.random.Generator, cfg: SyntheticSceneConfig) -> np.ndarray:
    """(4, 4) local map frame -> global frame: a random heading and place."""
    map_to_global = np.eye(4)
    map_to_global[:3, :3] = rotation_rpy(0.0, 0.0, rng.uniform(-np.pi, np.pi))
    map_to_global[:3, 3] = (rng.uniform(*cfg.global_xy_range), rng.uniform(*cfg.global_xy_range),
                            rng.uniform(*cfg.global_z_range))
    return map_to_global


def _sample_drive(rng: np.random.Generator, cfg: SyntheticSceneConfig, speed: float) -> dict:
    """Speed, lateral wander in the lane and the body's pitch/roll oscillation."""
    return dict(speed=speed,
                start_s=0.0,
                wander_amplitude=rng.uniform(*cfg.wander_amplitude_range),
                wander_period=rng.uniform(*cfg.wander_period_range),
                wander_phase=rng.uniform(0, 2 * np.pi),
                body_pitch=rng.uniform(*cfg.body_pitch_range),
                body_roll=rng.uniform(*cfg.body_roll_range),
                body_period=rng.uniform(*cfg.body_period_range),
                body_phase=rng.uniform(0, 2 * np.pi))


def _sample_materials(rng: np.random.Generator, cfg: SyntheticSceneConfig) -> dict:
    """Surface colours (BGR in [0, 1]) and texture strengths of the segment."""
    grey = np.array([1.0, 1.0, 1.0])
    return dict(
        asphalt=rng.uniform(*cfg.asphalt_range) * grey +
        rng.uniform(-cfg.asphalt_tint, cfg.asphalt_tint, 3),
        concrete=rng.uniform(*cfg.concrete_range) * grey +
        rng.uniform(-cfg.concrete_tint, cfg.concrete_tint, 3),
        verge=np.array(cfg.verge_colour) * rng.uniform(*cfg.verge_brightness_range) +
        rng.uniform(-cfg.verge_tint, cfg.verge_tint, 3),
        white=np.array([0.95, 0.95, 0.95]) * rng.uniform(*cfg.paint_brightness_range),
        yellow=np.array([0.15, 0.72, 0.92]) * rng.uniform(*cfg.paint_brightness_range),
        texture_strength=rng.uniform(*cfg.texture_strength_range),
        patch_strength=rng.uniform(*cfg.patch_strength_range),
        horizon_hills=rng.uniform(*cfg.horizon_hills_range))


def sample_segment(seed: int,
                   split: str,
                   index: int,
                   cfg: SyntheticSceneConfig,
                   image_size: Tuple[int, int],
                   weather: Optional[str] = None,
                   seed_split: Optional[str] = None) -> SegmentScene:
    """Draw one segment: name and time, road and layout, camera, map pose, weather, drive.

    Args:
        seed (int): dataset seed.
        split (str): 'training', 'validation' or another split name (:func:`split_code`).
        index (int): segment index within the split.
        cfg (SyntheticSceneConfig): ranges and probabilities.
        image_size (tuple[int, int]): (width, height) of the rendered images.
        weather (str, optional): force a weather kind (tests); drawn when None.
        seed_split (str, optional): draw from the seeds of this split name instead of
            ``split``'s (the files still go to ``split``): with the same config the segment is
            the other split's, with other ranges it is that drive with those ranges, as far as
            the draws line up (the generator draws road, camera, map pose, weather, drive and
            materials in that order).

    Returns:
        SegmentScene: the segment.
    """
    split_code(split)  # a valid name for the files
    code = split_code(seed_split or split)
    width, height = (int(v) for v in image_size)
    if width < 64 or height < 64:
        raise ValueError(f'image_size must be at least 64 x 64, got {image_size}')
    seed_key = (int(seed), code, int(index))
    rng = np.random.default_rng(seed_key)
    name = _segment_name(rng)
    base_timestamp = int(rng.integers(150 * 10**15, 160 * 10**15))
    speed = rng.uniform(*cfg.speed_range)
    travel = speed * cfg.frame_interval * max(cfg.frames_per_segment - 1, 0)
    road, layout = build_road(rng, cfg, sample_alignment(rng, cfg, travel), travel)
    intrinsic, extrinsic = _sample_camera(rng, cfg, width, height)
    map_to_global = _sample_map_pose(rng, cfg)
    weather_params = sample_weather(rng, cfg)
    if weather is not None:
        forced = replace(cfg, weather_probabilities={weather: 1.0})
        weather_params = sample_weather(np.random.default_rng(seed_key + (1, )), forced)
    return SegmentScene(split=split,
                        index=int(index),
                        name=name,
                        base_timestamp=base_timestamp,
                        road=road,
                        layout=layout,
                        intrinsic=intrinsic,
                        extrinsic=extrinsic,
                        map_to_global=map_to_global,
                        weather=weather_params,
                        image_size=(width, height),
                        drive=_sample_drive(rng, cfg, speed),
                        materials=_sample_materials(rng, cfg),
                        config=cfg,
                        seed_key=seed_key)
