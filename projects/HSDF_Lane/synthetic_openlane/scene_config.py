# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The distributions of the synthetic scenes, in one dataclass a user can override.

Every range a segment is drawn from lives in :class:`SyntheticSceneConfig`: road geometry, lane
layout and paint, camera, drive, weather and materials. ``(low, high)`` pairs are uniform ranges
(``rng.uniform(low, high)``; integer counts use numpy's half-open ``rng.integers(low, high)``
unless the field says otherwise); ``*_probability`` fields are Bernoulli probabilities and
``*_categories`` / ``*_kinds`` fields map a choice to its (unnormalised) weight.

:func:`apply_overrides` changes fields from ``key=value`` strings (``--set`` of
``tools/create_synthetic_openlane.py``); dotted keys reach into the dict fields, e.g.
``weather_ranges.night.ambient=(0.02,0.06)`` or ``weather_probabilities.fog=0.3``;
:func:`apply_config_options` applies that tool's ``--scene-config``, ``--frames-per-segment``
and ``--set`` in that order.
"""
import ast
import copy
import difflib
import json
from dataclasses import dataclass, field, fields, replace
from typing import Any, Dict, Iterable, Mapping, Optional, Tuple

Range = Tuple[float, float]


def _default_weather_ranges() -> Dict[str, Dict[str, Range]]:
    """Per weather kind: visibility, extinction length, light level, shadows, wetness, grey."""
    return dict(
        day=dict(fog_distance=(600.0, 1500.0), ambient=(0.9, 1.15), sun_shadows=(0.3, 0.8)),
        dusk=dict(fog_distance=(400.0, 900.0), ambient=(0.55, 0.75), sun_shadows=(0.2, 0.5)),
        night=dict(visible_range=(60.0, 90.0), fog_distance=(300.0, 700.0), ambient=(0.05, 0.12),
                   streetlight_spacing=(25.0, 45.0)),
        fog=dict(visible_range=(40.0, 75.0), grey=(175.0, 215.0), ambient=(0.65, 0.85)),
        rain=dict(visible_range=(70.0, 100.0), grey=(130.0, 170.0), ambient=(0.5, 0.7),
                  wet=(0.5, 1.0)))


@dataclass
class SyntheticSceneConfig:
    """Ranges and probabilities of the synthetic scenes (distances in metres, angles in rad).

    The defaults follow OpenLane/Waymo: a front camera about 2.1 m high and 1.5 m ahead of the
    rear axle, lanes 3-3.8 m wide, US dash patterns, grades up to 7 %. Groups of fields:
    drive and sampling; lane layout and paint; horizontal alignment (curvature); vertical
    alignment (grade), unevenness and cross-section; camera; weather; materials.
    """

    # --- drive and sampling
    frames_per_segment: int = 5
    frame_interval: float = 0.2
    speed_range: Range = (6.0, 25.0)
    wander_amplitude_range: Range = (0.0, 0.35)  # lateral drift of the ego car in its lane
    wander_period_range: Range = (4.0, 12.0)  # s
    body_pitch_range: Range = (0.0, 0.004)  # amplitude of the body's pitch oscillation
    body_roll_range: Range = (0.0, 0.003)
    body_period_range: Range = (0.8, 2.5)  # s
    max_visible_range: float = 120.0
    lane_max_range: float = 200.0
    lane_point_spacing: float = 0.75
    render_range: float = 320.0
    # --- lane layout and paint
    lane_count_range: Tuple[int, int] = (2, 5)  # inclusive
    lane_width_range: Range = (3.0, 3.8)
    lane_width_jitter: float = 0.15  # per-lane deviation from the segment's width (+-)
    divided_road_probability: float = 0.55
    edge_line_probability: float = 0.8
    two_way_left_edge_factor: float = 0.5  # left edge line of a two-way road: factor x the above
    curb_probability: float = 0.65
    curb_width_range: Range = (0.25, 0.4)
    shoulder_range: Range = (0.4, 2.5)
    no_edge_line_shoulder: float = 0.3  # paved margin beside a lane without an edge line
    sidewalk_range: Range = (1.5, 3.5)
    verge_range: Range = (1.0, 4.0)
    stripe_width_range: Range = (0.12, 0.18)
    stripe_gap_range: Range = (0.1, 0.2)  # between the two stripes of a double line
    dash_length_range: Range = (2.5, 4.5)
    dash_gap_range: Range = (4.0, 9.0)
    line_brightness_range: Range = (0.75, 1.0)
    divided_left_edge_categories: Dict[int, float] = field(
        default_factory=lambda: {8: 0.7, 2: 0.3})
    centre_line_categories: Dict[int, float] = field(
        default_factory=lambda: {10: 0.45, 8: 0.15, 7: 0.15, 9: 0.1, 11: 0.075, 12: 0.075})
    separator_categories: Dict[int, float] = field(
        default_factory=lambda: {1: 0.8, 2: 0.06, 4: 0.05, 3: 0.03, 5: 0.03, 6: 0.03})
    merge_split_probability: float = 0.35
    merge_split_kinds: Dict[str, float] = field(  # the left ones only on divided roads
        default_factory=lambda: dict(add_right=0.4, drop_right=0.4, add_left=0.1, drop_left=0.1))
    taper_length_range: Range = (40.0, 90.0)
    # --- horizontal alignment: straights, clothoid transitions, arcs and S-bends
    tight_curve_probability: float = 0.35
    tight_radius_range: Range = (110.0, 300.0)
    gentle_radius_range: Range = (400.0, 3000.0)
    tight_lead_straight_range: Range = (20.0, 80.0)  # straight before the first curve
    gentle_lead_straight_range: Range = (20.0, 150.0)
    transition_length_range: Range = (20.0, 50.0)  # clothoid into and out of an arc
    arc_length_range: Range = (30.0, 200.0)
    s_bend_probability: float = 0.4  # the next arc turns the other way without a straight
    straight_length_range: Range = (20.0, 200.0)
    # --- vertical alignment: constant grades joined by parabolic vertical curves
    vertical_curve_probability: float = 0.4  # a hilly segment
    max_grade: float = 0.07
    initial_grade_range: Range = (-0.03, 0.03)
    hilly_first_change_range: Range = (-10.0, 50.0)  # station of the first vertical curve
    gentle_first_change_offset_range: Range = (50.0, 200.0)  # after the segment's start
    strong_grade_change_range: Range = (0.05, 0.12)  # hilly: magnitude, random sign
    strong_vertical_curve_length_range: Range = (40.0, 120.0)
    gentle_grade_change_range: Range = (-0.03, 0.03)
    gentle_vertical_curve_length_range: Range = (100.0, 300.0)
    constant_grade_length_range: Range = (30.0, 150.0)
    unevenness_amplitude_range: Range = (0.005, 0.02)  # three sine waves along the road
    unevenness_wavelength_range: Range = (8.0, 40.0)
    # --- cross-section
    max_bank: float = 0.06
    bank_gain_range: Range = (5.0, 15.0)  # superelevation per unit curvature (1/m -> slope)
    cross_fall_range: Range = (-0.02, 0.02)  # divided roads only
    divided_crown_range: Range = (-0.0015, 0.0)  # quadratic crown coefficient (1/m)
    two_way_crown_range: Range = (-0.004, -0.001)
    side_slope_range: Range = (-0.2, 0.35)  # terrain beside the road, each side
    side_rise_limit_range: Range = (2.0, 8.0)
    # --- camera
    camera_height_range: Range = (2.0, 2.2)
    camera_forward_range: Range = (1.45, 1.6)
    camera_lateral_range: Range = (-0.03, 0.03)
    camera_pitch_range: Range = (-0.02, 0.035)
    camera_roll_range: Range = (-0.012, 0.012)
    camera_yaw_range: Range = (-0.012, 0.012)
    focal_to_width: float = 1.072
    focal_jitter_range: Range = (0.97, 1.03)
    principal_x_range: Range = (0.485, 0.505)  # fraction of the image width
    principal_y_range: Range = (0.49, 0.505)  # fraction of the image height
    global_xy_range: Range = (-3000.0, 3000.0)  # the segment's place in the global frame
    global_z_range: Range = (-50.0, 150.0)
    # --- weather
    weather_probabilities: Dict[str, float] = field(
        default_factory=lambda: dict(day=0.5, dusk=0.12, night=0.18, fog=0.1, rain=0.1))
    weather_ranges: Dict[str, Dict[str, Range]] = field(default_factory=_default_weather_ranges)
    sky_colour_jitter: float = 12.0  # BGR, +- per channel
    rain_streak_count_range: Tuple[int, int] = (80, 220)
    rain_streak_length_range: Range = (8.0, 28.0)  # px
    rain_streak_slant_range: Range = (-0.3, 0.1)
    # --- materials (grey levels in [0, 1], tints +- per channel)
    asphalt_range: Range = (0.32, 0.5)
    asphalt_tint: float = 0.02
    concrete_range: Range = (0.55, 0.72)
    concrete_tint: float = 0.03
    verge_colour: Tuple[float, float, float] = (0.18, 0.42, 0.3)  # BGR base (grass; gravel:
    # about (0.36, 0.44, 0.5)), scaled by verge_brightness_range
    verge_brightness_range: Range = (0.7, 1.2)
    verge_tint: float = 0.05
    paint_brightness_range: Range = (0.85, 1.0)
    texture_strength_range: Range = (0.06, 0.14)
    patch_strength_range: Range = (0.03, 0.12)
    horizon_hills_range: Range = (0.01, 0.06)
    # --- render assets of a segment (render_assets.py): surface raster, cast shadows, sky, skyline
    albedo_blob_size: float = 12.0  # along the road, of the coarse albedo variation (m)
    albedo_blob_width: float = 3.0  # across the road (m)
    albedo_detail_size: float = 3.0  # the finer octave: along (m)
    albedo_detail_width: float = 1.0  # and across (m)
    repair_patch_spacing: float = 60.0  # road length per repair patch (Poisson mean) (m)
    repair_patch_half_length_range: Range = (1.0, 6.0)
    repair_patch_half_width_range: Range = (0.5, 2.0)
    repair_patch_albedo_range: Range = (-0.12, 0.08)  # added to the albedo variation
    tyre_track_offset: float = 0.85  # either side of each lane centre (m)
    tyre_track_width: float = 0.35  # Gaussian half-width (m)
    tyre_track_albedo_range: Range = (-0.07, 0.04)  # one draw per segment (darker or polished)
    shadow_reach_range: Range = (0.5, 2.5)  # shadow length / object radius (low sun: long)
    tree_density_range: Range = (0.0, 8.0)  # trees per 100 m on each side (Poisson mean)
    tree_offset_range: Range = (0.5, 7.0)  # from the paved edge outwards (m)
    tree_radius_range: Range = (1.5, 4.5)  # crown radius (m)
    pole_density_range: Range = (0.0, 3.0)  # poles per 100 m on each side (Poisson mean)
    pole_offset_range: Range = (0.3, 2.0)  # from the paved edge outwards (m)
    pole_shadow_length_range: Range = (6.0, 16.0)  # (m)
    pole_shadow_width: float = 0.25  # (m)
    shadow_blur: float = 0.3  # Gaussian sigma of the shadow edges (m)
    cloud_cover_range: Range = (0.0, 1.0)  # day and dusk skies
    hill_count: int = 4  # sine components of the distant skyline
    hill_harmonic_range: Tuple[int, int] = (2, 12)  # cycles per circle, half-open
    hill_weight_range: Range = (0.3, 1.0)  # relative amplitude of each component
    treeline_amplitude_range: Range = (0.0, 0.006)  # skyline roughness (rad)
    sensor_noise: Dict[str, float] = field(  # grey-level sigma of the sensor noise per weather
        default_factory=lambda: dict(day=2.0, dusk=3.0, night=5.0, fog=2.0, rain=3.5))

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the field when a range, probability or weight is invalid."""
        for item in fields(self):
            value = getattr(self, item.name)
            if isinstance(item.default, tuple) and len(item.default) == 2:
                _check_range(item.name, value)
            elif item.name.endswith('_probability') and not 0.0 <= value <= 1.0:
                raise ValueError(f'SyntheticSceneConfig.{item.name} must be in [0, 1], '
                                 f'got {value}')
            elif item.name.endswith(('_categories', '_kinds', '_probabilities')):
                _check_weights(item.name, value)
        for kind, ranges in self.weather_ranges.items():
            for name, value in ranges.items():
                _check_range(f'weather_ranges.{kind}.{name}', value)
        for name in ('frames_per_segment', 'hill_count'):
            if getattr(self, name) < 1:
                raise ValueError(f'SyntheticSceneConfig.{name} must be >= 1, got '
                                 f'{getattr(self, name)}')
        for name in ('albedo_blob_size', 'albedo_blob_width', 'albedo_detail_size',
                     'albedo_detail_width', 'repair_patch_spacing', 'tyre_track_width',
                     'pole_shadow_width', 'shadow_blur'):
            if not getattr(self, name) > 0:
                raise ValueError(f'SyntheticSceneConfig.{name} must be > 0, got '
                                 f'{getattr(self, name)}')
        low, high = self.hill_harmonic_range
        if not 1 <= low < high:  # numpy's integers(low, high) needs low < high
            raise ValueError(f'SyntheticSceneConfig.hill_harmonic_range must be (low, high) with '
                             f'1 <= low < high (half-open), got {self.hill_harmonic_range}')
        if len(self.verge_colour) != 3 or not all(0.0 <= c <= 1.0 for c in self.verge_colour):
            raise ValueError(f'SyntheticSceneConfig.verge_colour must be three BGR values in '
                             f'[0, 1], got {self.verge_colour!r}')
        missing = sorted(set(self.weather_ranges) - set(self.sensor_noise))
        if missing or any(not sigma >= 0 for sigma in self.sensor_noise.values()):
            raise ValueError(f'SyntheticSceneConfig.sensor_noise must give every weather kind '
                             f'a sigma >= 0 (missing: {missing}), got {self.sensor_noise}')


def _check_range(name: str, value: Any) -> None:
    if (not isinstance(value, tuple) or len(value) != 2
            or not all(isinstance(v, (int, float)) for v in value) or value[0] > value[1]):
        raise ValueError(f'SyntheticSceneConfig.{name} must be a (low, high) pair with '
                         f'low <= high, got {value!r}')


def _check_weights(name: str, value: Any) -> None:
    if (not isinstance(value, dict) or not value or any(w < 0 for w in value.values())
            or sum(value.values()) <= 0):
        raise ValueError(f'SyntheticSceneConfig.{name} must map choices to non-negative '
                         f'weights with a positive sum, got {value!r}')


def _coerce(name: str, default: Any, value: Any) -> Any:
    """``value`` in the type of ``default``: tuples from lists, floats from ints, and dicts with
    the default's key type (JSON writes category ids as strings), recursively."""
    if isinstance(default, tuple):
        if not isinstance(value, (tuple, list)) or len(value) != len(default):
            raise ValueError(f'SyntheticSceneConfig.{name}: expected a pair like {default}, '
                             f'got {value!r}')
        return tuple(_coerce(name, d, v) for d, v in zip(default, value))
    if isinstance(default, dict):
        if not isinstance(value, dict):
            raise ValueError(f'SyntheticSceneConfig.{name}: expected a dict like {default}, '
                             f'got {value!r}')
        coerced = {}
        for key, item in value.items():
            key = _dict_key(default, str(key)) if isinstance(key, str) else key
            coerced[key] = _coerce(f'{name}.{key}', default[key], item) if key in default \
                else item
        return coerced
    if isinstance(default, (int, float)) and not isinstance(default, bool):
        if (not isinstance(value, (int, float)) or isinstance(value, bool)
                or (isinstance(default, int) and value != int(value))):
            raise ValueError(f'SyntheticSceneConfig.{name}: expected a '
                             f'{type(default).__name__} value, got {value!r}')
        return type(default)(value)
    return value


def parse_override(text: str) -> Tuple[str, Any]:
    """``'key=value'`` -> ``(key, value)``; the value is a Python literal (or a bare string)."""
    key, sep, raw = text.partition('=')
    if not sep or not key.strip():
        raise ValueError(f'scene override "{text}" must look like key=value')
    try:
        value = ast.literal_eval(raw.strip())
    except (ValueError, SyntaxError):
        value = raw.strip()
    return key.strip(), value


def apply_overrides(config: SyntheticSceneConfig,
                    overrides: Mapping[str, Any]) -> SyntheticSceneConfig:
    """A copy of ``config`` with fields changed (dotted keys reach into dict fields).

    Args:
        config (SyntheticSceneConfig): the starting point.
        overrides (Mapping[str, Any]): field name (or ``field.key[.key]``) -> value.

    Returns:
        SyntheticSceneConfig: the new, validated config.
    """
    values = {item.name: copy.deepcopy(getattr(config, item.name)) for item in fields(config)}
    for key, value in overrides.items():
        head, *path = key.split('.')
        if head not in values:
            close = difflib.get_close_matches(head, values, n=3)
            raise ValueError(f'SyntheticSceneConfig has no field "{head}"'
                             + (f' (did you mean {", ".join(close)}?)' if close else ''))
        if not path:
            values[head] = _coerce(head, values[head], value)
            continue
        node = values[head]
        for part in path[:-1]:
            if not isinstance(node, dict) or part not in node:
                raise ValueError(f'SyntheticSceneConfig.{key}: "{part}" is not a key of '
                                 f'{head}')
            node = node[part]
        leaf = _dict_key(node, path[-1])
        if leaf not in node and head == 'weather_ranges':
            raise ValueError(f'SyntheticSceneConfig.{key}: "{path[-1]}" is not a parameter of '
                             f'that weather (has {sorted(node)})')
        node[leaf] = _coerce(key, node[leaf], value) if leaf in node else value
    return replace(config, **values)


def _dict_key(node: dict, text: str) -> Any:
    """The key of ``node`` spelt ``text`` (integer keys such as category ids from digits)."""
    if text.lstrip('-').isdigit() and any(isinstance(k, int) for k in node):
        return int(text)
    return text


def config_from_overrides(overrides: Iterable[str],
                          base: SyntheticSceneConfig = None) -> SyntheticSceneConfig:
    """Apply ``key=value`` strings (in order) to ``base`` (the defaults when None)."""
    parsed = dict(parse_override(text) for text in overrides)
    return apply_overrides(base or SyntheticSceneConfig(), parsed)


def apply_config_options(config: SyntheticSceneConfig, scene_config: Optional[str] = None,
                         frames_per_segment: Optional[int] = None,
                         overrides: Iterable[str] = ()) -> SyntheticSceneConfig:
    """``config`` with a JSON file of fields, a segment length and ``key=value`` strings applied.

    Args:
        config (SyntheticSceneConfig): the starting point (e.g. a style's config).
        scene_config (str, optional): JSON file holding an object of field overrides (lists
            are read as tuples).
        frames_per_segment (int, optional): consecutive frames per drive.
        overrides (Iterable[str]): ``key=value`` strings, applied last.

    Returns:
        SyntheticSceneConfig: the new, validated config.
    """
    if scene_config:
        with open(scene_config) as handle:
            loaded = json.load(handle)
        if not isinstance(loaded, dict):
            raise ValueError(f'{scene_config}: expected a JSON object of config fields')
        loaded = {key: (tuple(v) if isinstance(v, list) else v) for key, v in loaded.items()}
        try:
            config = apply_overrides(config, loaded)
        except ValueError as error:
            raise ValueError(f'{scene_config}: {error}') from None
    if frames_per_segment is not None:
        config = apply_overrides(config, dict(frames_per_segment=frames_per_segment))
    return config_from_overrides(overrides, config)
