# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Step 1a, the road's alignment: curvature and grade along the road, and its unevenness.

The segment sampler (``segment_sampling.py``) calls :func:`sample_alignment` first; the lane
layout and the cross-section (``lane_layout.py``) are drawn on its ``s`` grid next. Each
function draws from the segment's generator in a fixed order (the order is part of the
dataset's definition: changing it changes every generated frame). All ranges come from
:class:`SyntheticSceneConfig`.
"""
from dataclasses import dataclass
from typing import Tuple

import numpy as np

from .scene_config import SyntheticSceneConfig

#: spacing of the road tables (m)
TABLE_STEP = 0.5
#: the tables start this far behind the segment's first frame (m)
TABLE_START = -80.0


@dataclass
class RoadAlignment:
    """The horizontal and vertical alignment of a segment's road on a uniform ``s`` grid.

    Args:
        s_grid (np.ndarray): (n,) arc lengths of the tables, ``TABLE_STEP`` apart.
        curvature (np.ndarray): (n,) signed horizontal curvature (1/m, left turns positive).
        grade (np.ndarray): (n,) longitudinal grade dz/ds.
        unevenness (np.ndarray): (n,) small height offsets along the road (m).
    """

    s_grid: np.ndarray
    curvature: np.ndarray
    grade: np.ndarray
    unevenness: np.ndarray

    @property
    def step(self) -> float:
        """Spacing of the tables (m)."""
        return TABLE_STEP


def sample_alignment(rng: np.random.Generator, cfg: SyntheticSceneConfig,
                     travel: float) -> RoadAlignment:
    """Curvature, grade and unevenness on tables long enough for a drive of ``travel`` metres.

    Args:
        rng (np.random.Generator): the segment's generator.
        cfg (SyntheticSceneConfig): the ranges.
        travel (float): distance the ego car drives over the segment (m).

    Returns:
        RoadAlignment: the tables.
    """
    s_low, s_high = TABLE_START, travel + cfg.render_range * 1.5 + 100.0
    s_grid = s_low + TABLE_STEP * np.arange(int(np.ceil((s_high - s_low) / TABLE_STEP)) + 1)
    knots_s, knots_k = curvature_knots(rng, cfg, s_low, s_high)
    curvature = np.interp(s_grid, knots_s, knots_k)
    knots_s, knots_g = grade_knots(rng, cfg, s_low, s_high)
    grade = np.interp(s_grid, knots_s, knots_g)
    return RoadAlignment(s_grid, curvature, grade, unevenness(rng, cfg, s_grid))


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
