# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Random road alignments: curvature and grade along the road, unevenness and cross-section.

Each function draws from the segment's generator in a fixed order (the order is part of the
dataset's definition: changing it changes every generated frame). All ranges come from
:class:`SyntheticSceneConfig`.
"""
from typing import Tuple

import numpy as np

from .lane_layout import LaneLayout
from .road_model import RoadProfile
from .scene_config import SyntheticSceneConfig


def curvature_knots(rng: np.random.Generator, cfg: SyntheticSceneConfig, s_low: float,
                    s_high: float) -> Tuple[np.ndarray, np.ndarray]:
    """Piecewise-linear curvature: straights, clothoid transitions, arcs and S-bends.

    Returns:
        tuple[np.ndarray, np.ndarray]: (k,) knot stations and (k,) curvatures (1/m).
    """
    tight = rng.random() < cfg.tight_curve_probability
    radius_range = cfg.tight_radius_range if tight else cfg.gentle_radius_range
    knots_s, knots_k = [s_low], [0.0]
    lead = cfg.tight_lead_straight_range if tight else cfg.gentle_lead_straight_range
    s = s_low + rng.uniform(*lead)
    knots_s.append(s)
    knots_k.append(0.0)
    sign = rng.choice([-1.0, 1.0])
    while s < s_high:
        curvature = sign / rng.uniform(*radius_range)
        s += rng.uniform(*cfg.transition_length_range)
        knots_s.append(s)
        knots_k.append(curvature)
        s += rng.uniform(*cfg.arc_length_range)
        knots_s.append(s)
        knots_k.append(curvature)
        if rng.random() < cfg.s_bend_probability:
            sign = -sign
        else:
            s += rng.uniform(*cfg.transition_length_range)
            knots_s.append(s)
            knots_k.append(0.0)
            s += rng.uniform(*cfg.straight_length_range)
            knots_s.append(s)
            knots_k.append(0.0)
            sign = rng.choice([-1.0, 1.0])
    return np.asarray(knots_s), np.asarray(knots_k)


def grade_knots(rng: np.random.Generator, cfg: SyntheticSceneConfig, s_low: float,
                s_high: float) -> Tuple[np.ndarray, np.ndarray]:
    """Piecewise-linear grade: constant grades joined by parabolic vertical curves.

    Returns:
        tuple[np.ndarray, np.ndarray]: (k,) knot stations and (k,) grades (dz/ds).
    """
    hilly = rng.random() < cfg.vertical_curve_probability
    grade = rng.uniform(*cfg.initial_grade_range)
    knots_s, knots_g = [s_low], [grade]
    if hilly:
        s = rng.uniform(*cfg.hilly_first_change_range)
    else:
        s = s_low + rng.uniform(*cfg.gentle_first_change_offset_range)
    while s < s_high:
        knots_s.append(s)
        knots_g.append(grade)
        if hilly:
            change = rng.uniform(*cfg.strong_grade_change_range) * rng.choice([-1.0, 1.0])
            length = rng.uniform(*cfg.strong_vertical_curve_length_range)
        else:
            change = rng.uniform(*cfg.gentle_grade_change_range)
            length = rng.uniform(*cfg.gentle_vertical_curve_length_range)
        target = grade + change
        if abs(target) > cfg.max_grade:
            target = grade - change
        grade = float(np.clip(target, -cfg.max_grade, cfg.max_grade))
        s += length
        knots_s.append(s)
        knots_g.append(grade)
        s += rng.uniform(*cfg.constant_grade_length_range)
    return np.asarray(knots_s), np.asarray(knots_g)


def unevenness(rng: np.random.Generator, cfg: SyntheticSceneConfig,
               s_grid: np.ndarray) -> np.ndarray:
    """(n,) small height undulations: the sum of three sine waves with random phases."""
    low = [cfg.unevenness_amplitude_range[0], cfg.unevenness_wavelength_range[0], 0.0]
    high = [cfg.unevenness_amplitude_range[1], cfg.unevenness_wavelength_range[1], 2 * np.pi]
    waves = rng.uniform(low, high, (3, 3))
    return sum(a * np.sin(2 * np.pi * s_grid / w + p) for a, w, p in waves)


def road_profile(rng: np.random.Generator, cfg: SyntheticSceneConfig, s_low: float, step: float,
                 alignment: Tuple[np.ndarray, np.ndarray, np.ndarray],
                 layout: LaneLayout) -> RoadProfile:
    """Cross-section (bank, crown, side terrain) around a sampled alignment.

    Args:
        rng (np.random.Generator): the segment's generator.
        cfg (SyntheticSceneConfig): ranges.
        s_low (float): station of the first table entry.
        step (float): table spacing (m).
        alignment (tuple): (n,) curvature, grade and unevenness tables.
        layout (LaneLayout): the lane layout (corridor and divided/two-way).

    Returns:
        RoadProfile: the road's tables.
    """
    curvature, grade, bumps = alignment
    divided = layout.divided
    gain = rng.uniform(*cfg.bank_gain_range)
    cross_fall = rng.uniform(*cfg.cross_fall_range) if divided else 0.0
    bank = np.clip(cross_fall - gain * curvature, -cfg.max_bank, cfg.max_bank)
    crown = (rng.uniform(*cfg.divided_crown_range)
             if divided else rng.uniform(*cfg.two_way_crown_range))
    return RoadProfile(s_start=s_low,
                       step=step,
                       curvature=curvature,
                       grade=grade,
                       unevenness=bumps,
                       bank=bank,
                       crown=crown,
                       corridor_left=layout.corridor_left,
                       corridor_right=layout.corridor_right,
                       side_slope_left=rng.uniform(*cfg.side_slope_range),
                       side_slope_right=rng.uniform(*cfg.side_slope_range),
                       side_rise_limit=rng.uniform(*cfg.side_rise_limit_range))
