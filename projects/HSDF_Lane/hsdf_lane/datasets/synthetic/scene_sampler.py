# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Per-segment scene parameters: road geometry, lane layout, camera, weather and drive.

A *segment* is a short drive along one continuous road, like a Waymo/OpenLane segment. Everything
about it is drawn from one generator seeded with ``(seed, split, segment)``, so a segment is the
same whichever worker builds it and however many frames are generated.
"""
from dataclasses import dataclass, field, replace
from typing import Dict, Optional, Tuple

import numpy as np

from .lane_layout import LaneLayout, build_layout
from .road_model import RoadModel, RoadProfile

#: Split codes used in seeds (so training and validation never share a scene).
SPLIT_CODES = {'training': 0, 'validation': 1}
WEATHERS = ('day', 'dusk', 'night', 'fog', 'rain')


@dataclass
class SyntheticSceneConfig:
    """Ranges and probabilities of the synthetic scenes (all distances in metres).

    The defaults follow OpenLane/Waymo: a front camera about 2.1 m high and 1.5 m ahead of the
    rear axle, lanes 3-3.8 m wide, US dash patterns, grades up to 7 %.
    """

    frames_per_segment: int = 5
    frame_interval: float = 0.2
    speed_range: Tuple[float, float] = (6.0, 25.0)
    lane_count_range: Tuple[int, int] = (2, 5)
    lane_width_range: Tuple[float, float] = (3.0, 3.8)
    divided_road_probability: float = 0.55
    edge_line_probability: float = 0.8
    curb_probability: float = 0.65
    shoulder_range: Tuple[float, float] = (0.4, 2.5)
    sidewalk_range: Tuple[float, float] = (1.5, 3.5)
    verge_range: Tuple[float, float] = (1.0, 4.0)
    stripe_width_range: Tuple[float, float] = (0.12, 0.18)
    dash_length_range: Tuple[float, float] = (2.5, 4.5)
    dash_gap_range: Tuple[float, float] = (4.0, 9.0)
    merge_split_probability: float = 0.35
    taper_length_range: Tuple[float, float] = (40.0, 90.0)
    tight_curve_probability: float = 0.35
    tight_radius_range: Tuple[float, float] = (110.0, 300.0)
    gentle_radius_range: Tuple[float, float] = (400.0, 3000.0)
    vertical_curve_probability: float = 0.4
    max_grade: float = 0.07
    strong_grade_change_range: Tuple[float, float] = (0.05, 0.12)
    max_bank: float = 0.06
    camera_height_range: Tuple[float, float] = (2.0, 2.2)
    camera_forward_range: Tuple[float, float] = (1.45, 1.6)
    camera_pitch_range: Tuple[float, float] = (-0.02, 0.035)
    camera_roll_range: Tuple[float, float] = (-0.012, 0.012)
    camera_yaw_range: Tuple[float, float] = (-0.012, 0.012)
    focal_to_width: float = 1.072
    weather_probabilities: Dict[str, float] = field(
        default_factory=lambda: dict(day=0.5, dusk=0.12, night=0.18, fog=0.1, rain=0.1))
    max_visible_range: float = 120.0
    lane_max_range: float = 200.0
    lane_point_spacing: float = 0.75
    render_range: float = 320.0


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
        split (str): 'training' or 'validation'.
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
        assets (dict): lazily built render assets (textures), filled by the renderer.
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


def rotation_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (3, 3) for x-forward/y-left/z-up frames."""
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw),
                              np.sin(yaw))
    rot_x = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    rot_y = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rot_z = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rot_z @ rot_y @ rot_x


def _curvature_knots(rng: np.random.Generator, cfg: SyntheticSceneConfig, s_low: float,
                     s_high: float) -> Tuple[np.ndarray, np.ndarray]:
    """Piecewise-linear curvature: straights, clothoid transitions, arcs and S-bends."""
    tight = rng.random() < cfg.tight_curve_probability
    radius_range = cfg.tight_radius_range if tight else cfg.gentle_radius_range
    knots_s, knots_k = [s_low], [0.0]
    s = s_low + rng.uniform(20.0, 80.0) if tight else s_low + rng.uniform(20.0, 150.0)
    knots_s.append(s)
    knots_k.append(0.0)
    sign = rng.choice([-1.0, 1.0])
    while s < s_high:
        curvature = sign / rng.uniform(*radius_range)
        s += rng.uniform(20.0, 50.0)
        knots_s.append(s)
        knots_k.append(curvature)
        s += rng.uniform(30.0, 200.0)
        knots_s.append(s)
        knots_k.append(curvature)
        if rng.random() < 0.4:
            sign = -sign
        else:
            s += rng.uniform(20.0, 50.0)
            knots_s.append(s)
            knots_k.append(0.0)
            s += rng.uniform(20.0, 200.0)
            knots_s.append(s)
            knots_k.append(0.0)
            sign = rng.choice([-1.0, 1.0])
    return np.asarray(knots_s), np.asarray(knots_k)


def _grade_knots(rng: np.random.Generator, cfg: SyntheticSceneConfig, s_low: float,
                 s_high: float) -> Tuple[np.ndarray, np.ndarray]:
    """Piecewise-linear grade: constant grades joined by parabolic vertical curves."""
    hilly = rng.random() < cfg.vertical_curve_probability
    grade = rng.uniform(-0.03, 0.03)
    knots_s, knots_g = [s_low], [grade]
    s = rng.uniform(-10.0, 50.0) if hilly else s_low + rng.uniform(50.0, 200.0)
    while s < s_high:
        knots_s.append(s)
        knots_g.append(grade)
        if hilly:
            change = rng.uniform(*cfg.strong_grade_change_range) * rng.choice([-1.0, 1.0])
            length = rng.uniform(40.0, 120.0)
        else:
            change = rng.uniform(-0.03, 0.03)
            length = rng.uniform(100.0, 300.0)
        target = grade + change
        if abs(target) > cfg.max_grade:
            target = grade - change
        grade = float(np.clip(target, -cfg.max_grade, cfg.max_grade))
        s += length
        knots_s.append(s)
        knots_g.append(grade)
        s += rng.uniform(30.0, 150.0)
    return np.asarray(knots_s), np.asarray(knots_g)


def _sample_weather(rng: np.random.Generator, cfg: SyntheticSceneConfig) -> WeatherParams:
    kinds = list(cfg.weather_probabilities)
    probs = np.asarray([cfg.weather_probabilities[k] for k in kinds], dtype=np.float64)
    kind = kinds[int(rng.choice(len(kinds), p=probs / probs.sum()))]
    if kind not in WEATHERS:
        raise ValueError(f'weather_probabilities has unknown weather "{kind}"; '
                         f'expected one of {WEATHERS}')
    full = cfg.max_visible_range
    jitter = rng.uniform(-1.0, 1.0, 3) * 12.0
    if kind == 'day':
        return WeatherParams(kind, full, rng.uniform(600.0, 1500.0), rng.uniform(0.9, 1.15),
                             rng.uniform(0.3, 0.8), tuple(np.array([200, 140, 80]) + jitter),
                             tuple(np.array([235, 215, 200]) + jitter), (225, 220, 215))
    if kind == 'dusk':
        return WeatherParams(kind, full, rng.uniform(400.0, 900.0), rng.uniform(0.55, 0.75),
                             rng.uniform(0.2, 0.5), tuple(np.array([140, 90, 70]) + jitter),
                             tuple(np.array([120, 160, 235]) + jitter), (150, 160, 190))
    if kind == 'night':
        return WeatherParams(kind,
                             min(full, rng.uniform(60.0, 90.0)),
                             rng.uniform(300.0, 700.0),
                             rng.uniform(0.05, 0.12),
                             0.0, (25, 12, 8), (55, 40, 35), (30, 25, 25),
                             headlights=True,
                             streetlight_spacing=float(rng.choice([0.0, rng.uniform(25, 45)])))
    if kind == 'fog':
        visible = min(full, rng.uniform(40.0, 75.0))
        grey = rng.uniform(175.0, 215.0)
        return WeatherParams(kind, visible, visible / 2.0, rng.uniform(0.65, 0.85), 0.0,
                             (grey, grey, grey), (grey, grey, grey), (grey, grey, grey))
    visible = min(full, rng.uniform(70.0, 100.0))
    grey = rng.uniform(130.0, 170.0)
    return WeatherParams(kind,
                         visible,
                         visible * 2.5,
                         rng.uniform(0.5, 0.7),
                         0.0, (grey + 10, grey, grey - 5), (grey + 25, grey + 20, grey + 15),
                         (grey + 10, grey + 8, grey + 5),
                         wet=rng.uniform(0.5, 1.0))


def _segment_name(rng: np.random.Generator) -> str:
    high = int(rng.integers(10**8, 10**9))
    low = int(rng.integers(10**9, 10**10))
    start = int(rng.integers(0, 9000))
    return f'segment-{high}{low}_{start}_000_{start + 20}_000_with_camera_labels'


def sample_segment(seed: int,
                   split: str,
                   index: int,
                   cfg: SyntheticSceneConfig,
                   image_size: Tuple[int, int],
                   weather: Optional[str] = None) -> SegmentScene:
    """Draw one segment.

    Args:
        seed (int): dataset seed.
        split (str): 'training' or 'validation'.
        index (int): segment index within the split.
        cfg (SyntheticSceneConfig): ranges and probabilities.
        image_size (tuple[int, int]): (width, height) of the rendered images.
        weather (str, optional): force a weather kind (tests); drawn when None.

    Returns:
        SegmentScene: the segment.
    """
    if split not in SPLIT_CODES:
        raise ValueError(f'split must be one of {sorted(SPLIT_CODES)}, got "{split}"')
    width, height = (int(v) for v in image_size)
    if width < 64 or height < 64:
        raise ValueError(f'image_size must be at least 64 x 64, got {image_size}')
    seed_key = (int(seed), SPLIT_CODES[split], int(index))
    rng = np.random.default_rng(seed_key)
    name = _segment_name(rng)
    base_timestamp = int(rng.integers(150 * 10**15, 160 * 10**15))
    speed = rng.uniform(*cfg.speed_range)
    travel = speed * cfg.frame_interval * max(cfg.frames_per_segment - 1, 0)
    s_low, s_high, step = -80.0, travel + cfg.render_range * 1.5 + 100.0, 0.5
    s_grid = s_low + step * np.arange(int(np.ceil((s_high - s_low) / step)) + 1)
    knots_s, knots_k = _curvature_knots(rng, cfg, s_low, s_high)
    curvature = np.interp(s_grid, knots_s, knots_k)
    knots_s, knots_g = _grade_knots(rng, cfg, s_low, s_high)
    grade = np.interp(s_grid, knots_s, knots_g)
    waves = rng.uniform([0.005, 8.0, 0.0], [0.02, 40.0, 2 * np.pi], (3, 3))
    unevenness = sum(a * np.sin(2 * np.pi * s_grid / w + p) for a, w, p in waves)
    layout: LaneLayout = build_layout(rng, s_grid, cfg, (0.3 * travel + 15.0, travel + 60.0))
    divided = layout.divided
    gain = rng.uniform(5.0, 15.0)
    cross_fall = rng.uniform(-0.02, 0.02) if divided else 0.0
    bank = np.clip(cross_fall - gain * curvature, -cfg.max_bank, cfg.max_bank)
    crown = rng.uniform(-0.0015, 0.0) if divided else rng.uniform(-0.004, -0.001)
    profile = RoadProfile(s_start=s_low,
                          step=step,
                          curvature=curvature,
                          grade=grade,
                          unevenness=unevenness,
                          bank=bank,
                          crown=crown,
                          corridor_left=layout.corridor_left,
                          corridor_right=layout.corridor_right,
                          side_slope_left=rng.uniform(-0.2, 0.35),
                          side_slope_right=rng.uniform(-0.2, 0.35),
                          side_rise_limit=rng.uniform(2.0, 8.0))
    road = RoadModel(profile)
    focal = width * cfg.focal_to_width * rng.uniform(0.97, 1.03)
    # Rounded once here, so the matrices written to the JSON are exactly the ones used.
    intrinsic = np.round(
        np.array([[focal, 0.0, width * rng.uniform(0.485, 0.505)],
                  [0.0, focal, height * rng.uniform(0.49, 0.505)], [0.0, 0.0, 1.0]]), 6)
    extrinsic = np.eye(4)
    extrinsic[:3, :3] = rotation_rpy(rng.uniform(*cfg.camera_roll_range),
                                     rng.uniform(*cfg.camera_pitch_range),
                                     rng.uniform(*cfg.camera_yaw_range))
    extrinsic[:3, 3] = (rng.uniform(*cfg.camera_forward_range), rng.uniform(-0.03, 0.03),
                        rng.uniform(*cfg.camera_height_range))
    extrinsic = np.round(extrinsic, 9)
    map_to_global = np.eye(4)
    map_to_global[:3, :3] = rotation_rpy(0.0, 0.0, rng.uniform(-np.pi, np.pi))
    map_to_global[:3, 3] = (rng.uniform(-3000, 3000), rng.uniform(-3000,
                                                                  3000), rng.uniform(-50, 150))
    weather_params = _sample_weather(rng, cfg)
    if weather is not None:
        forced = replace(cfg, weather_probabilities={weather: 1.0})
        weather_params = _sample_weather(np.random.default_rng(seed_key + (1, )), forced)
    drive = dict(speed=speed,
                 start_s=0.0,
                 wander_amplitude=rng.uniform(0.0, 0.35),
                 wander_period=rng.uniform(4.0, 12.0),
                 wander_phase=rng.uniform(0, 2 * np.pi),
                 body_pitch=rng.uniform(0.0, 0.004),
                 body_roll=rng.uniform(0.0, 0.003),
                 body_period=rng.uniform(0.8, 2.5),
                 body_phase=rng.uniform(0, 2 * np.pi))
    materials = dict(
        asphalt=rng.uniform(0.32, 0.5) * np.array([1.0, 1.0, 1.0]) + rng.uniform(-0.02, 0.02, 3),
        concrete=rng.uniform(0.55, 0.72) * np.array([1.0, 1.0, 1.0]) + rng.uniform(-0.03, 0.03, 3),
        verge=np.array([0.18, 0.42, 0.3]) * rng.uniform(0.7, 1.2) + rng.uniform(-0.05, 0.05, 3),
        white=np.array([0.95, 0.95, 0.95]) * rng.uniform(0.85, 1.0),
        yellow=np.array([0.15, 0.72, 0.92]) * rng.uniform(0.85, 1.0),
        texture_strength=rng.uniform(0.06, 0.14),
        patch_strength=rng.uniform(0.03, 0.12),
        horizon_hills=rng.uniform(0.01, 0.06))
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
                        drive=drive,
                        materials=materials,
                        config=cfg,
                        seed_key=seed_key)
