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
    num_lanes = counts.shape[0]
    num_samples = y_samples.shape[0]
    if num_lanes == 0:
        empty = np.zeros((0, num_samples))
        return empty, empty.copy(), np.zeros(0), np.zeros(0)
    if counts.min() < 2:
        raise ValueError('resampling needs at least 2 points per lane, got '
                         f'{int(counts.min())}')
    starts = np.zeros(num_lanes, dtype=np.int64)
    np.cumsum(counts[:-1], out=starts[1:])
    rising = np.diff(points[:, 1]) >= 0
    rising[starts[1:] - 1] = True  # lane boundaries
    if not rising.all():  # the stable sort is the identity when every lane already rises
        lane_ids = np.repeat(np.arange(num_lanes), counts)
        points = points[np.lexsort((points[:, 1], lane_ids))]
    sorted_y = np.ascontiguousarray(points[:, 1])
    values = points[:, [0, 2]]
    index = np.empty((num_lanes, num_samples), dtype=np.int64)
    for lane_idx, (start, stop) in enumerate(zip(starts.tolist(), (starts + counts).tolist())):
        index[lane_idx] = np.searchsorted(sorted_y[start:stop], y_samples)
    np.clip(index, 1, (counts - 1)[:, None], out=index)
    index += starts[:, None]
    low = index - 1
    y_low = sorted_y[low]
    with np.errstate(divide='ignore', invalid='ignore'):
        slope = (values[index] - values[low]) / (sorted_y[index] - y_low)[..., None]
        resampled = slope * (y_samples[None, :] - y_low)[..., None] + values[low]
    y_min = sorted_y[starts]
    y_max = sorted_y[starts + counts - 1]
    return resampled[..., 0], resampled[..., 1], y_min, y_max
