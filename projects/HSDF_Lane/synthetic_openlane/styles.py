# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Named scene styles: sets of :class:`SyntheticSceneConfig` overrides.

``default`` is the config as it is (the set ``tools/run_demo.py`` trains on). ``shifted`` changes
what an independent OpenLane-format set would: road textures and materials, shoulders, curbs
and verges (gravel instead of grass), lighting, the camera (height 1.4-2.4 m, pitch +-3 deg,
shorter focal lengths) and steeper grades up to tan(5 deg) = 8.7 %. It is the style of the
demo's second validation split ``validation_shifted`` (docs/data_preparation.md, "Styles and
extra validation splits").

``widened`` is a training style: every appearance and camera range of the default style
stretched in the directions that the demo's transfer diagnosis found to matter (road surface,
cross-section, camera; docs/cpu_demo.md, "What the shifted split changes"), with values of its
own, not the shifted style's. The mixture ``varied`` (:data:`STYLE_MIXTURES`) draws a training
set's segments from ``default`` and ``widened`` in turn, so the default validation split stays
in distribution while the training images vary what an independent set would.

The grade limit is the HSDF sampler's: its wedge holds heights ``|z| <= y tan(theta)`` at
forward distance ``y`` with theta = 5 deg, so a road climbing away steeper than tan(theta)
relative to the ego car is outside the sampled volume by construction. A
grade is the road's slope in the map frame; the ego car itself drives on a grade, so what the
camera sees is the difference of two grades, and steep enough sags and crests leave the wedge
even with every grade within the limit.
"""
import json
import math
import os.path as osp
from typing import Any, Dict, List, Optional, Tuple

from .scene_config import SyntheticSceneConfig, apply_overrides

#: tan(5 deg): the steepest grade of the shifted style (the HSDF sampler's default theta).
SAMPLER_GRADE_LIMIT = math.tan(math.radians(5.0))

_THREE_DEG = math.radians(3.0)

#: the shifted style's overrides, factor by factor (``tools/analysis_tools/style_factors.py``
#: measures a checkpoint on one factor at a time; dotted keys reach into dict fields).
SHIFTED_FACTORS: Dict[str, Dict[str, Any]] = dict(
    # road surface: lighter, worn asphalt with coarser texture, more repairs, dark tracks
    surface={
        'asphalt_range': (0.42, 0.62),
        'asphalt_tint': 0.04,
        'concrete_range': (0.62, 0.8),
        'texture_strength_range': (0.12, 0.24),
        'patch_strength_range': (0.1, 0.22),
        'albedo_blob_size': 6.0,
        'albedo_blob_width': 1.5,
        'repair_patch_spacing': 25.0,
        'tyre_track_albedo_range': (-0.12, -0.03),
    },
    # cross-section: narrow shoulders, fewer edge lines and curbs, gravel verges
    cross_section={
        'shoulder_range': (0.1, 1.0),
        'no_edge_line_shoulder': 0.1,
        'edge_line_probability': 0.6,
        'curb_probability': 0.3,
        'curb_width_range': (0.15, 0.3),
        'sidewalk_range': (0.8, 2.0),
        'verge_range': (2.0, 6.0),
        'verge_colour': (0.36, 0.44, 0.5),
        'verge_brightness_range': (0.6, 1.1),
        'side_slope_range': (-0.3, 0.45),
    },
    # lighting: more dusk, brighter and darker days, harder shadows, more shade casters
    lighting={
        'weather_probabilities': dict(day=0.4, dusk=0.25, night=0.15, fog=0.1, rain=0.1),
        'weather_ranges.day.ambient': (0.75, 1.3),
        'weather_ranges.day.sun_shadows': (0.5, 1.0),
        'weather_ranges.dusk.ambient': (0.45, 0.7),
        'tree_density_range': (3.0, 12.0),
        'pole_density_range': (1.0, 5.0),
    },
    # camera: height 1.4-2.4 m, pitch +-3 deg, wider fields of view
    camera={
        'camera_height_range': (1.4, 2.4),
        'camera_pitch_range': (-_THREE_DEG, _THREE_DEG),
        'camera_roll_range': (-0.02, 0.02),
        'focal_to_width': 0.9,
        'focal_jitter_range': (0.85, 1.15),
    },
    # vertical alignment: more and sharper crests and sags, grades up to tan(5 deg)
    grades={
        'max_grade': SAMPLER_GRADE_LIMIT,
        'vertical_curve_probability': 0.6,
        'initial_grade_range': (-0.05, 0.05),
        'strong_grade_change_range': (0.06, 0.14),
        'strong_vertical_curve_length_range': (30.0, 90.0),
    })

#: style name -> SyntheticSceneConfig overrides (dotted keys reach into dict fields).
SCENE_STYLES: Dict[str, Dict[str, Any]] = dict(
    default={},
    shifted={key: value for factor in SHIFTED_FACTORS.values() for key, value in factor.items()})

SCENE_STYLES['widened'] = {
    # road surface: from dark new to light worn asphalt, weak to coarse texture, more repairs
    'asphalt_range': (0.26, 0.68),
    'asphalt_tint': 0.05,
    'concrete_range': (0.52, 0.85),
    'texture_strength_range': (0.04, 0.28),
    'patch_strength_range': (0.02, 0.26),
    'albedo_blob_size': 8.0,
    'albedo_blob_width': 2.0,
    'repair_patch_spacing': 35.0,
    'tyre_track_albedo_range': (-0.15, 0.05),
    # cross-section: from no shoulder to wide ones, edge lines and curbs less often, dry verges
    'shoulder_range': (0.05, 3.0),
    'no_edge_line_shoulder': 0.2,
    'edge_line_probability': 0.5,
    'curb_probability': 0.45,
    'curb_width_range': (0.12, 0.42),
    'sidewalk_range': (0.6, 3.5),
    'verge_range': (1.0, 7.0),
    'verge_colour': (0.27, 0.4, 0.43),
    'verge_brightness_range': (0.5, 1.35),
    'verge_tint': 0.1,
    'side_slope_range': (-0.35, 0.5),
    'tree_density_range': (0.0, 14.0),
    'pole_density_range': (0.0, 6.0),
    # camera: height 1.3-2.6 m, pitch +-3.4 deg, focal lengths 0.74-1.10 x the width
    'camera_height_range': (1.3, 2.6),
    'camera_pitch_range': (-0.06, 0.06),
    'camera_roll_range': (-0.025, 0.025),
    'focal_to_width': 0.92,
    'focal_jitter_range': (0.8, 1.2),
    # vertical alignment: grades up to the sampler's limit
    'max_grade': SAMPLER_GRADE_LIMIT,
    'vertical_curve_probability': 0.5,
    'strong_grade_change_range': (0.05, 0.15),
}

#: training-set mixtures: name -> the styles whose configs draw the segments in turn
#: (segment i: style i mod n), see ``generate_synthetic_openlane(scene_config=[...])``.
STYLE_MIXTURES: Dict[str, Tuple[str, ...]] = dict(varied=('default', 'widened'))


def style_mixture(name: str,
                  base: Optional[SyntheticSceneConfig] = None) -> List[SyntheticSceneConfig]:
    """The scene configs of a style or a style mixture, in the order segments take them.

    Args:
        name (str): a key of :data:`SCENE_STYLES` (one config) or of :data:`STYLE_MIXTURES`.
        base (SyntheticSceneConfig, optional): the config the overrides apply to (defaults).

    Returns:
        list[SyntheticSceneConfig]: one config per style of the mixture.
    """
    if name in STYLE_MIXTURES:
        return [style_config(style, base) for style in STYLE_MIXTURES[name]]
    if name not in SCENE_STYLES:
        raise ValueError(f'unknown scene style or mixture {name!r}; expected one of '
                         f'{sorted(SCENE_STYLES) + sorted(STYLE_MIXTURES)}')
    return [style_config(name, base)]


#: in a generated set's root: split name -> the style or mixture it was generated with
STYLE_RECORD = 'synthetic_styles.json'


def record_styles(root: str, styles: Dict[str, str]) -> None:
    """Add ``split -> style`` entries to the root's :data:`STYLE_RECORD` (the named style or
    mixture a split was generated with, before any ``--set`` or ``--scene-config``)."""
    record = recorded_styles(root)
    record.update(styles)
    with open(osp.join(root, STYLE_RECORD), 'w') as handle:
        json.dump(record, handle, indent=1, sort_keys=True)


def recorded_styles(root: str) -> Dict[str, str]:
    """The root's :data:`STYLE_RECORD` (empty when the set has none: made before it existed,
    i.e. with the default style unless its maker says otherwise)."""
    path = osp.join(root, STYLE_RECORD)
    if not osp.isfile(path):
        return {}
    with open(path) as handle:
        return json.load(handle)


def style_config(style: str, base: Optional[SyntheticSceneConfig] = None) -> SyntheticSceneConfig:
    """The scene config of a named style.

    Args:
        style (str): a key of :data:`SCENE_STYLES`.
        base (SyntheticSceneConfig, optional): the config the overrides apply to (defaults).

    Returns:
        SyntheticSceneConfig: the validated config.
    """
    if style not in SCENE_STYLES:
        raise ValueError(f'unknown scene style {style!r}; expected one of '
                         f'{sorted(SCENE_STYLES)}')
    return apply_overrides(base or SyntheticSceneConfig(), SCENE_STYLES[style])
