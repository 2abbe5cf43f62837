# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Per-frame OpenLane 3D-lane evaluation: the official kit's ``bench()``, step for step.

Reproduces ``eval/LANE_evaluation/lane3d/eval_3D_lane.py`` of OpenDriveLab/OpenLane (commit
8a0ce6b) as described in DATA_AND_EVALUATION.md 2.2, vectorised over all GT x prediction pairs
of a frame:

1. GT: keep points with visibility > 0, then lanes with more than 1 point.
2. Predictions: keep a lane only if its *first* point has y < 102 and its *last* y > 3 (no
   sorting, so descending-y lanes vanish), prune to 0 < y < 200 and -10 < x < 10 (strict),
   keep lanes with more than 1 point. 3. GT: the same overlap test, prune and filter.
4. Resample at y = 3, 4, ..., 102 (``interp1d`` arithmetic, see :mod:`.lane_resampling`); a
   sample is visible if its x is in [-10, 10] and y lies in the lane's [min y, max y].
5. Keep lanes with more than 1 visible sample: these are ``gt_count`` / ``pred_count``.
6. Per pair: d = sqrt(dx^2 + dz^2) where both are visible, 0 where neither is, 1.5 where one
   is; ``num_match = #(d < 1.5) - #(both invisible)``; cost = int(sum d), set to 1 when the
   sum is in (0, 1).
7. Min-cost-flow assignment (:mod:`.lane_matching`); an assigned pair with cost < 150 is a
   match. Recall TP if num_match / visible GT samples >= 0.75, precision TP (counted
   separately) if num_match / visible prediction samples >= 0.75, category hit if the
   categories are equal or the prediction is 20 and the GT 21. Every match adds its mean
   |dx| and |dz| over both-visible samples at y <= 40 m (samples 0..37) and beyond (38..99),
   -1 when a range has none.

Mode ``'bevlanedet'`` is the variant that BEV-LaneDet, HeightLane and HSDF-Lane report
(DATA_AND_EVALUATION.md 2.5): GT keeps points with visibility == 1 only and drops lanes whose
first and last kept points are at most 3 m apart; the resampled prediction z is smoothed with
a zero-padded 3-tap moving average; categories are not scored.
"""
from dataclasses import dataclass, field
from functools import cached_property
from typing import Sequence, Tuple

import numpy as np

from .lane_matching import min_cost_lane_assignment
from .lane_resampling import resample_grouped_lanes

OFFICIAL_MODE = 'official'
BEVLANEDET_MODE = 'bevlanedet'
EVAL_MODES = (OFFICIAL_MODE, BEVLANEDET_MODE)


class OpenLaneInputError(ValueError):
    """Input that the evaluation cannot score (bad shape, NaN/inf, unreadable JSON ...)."""


@dataclass(frozen=True)
class OpenLaneProtocol:
    """Constants of the official OpenLane protocol (the kit's, independent of any BEV grid).

    Args:
        y_start (float): first forward sample in metres. Defaults to 3.
        y_stop (float): end of the sample range (exclusive). Defaults to 103.
        num_samples (int): number of forward samples. Defaults to 100 (1 m steps).
        x_range (tuple[float, float]): lateral evaluation window in metres.
        prune_y_range (tuple[float, float]): points outside (min, max) forward are dropped.
        dist_threshold (float): per-sample match distance in metres. Defaults to 1.5.
        ratio_threshold (float): matched-sample ratio for a TP. Defaults to 0.75.
        close_range (float): close/far split in metres (close = y <= it). Defaults to 40.
        bevlanedet_min_gt_length (float): GT lanes whose end points are at most this far
            apart are dropped in mode ``'bevlanedet'``. Defaults to 3.
    """

    y_start: float = 3.0
    y_stop: float = 103.0
    num_samples: int = 100
    x_range: Tuple[float, float] = (-10.0, 10.0)
    prune_y_range: Tuple[float, float] = (0.0, 200.0)
    dist_threshold: float = 1.5
    ratio_threshold: float = 0.75
    close_range: float = 40.0
    bevlanedet_min_gt_length: float = 3.0

    @cached_property
    def y_samples(self) -> np.ndarray:
        """(S,) forward sample positions, ``linspace(y_start, y_stop, S, endpoint=False)``."""
        samples = np.linspace(self.y_start, self.y_stop, self.num_samples, endpoint=False)
        samples.flags.writeable = False
        return samples

    @cached_property
    def close_index(self) -> int:
        """Index of the first sample beyond ``close_range`` (38 for the official constants)."""
        return int(np.flatnonzero(self.y_samples > self.close_range)[0])


OPENLANE_PROTOCOL = OpenLaneProtocol()


@dataclass
class OpenLaneFrameResult:
    """What one frame contributes to the global sums (the kit's ``bench()`` return values).

    The four error arrays have one entry per match (``match_count``), -1 where the range had
    no both-visible sample.
    """

    recall_tp: int = 0
    precision_tp: int = 0
    category_hits: int = 0
    gt_count: int = 0
    pred_count: int = 0
    match_count: int = 0
    x_error_close: np.ndarray = field(default_factory=lambda: np.zeros(0))
    x_error_far: np.ndarray = field(default_factory=lambda: np.zeros(0))
    z_error_close: np.ndarray = field(default_factory=lambda: np.zeros(0))
    z_error_far: np.ndarray = field(default_factory=lambda: np.zeros(0))


def check_eval_mode(mode: str) -> str:
    """Return ``mode`` if it names an evaluation mode, else raise ValueError."""
    if mode not in EVAL_MODES:
        raise ValueError(f'mode must be one of {EVAL_MODES}, got {mode!r}')
    return mode


def _check_lanes(lanes: Sequence, what: str, frame_name: str, allow_empty: bool) -> None:
    for idx, lane in enumerate(lanes):
        if not isinstance(lane, np.ndarray) or lane.ndim != 2 or lane.shape[1] != 3:
            shape = getattr(lane, 'shape', type(lane).__name__)
            raise OpenLaneInputError(f'{frame_name}: {what} lane {idx} must be an (n, 3) '
                                     f'array of (x, y, z) rows, got {shape}')
        if lane.shape[0] == 0 and not allow_empty:
            raise OpenLaneInputError(f'{frame_name}: {what} lane {idx} has no points')


def _group(lanes: Sequence[np.ndarray]) -> Tuple[np.ndarray, np.ndarray]:
    """All points back to back (N, 3) and the lane index of each point (N,)."""
    if len(lanes) == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    points = np.concatenate(lanes, axis=0).astype(np.float64, copy=False)
    lane_ids = np.repeat(np.arange(len(lanes)), [lane.shape[0] for lane in lanes])
    return points, lane_ids


def _lane_ends(lane_ids: np.ndarray, num_lanes: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points per lane (L,) and the index of each lane's first and last point (clipped to
    valid indices; meaningless for lanes without points)."""
    counts = np.bincount(lane_ids, minlength=num_lanes)
    first = np.cumsum(counts) - counts
    top = max(lane_ids.shape[0] - 1, 0)
    return counts, np.minimum(first, top), np.clip(first + counts - 1, 0, top)


def _crop_to_sample_range(points: np.ndarray, lane_ids: np.ndarray, num_lanes: int,
                          protocol: OpenLaneProtocol) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps 2/3 for all lanes at once: first/last-point overlap test (on the points as
    given), strict range prune, more than 1 point. Returns the kept points, their counts
    per kept lane and the indices of the kept lanes."""
    if points.shape[0] == 0:
        return points, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    y_samples = protocol.y_samples
    counts, first, last = _lane_ends(lane_ids, num_lanes)
    overlap = (counts > 0) & (points[first, 1] < y_samples[-1]) & (points[last, 1] > y_samples[0])
    x, y = points[:, 0], points[:, 1]
    keep = (overlap[lane_ids] & (y > protocol.prune_y_range[0]) & (y < protocol.prune_y_range[1]) &
            (x > protocol.x_range[0]) & (x < protocol.x_range[1]))
    points, lane_ids = points[keep], lane_ids[keep]
    counts = np.bincount(lane_ids, minlength=num_lanes)
    kept_lanes = np.flatnonzero(counts > 1)
    keep = (counts > 1)[lane_ids]
    return points[keep], counts[kept_lanes], kept_lanes


def _select_gt_points(points: np.ndarray, lane_ids: np.ndarray, visibility: np.ndarray,
                      num_lanes: int, mode: str,
                      protocol: OpenLaneProtocol) -> Tuple[np.ndarray, np.ndarray]:
    """Step 1 (and the BEV-LaneDet GT loader in that mode) for all GT points at once."""
    if mode == OFFICIAL_MODE:
        keep = visibility > 0
        return points[keep], lane_ids[keep]
    keep = visibility == 1.0
    points, lane_ids = points[keep], lane_ids[keep]
    counts, first, last = _lane_ends(lane_ids, num_lanes)
    if points.shape[0] == 0:
        return points, lane_ids
    long_enough = (counts > 0) & (np.sum(np.square(points[last] - points[first]), axis=1)
                                  > protocol.bevlanedet_min_gt_length**2)
    keep = long_enough[lane_ids]
    return points[keep], lane_ids[keep]


def _resample_visible(points: np.ndarray, counts: np.ndarray, what: str, frame_name: str,
                      protocol: OpenLaneProtocol) -> Tuple[np.ndarray, ...]:
    """Steps 4/5: resampled x, z (L, S), visibility (L, S) and the positions (among the
    given lanes) of the lanes kept by step 5."""
    y_samples = protocol.y_samples
    x, z, y_min, y_max = resample_grouped_lanes(points, counts, y_samples)
    if not (np.isfinite(x).all() and np.isfinite(z).all()):
        bad = int(np.flatnonzero(~(np.isfinite(x) & np.isfinite(z)).all(axis=1))[0])
        raise OpenLaneInputError(
            f'{frame_name}: a {what} lane (number {bad} after pruning) has two points with the '
            'same y at an end of its sampled range, so its resampled x/z are not finite '
            '(the official kit turns this into NaN errors); remove the duplicate point')
    visible = ((x >= protocol.x_range[0]) & (x <= protocol.x_range[1]) &
               (y_samples >= y_min[:, None]) & (y_samples <= y_max[:, None]))
    keep = visible.sum(axis=1) > 1
    return x[keep], z[keep], visible[keep], np.flatnonzero(keep)


def _mean_abs_error(diff: np.ndarray, both_visible: np.ndarray) -> np.ndarray:
    """Mean |diff| over both-visible samples per row, -1 where a row has none."""
    count = both_visible.sum(axis=-1)
    total = (diff * both_visible).sum(axis=-1)
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.where(count > 0, total / np.maximum(count, 1), -1.0)


def evaluate_frame(gt_lanes: Sequence[np.ndarray],
                   gt_visibility: Sequence[np.ndarray],
                   gt_categories: Sequence[int],
                   pred_lanes: Sequence[np.ndarray],
                   pred_categories: Sequence[int],
                   mode: str = OFFICIAL_MODE,
                   protocol: OpenLaneProtocol = OPENLANE_PROTOCOL,
                   frame_name: str = 'frame') -> OpenLaneFrameResult:
    """Score one frame with the official OpenLane protocol (or the ``'bevlanedet'`` variant).

    Args:
        gt_lanes (Sequence[np.ndarray]): GT lanes, each (n_i, 3) float ground-frame points
            (x right, y forward, z up), in annotation order.
        gt_visibility (Sequence[np.ndarray]): per GT lane (n_i,) visibility values.
        gt_categories (Sequence[int]): per GT lane OpenLane category id.
        pred_lanes (Sequence[np.ndarray]): predicted lanes, each (m_j, 3) ground-frame points
            in increasing y (a lane whose last point has y <= 3 is dropped, as in the kit).
        pred_categories (Sequence[int]): per predicted lane category id.
        mode (str): ``'official'`` (default) or ``'bevlanedet'``.
        protocol (OpenLaneProtocol): protocol constants. Defaults to the official ones.
        frame_name (str): name used in error messages (e.g. the JSON path).

    Returns:
        OpenLaneFrameResult: counts and per-match errors of the frame.

    Raises:
        OpenLaneInputError: on malformed lanes, mismatched lengths or non-finite values.
    """
    check_eval_mode(mode)
    if not (len(gt_lanes) == len(gt_visibility) == len(gt_categories)):
        raise OpenLaneInputError(
            f'{frame_name}: got {len(gt_lanes)} GT lanes, {len(gt_visibility)} visibility '
            f'arrays and {len(gt_categories)} categories')
    if len(pred_lanes) != len(pred_categories):
        raise OpenLaneInputError(f'{frame_name}: got {len(pred_lanes)} predicted lanes and '
                                 f'{len(pred_categories)} categories')
    _check_lanes(gt_lanes, 'GT', frame_name, allow_empty=True)
    _check_lanes(pred_lanes, 'predicted', frame_name, allow_empty=False)

    for idx, (lane, visibility) in enumerate(zip(gt_lanes, gt_visibility)):
        if np.shape(visibility) != (lane.shape[0], ):
            raise OpenLaneInputError(f'{frame_name}: GT lane {idx} has {lane.shape[0]} points '
                                     f'but visibility of shape {np.shape(visibility)}')
    gt_points, gt_ids = _group(gt_lanes)
    visibility = np.concatenate([np.asarray(v, dtype=np.float64) for v in gt_visibility]) \
        if len(gt_visibility) else np.zeros(0)
    if not np.isfinite(visibility).all():
        bad = int(gt_ids[~np.isfinite(visibility)][0])
        raise OpenLaneInputError(f'{frame_name}: GT lane {bad} visibility has NaN/inf')
    gt_points, gt_ids = _select_gt_points(gt_points, gt_ids, visibility, len(gt_lanes), mode,
                                          protocol)
    pred_points, pred_ids = _group(pred_lanes)
    for what, points, ids in (('GT', gt_points, gt_ids), ('predicted', pred_points, pred_ids)):
        finite = np.isfinite(points).all(axis=1)
        if not finite.all():
            raise OpenLaneInputError(f'{frame_name}: {what} lane {int(ids[~finite][0])} has '
                                     'NaN/inf coordinates' +
                                     (' among its visible points' if what == 'GT' else ''))
    gt_points, gt_counts, gt_lane_idx = _crop_to_sample_range(gt_points, gt_ids, len(gt_lanes),
                                                              protocol)
    pred_points, pred_counts, pred_lane_idx = _crop_to_sample_range(pred_points, pred_ids,
                                                                    len(pred_lanes), protocol)
    gt_x, gt_z, gt_vis, gt_keep = _resample_visible(gt_points, gt_counts, 'GT', frame_name,
                                                    protocol)
    pred_x, pred_z, pred_vis, pred_keep = _resample_visible(pred_points, pred_counts, 'predicted',
                                                            frame_name, protocol)
    gt_cats = np.asarray(gt_categories, dtype=np.int64)[gt_lane_idx[gt_keep]]
    pred_cats = np.asarray(pred_categories, dtype=np.int64)[pred_lane_idx[pred_keep]]
    if mode == BEVLANEDET_MODE and pred_z.shape[0] > 0:
        padded = np.pad(pred_z, ((0, 0), (1, 1)))
        third = 1.0 / 3.0
        pred_z = padded[:, :-2] * third + padded[:, 1:-1] * third + padded[:, 2:] * third
    result = OpenLaneFrameResult(gt_count=gt_x.shape[0], pred_count=pred_x.shape[0])
    if result.gt_count == 0 or result.pred_count == 0:
        return result

    dx = np.abs(gt_x[:, None, :] - pred_x[None, :, :])
    dz = np.abs(gt_z[:, None, :] - pred_z[None, :, :])
    both_visible = gt_vis[:, None, :] & pred_vis[None, :, :]
    one_visible = gt_vis[:, None, :] ^ pred_vis[None, :, :]
    dist = np.where(both_visible, np.sqrt(dx**2 + dz**2),
                    np.where(one_visible, protocol.dist_threshold, 0.0))
    both_invisible = protocol.num_samples - (both_visible | one_visible).sum(axis=-1)
    num_match = (dist < protocol.dist_threshold).sum(axis=-1) - both_invisible
    total = dist.sum(axis=-1)
    cost = np.where((total > 0) & (total < 1), 1, total.astype(np.int64))

    gt_idx, pred_idx, _ = min_cost_lane_assignment(cost)
    matched = cost[gt_idx, pred_idx] < protocol.dist_threshold * protocol.num_samples
    gt_idx, pred_idx = gt_idx[matched], pred_idx[matched]
    pair_match = num_match[gt_idx, pred_idx].astype(np.float64)
    result.match_count = int(gt_idx.shape[0])
    result.recall_tp = int(
        np.sum(pair_match / gt_vis[gt_idx].sum(axis=1) >= protocol.ratio_threshold))
    result.precision_tp = int(
        np.sum(pair_match / pred_vis[pred_idx].sum(axis=1) >= protocol.ratio_threshold))
    if mode == OFFICIAL_MODE:
        gt_cat, pred_cat = gt_cats[gt_idx], pred_cats[pred_idx]
        result.category_hits = int(
            np.sum((pred_cat == gt_cat) | ((pred_cat == 20) & (gt_cat == 21))))
    close = protocol.close_index
    pair_vis = both_visible[gt_idx, pred_idx]
    pair_dx, pair_dz = dx[gt_idx, pred_idx], dz[gt_idx, pred_idx]
    result.x_error_close = _mean_abs_error(pair_dx[:, :close], pair_vis[:, :close])
    result.x_error_far = _mean_abs_error(pair_dx[:, close:], pair_vis[:, close:])
    result.z_error_close = _mean_abs_error(pair_dz[:, :close], pair_vis[:, :close])
    result.z_error_far = _mean_abs_error(pair_dz[:, close:], pair_vis[:, close:])
    return result
