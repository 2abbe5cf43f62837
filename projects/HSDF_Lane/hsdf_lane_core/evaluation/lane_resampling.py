# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Resample 3D lanes at fixed forward positions, bit for bit as the official kits do.

The OpenLane and Gen-LaneNet kits resample each lane with SciPy's ``interp1d`` (linear,
``fill_value='extrapolate'``, inputs not assumed sorted). That call

1. stably sorts the points by ``y`` (merge sort, so equal ``y`` keep their input order),
2. finds each sample with a left-sided ``searchsorted``, clipped to ``[1, n - 1]``, so the
   first and last segments are extended linearly beyond the lane ends,
3. evaluates ``(v_hi - v_lo) / (y_hi - y_lo) * (y_s - y_lo) + v_lo`` in exactly this order.

``np.interp`` is not a substitute: it clamps instead of extrapolating and returns ``v[k]``
exactly where the sample hits a knot, which differs from step 3 in the last bit. This module
performs the three steps for all lanes of a frame at once, so its output equals ``interp1d``
bit for bit (a unit test checks it against SciPy).
"""
from contextlib import nullcontext
from typing import Sequence, Tuple

import numpy as np


def resample_lanes_in_y(
        lanes: Sequence[np.ndarray],
        y_samples: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Linearly inter/extrapolate x(y) and z(y) of every lane at ``y_samples``.

    Args:
        lanes (Sequence[np.ndarray]): L lanes, each (n_i, 3) float64 ground-frame points
            (x, y, z) with n_i >= 2, in any order along y.
        y_samples (np.ndarray): (S,) float64 increasing sample positions.

    Returns:
        tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ``x`` (L, S), ``z`` (L, S),
        ``y_min`` (L,) and ``y_max`` (L,) of each lane's points. Two points with the same
        ``y`` at a lane end give non-finite samples, as they do in SciPy.
    """
    if len(lanes) == 0:
        return resample_grouped_lanes(np.zeros((0, 3)), np.zeros(0, dtype=np.int64), y_samples)
    counts = np.fromiter((lane.shape[0] for lane in lanes), dtype=np.int64, count=len(lanes))
    return resample_grouped_lanes(np.concatenate(lanes, axis=0), counts, y_samples)


def _samples_at_or_below(y: np.ndarray, y_samples: np.ndarray) -> np.ndarray:
    """``searchsorted(y_samples, y, side='right')``: the number of samples at or below each
    value.

    For samples at consecutive integers (the kits' 3, 4, ..., 102) it is
    ``clip(floor(y - y_0) + 1, 0, S)``, exactly: ``y - y_0`` is exact for y_0 / 2 <= y <=
    2 y_0 (Sterbenz) and for larger y below 2^53 (y_0 is then a multiple of the float spacing
    at y); beyond, and below y_0 / 2, rounding cannot move it across the clip bounds.
    """
    start = float(y_samples[0])
    if start.is_integer() and start > 0 and np.array_equal(
            y_samples, start + np.arange(y_samples.shape[0], dtype=np.float64)) and \
            not np.isnan(y).any():
        below = np.floor(y - start)
        below += 1
        np.clip(below, 0, y_samples.shape[0], out=below)
        return below.astype(np.int64)
    return np.searchsorted(y_samples, y, side='right')


def resample_grouped_lanes(
        points: np.ndarray, counts: np.ndarray,
        y_samples: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`resample_lanes_in_y` for lanes stored back to back.

    Args:
        points (np.ndarray): (N, 3) points of all lanes, lane after lane.
        counts (np.ndarray): (L,) int64 points per lane (each >= 2), summing to N.
        y_samples (np.ndarray): (S,) increasing sample positions.

    Returns:
        tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: as :func:`resample_lanes_in_y`.
    """
    return resample_lane_columns(points[:, 0], points[:, 1], points[:, 2], counts, y_samples)


def resample_lane_columns(
        x: np.ndarray, y: np.ndarray, z: np.ndarray, counts: np.ndarray,
        y_samples: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`resample_grouped_lanes` for the coordinates given as three (N,) arrays.

    Args:
        x (np.ndarray): (N,) x of the points of all lanes, lane after lane.
        y (np.ndarray): (N,) their y.
        z (np.ndarray): (N,) their z.
        counts (np.ndarray): (L,) int64 points per lane (each >= 2), summing to N.
        y_samples (np.ndarray): (S,) increasing sample positions.

    Returns:
        tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: as :func:`resample_lanes_in_y`.
    """
    num_lanes = counts.shape[0]
    num_samples = y_samples.shape[0]
    if num_lanes == 0:
        empty = np.zeros((0, num_samples))
        return empty, empty.copy(), np.zeros(0), np.zeros(0)
    if counts.min() < 2:
        raise ValueError('resampling needs at least 2 points per lane, got '
                         f'{int(counts.min())}')
    starts = np.cumsum(counts) - counts
    lane_ids = np.repeat(np.arange(num_lanes), counts)
    rising = y[1:] >= y[:-1]
    rising[starts[1:] - 1] = True  # lane boundaries
    if not rising.all():  # the stable sort is the identity when every lane already rises
        order = np.lexsort((y, lane_ids))
        x, y, z = x[order], y[order], z[order]
    # searchsorted(lane_y, y_samples) of every lane at once: a point lies below sample s
    # (y < y_s) exactly when the first sample above it, ``searchsorted(y_samples, y,
    # 'right')``, is <= s; so per lane, count the points by that sample and accumulate.
    first_sample_above = _samples_at_or_below(y, y_samples)
    points_by_sample = np.bincount(lane_ids * (num_samples + 1) + first_sample_above,
                                   minlength=num_lanes * (num_samples + 1))
    index = np.cumsum(points_by_sample.reshape(num_lanes, -1)[:, :num_samples], axis=1)
    np.clip(index, 1, (counts - 1)[:, None], out=index)
    index += starts[:, None]
    low = index - 1
    y_low = y[low]
    y_step = y[index] - y_low
    offset = y_samples - y_low
    x_low, z_low = x[low], z[low]
    # Two points with the same y at a lane end give inf/NaN samples, as they do in SciPy.
    with np.errstate(divide='ignore', invalid='ignore') if (y_step == 0).any() else nullcontext():
        x_out = (x[index] - x_low) / y_step * offset + x_low
        z_out = (z[index] - z_low) / y_step * offset + z_low
    return x_out, z_out, y[starts], y[starts + counts - 1]
