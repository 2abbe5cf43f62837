# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""OpenLane 3D-lane evaluation: the official kit's per-frame ``bench()``, step for step.

Reproduces ``eval/LANE_evaluation/lane3d/eval_3D_lane.py`` of OpenDriveLab/OpenLane (commit
8a0ce6b) as described in ``docs/evaluation.md``, "Official mode":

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
(``docs/evaluation.md``, "BEV-LaneDet mode"): GT keeps points with visibility == 1 only and
drops lanes whose first and last kept points are at most 3 m apart; the resampled prediction
z is smoothed with a zero-padded 3-tap moving average; categories are not scored.

:func:`evaluate_frame_batch` runs steps 1-6 and 8 for many frames at once (all lanes of all
frames in one array, all GT x prediction pairs in another), so that NumPy's per-call cost is
shared by the frames; only the assignment of step 7 is per frame. Every number is computed by
the same element-wise operations and per-row reductions as for a single frame, so a batch
gives exactly the results of its frames scored one by one.
"""
from typing import List, Optional, Sequence, Tuple

import numpy as np

from .lane_matching import assign_lanes_in_frames
from .lane_resampling import resample_lane_columns
from .openlane_protocol import (BEVLANEDET_MODE, COUNT_KEYS, EVAL_MODES, OFFICIAL_MODE,
                                OPENLANE_PROTOCOL, FrameBatchResult, LaneGroups, LaneInputError,
                                OpenLaneFrameResult, OpenLaneProtocol, check_eval_mode)

__all__ = [
    'BEVLANEDET_MODE', 'EVAL_MODES', 'OFFICIAL_MODE', 'OPENLANE_PROTOCOL', 'FrameBatchResult',
    'LaneGroups', 'OpenLaneFrameResult', 'LaneInputError', 'OpenLaneProtocol',
    'check_eval_mode', 'evaluate_frame', 'evaluate_frame_batch'
]


def _first_last(lane_ids: np.ndarray, num_lanes: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points per lane (L,) and the index of each lane's first and last point (clipped to
    valid indices; meaningless for lanes without points). ``lane_ids`` must be sorted."""
    counts = np.bincount(lane_ids, minlength=num_lanes)
    ends = np.cumsum(counts)
    top = max(lane_ids.shape[0] - 1, 0)
    return counts, np.minimum(ends - counts, top), np.clip(ends - 1, 0, top)


def _select_points(xyz: np.ndarray, lane_ids: np.ndarray, visibility: np.ndarray,
                   lane_is_gt: np.ndarray, mode: str,
                   protocol: OpenLaneProtocol) -> Tuple[np.ndarray, np.ndarray]:
    """Step 1 (and the BEV-LaneDet GT loader in that mode) on (3, N) points; predictions
    have visibility 1."""
    if mode == OFFICIAL_MODE:
        keep = visibility > 0
        return (xyz, lane_ids) if keep.all() else (np.compress(keep, xyz, axis=1), lane_ids[keep])
    keep = visibility == 1.0
    xyz, lane_ids = np.compress(keep, xyz, axis=1), lane_ids[keep]
    if xyz.shape[1] == 0:
        return xyz, lane_ids
    counts, first, last = _first_last(lane_ids, lane_is_gt.shape[0])
    length_sq = np.sum(np.square(xyz[:, last] - xyz[:, first]), axis=0)
    too_short = lane_is_gt & (counts > 0) & (length_sq <= protocol.bevlanedet_min_gt_length**2)
    keep = ~too_short[lane_ids]
    return np.compress(keep, xyz, axis=1), lane_ids[keep]


def _crop_to_sample_range(xyz: np.ndarray, lane_ids: np.ndarray, num_lanes: int,
                          protocol: OpenLaneProtocol) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps 2/3 on (3, N) points: first/last-point overlap test (on the points as given),
    strict range prune, more than 1 point. Returns the kept points, their counts per kept
    lane and the indices of the kept lanes."""
    if xyz.shape[1] == 0:
        return xyz, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    y_samples = protocol.y_samples
    counts, first, last = _first_last(lane_ids, num_lanes)
    x, y = xyz[0], xyz[1]
    overlap = (counts > 0) & (y[first] < y_samples[-1]) & (y[last] > y_samples[0])
    low, high = protocol.x_range
    inside_x = np.abs(x) < high if low == -high else (x > low) & (x < high)
    keep = inside_x & (y > protocol.prune_y_range[0]) & (y < protocol.prune_y_range[1])
    for lane in np.flatnonzero(~overlap & (counts > 0)).tolist():  # few lanes fail the test
        keep[first[lane]:last[lane] + 1] = False
    counts = np.bincount(lane_ids[keep], minlength=num_lanes)
    long_enough = counts > 1
    if (counts == 1).any():  # drop the single points left of some lanes
        keep &= long_enough[lane_ids]
    kept_lanes = np.flatnonzero(long_enough)
    # np.compress along axis 1 is several times faster than xyz[:, keep].
    return (xyz if keep.all() else np.compress(keep, xyz, axis=1)), counts[kept_lanes], kept_lanes


def _mean_abs_errors(dx: np.ndarray, dz: np.ndarray,
                     both_visible: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Mean |dx| and |dz| over the both-visible samples of each row (M, S'), -1 where a row
    has none (the kit's sum(d * visible) / sum(visible))."""
    count = np.count_nonzero(both_visible, axis=-1)
    weight = both_visible.astype(np.float64)
    denominator = np.maximum(count, 1)
    return tuple(
        np.where(count > 0, (diff * weight).sum(axis=-1) / denominator, -1.0) for diff in (dx, dz))


def _assign(cost: np.ndarray, num_gt: np.ndarray, num_pred: np.ndarray, pair_start: np.ndarray,
            match_cost: float) -> np.ndarray:
    """Step 7: the indices (into ``cost``) of the matched pairs of all frames, in frame order
    and by GT within a frame. Frames whose every cost is >= ``match_cost`` cannot match
    whatever the assignment, so they are not assigned."""
    has_pairs = num_gt * num_pred > 0
    if not has_pairs.any():
        return np.zeros(0, dtype=np.int64)
    can_match = np.zeros_like(has_pairs)
    can_match[has_pairs] = np.minimum.reduceat(cost, pair_start[has_pairs]) < match_cost
    pairs, _ = assign_lanes_in_frames(cost, num_gt, num_pred, can_match)
    return pairs[cost[pairs] < match_cost]


def _score_pairs(x: np.ndarray, z: np.ndarray, visible: np.ndarray, row_visible: np.ndarray,
                 categories: np.ndarray, num_gt: np.ndarray, num_pred: np.ndarray, mode: str,
                 protocol: OpenLaneProtocol) -> FrameBatchResult:
    """Steps 6-8 for resampled lanes (R, S) ordered frame by frame, GT before predictions;
    ``row_visible`` (R,) is the number of visible samples of each."""
    num_frames = num_gt.shape[0]
    num_pairs = num_gt * num_pred
    pair_start = np.cumsum(num_pairs) - num_pairs
    row_start = np.cumsum(num_gt + num_pred) - num_gt - num_pred
    pair_frame = np.repeat(np.arange(num_frames), num_pairs)
    in_frame = np.arange(pair_frame.shape[0]) - pair_start[pair_frame]
    columns = num_pred[pair_frame]
    gt_row = row_start[pair_frame] + in_frame // np.maximum(columns, 1)
    pred_row = row_start[pair_frame] + num_gt[pair_frame] + in_frame % np.maximum(columns, 1)
    dx = x[gt_row] - x[pred_row]  # signed: squared here, |dx| only for the matches below
    dz = z[gt_row] - z[pred_row]
    gt_vis, pred_vis = visible[gt_row], visible[pred_row]
    both_visible = gt_vis & pred_vis
    dist = np.sqrt(dx**2 + dz**2)
    # num_match = #(d < 1.5) - #(both invisible) counts the close both-visible samples.
    num_match = np.count_nonzero(both_visible & (dist < protocol.dist_threshold), axis=-1)
    dist = np.where(both_visible, dist, (gt_vis ^ pred_vis) * protocol.dist_threshold)
    total = dist.sum(axis=-1)
    cost = np.where((total > 0) & (total < 1), 1, total.astype(np.int64))
    pairs = _assign(cost, num_gt, num_pred, pair_start,
                    protocol.dist_threshold * protocol.num_samples)
    frame = pair_frame[pairs]
    gt_row, pred_row = gt_row[pairs], pred_row[pairs]
    pair_match = num_match[pairs].astype(np.float64)
    recall_hit = pair_match / row_visible[gt_row] >= protocol.ratio_threshold
    precision_hit = pair_match / row_visible[pred_row] >= protocol.ratio_threshold
    gt_cat, pred_cat = categories[gt_row], categories[pred_row]
    category_hit = ((pred_cat == gt_cat) | ((pred_cat == 20) & (gt_cat == 21))) & \
        (mode == OFFICIAL_MODE)
    counts = np.zeros((num_frames, len(COUNT_KEYS)), dtype=np.int64)
    for column, hits in enumerate((recall_hit, precision_hit, category_hit)):
        counts[:, column] = np.bincount(frame[hits], minlength=num_frames)
    counts[:, 3], counts[:, 4] = num_gt, num_pred
    counts[:, 5] = np.bincount(frame, minlength=num_frames)
    close = protocol.close_index
    pair_vis, pair_dx, pair_dz = both_visible[pairs], np.abs(dx[pairs]), np.abs(dz[pairs])
    x_close, z_close = _mean_abs_errors(pair_dx[:, :close], pair_dz[:, :close], pair_vis[:, :close])
    x_far, z_far = _mean_abs_errors(pair_dx[:, close:], pair_dz[:, close:], pair_vis[:, close:])
    return FrameBatchResult(counts, x_close, x_far, z_close, z_far)


def _describe_lane(lane: int, lane_frame: np.ndarray, lane_is_gt: np.ndarray,
                   frame_lane_start: np.ndarray) -> Tuple[int, str, int]:
    """(frame, 'GT' or 'predicted', index of the lane among them) of a lane of the batch."""
    frame = int(lane_frame[lane])
    first_of_kind = frame_lane_start[frame] if lane_is_gt[lane] else \
        frame_lane_start[frame] + int(np.count_nonzero(lane_is_gt & (lane_frame == frame)))
    return frame, 'GT' if lane_is_gt[lane] else 'predicted', int(lane - first_of_kind)


def _evaluate_batch(frames: Sequence[Tuple[LaneGroups, LaneGroups]], names: Sequence[str],
                    mode: str, protocol: OpenLaneProtocol) -> FrameBatchResult:
    groups = [group for gt_pred in frames for group in gt_pred]  # frame by frame, GT first
    lanes_per_group = np.array([group.counts.shape[0] for group in groups], dtype=np.int64)
    num_lanes = int(lanes_per_group.sum())
    lane_group = np.repeat(np.arange(len(groups)), lanes_per_group)
    lane_frame, lane_is_gt = lane_group // 2, lane_group % 2 == 0
    frame_lane_start = (np.cumsum(lanes_per_group) - lanes_per_group)[::2]
    counts = np.concatenate([group.counts for group in groups]).astype(np.int64, copy=False)
    lane_ids = np.repeat(np.arange(num_lanes), counts)
    xyz = np.concatenate([group.points.T for group in groups], axis=1).astype(np.float64,
                                                                              copy=False)
    visibility = np.concatenate(
        [part for gt, pred in frames for part in (gt.visibility, np.ones(pred.points.shape[0]))])
    categories = np.concatenate([group.categories for group in groups]).astype(np.int64)

    if not np.isfinite(visibility).all():
        frame, _, lane = _describe_lane(int(lane_ids[~np.isfinite(visibility)][0]), lane_frame,
                                        lane_is_gt, frame_lane_start)
        raise LaneInputError(f'{names[frame]}: GT lane {lane} visibility has NaN/inf')
    xyz, lane_ids = _select_points(xyz, lane_ids, visibility, lane_is_gt, mode, protocol)
    if not np.isfinite(xyz).all():
        bad = int(lane_ids[~np.isfinite(xyz).all(axis=0)][0])
        frame, what, lane = _describe_lane(bad, lane_frame, lane_is_gt, frame_lane_start)
        raise LaneInputError(f'{names[frame]}: {what} lane {lane} has NaN/inf coordinates' +
                                 (' among its visible points' if what == 'GT' else ''))
    xyz, counts, lanes = _crop_to_sample_range(xyz, lane_ids, num_lanes, protocol)
    y_samples = protocol.y_samples
    x, z, y_min, y_max = resample_lane_columns(xyz[0], xyz[1], xyz[2], counts, y_samples)
    finite = np.isfinite(x).all(axis=1) & np.isfinite(z).all(axis=1)
    if not finite.all():
        bad = int(lanes[np.flatnonzero(~finite)[0]])
        frame, what, _ = _describe_lane(bad, lane_frame, lane_is_gt, frame_lane_start)
        kind = lanes[(lane_frame[lanes] == frame) & (lane_is_gt[lanes] == lane_is_gt[bad])]
        raise LaneInputError(
            f'{names[frame]}: a {what} lane (number {int(np.flatnonzero(kind == bad)[0])} after '
            'pruning) has two points with the same y at an end of its sampled range, so its '
            'resampled x/z are not finite (the official kit turns this into NaN errors); '
            'remove the duplicate point')
    visible = ((x >= protocol.x_range[0]) & (x <= protocol.x_range[1]) &
               (y_samples >= y_min[:, None]) & (y_samples <= y_max[:, None]))
    row_visible = np.count_nonzero(visible, axis=1)
    rows = np.flatnonzero(row_visible > 1)
    lanes = lanes[rows]
    x, z, visible, row_visible = x[rows], z[rows], visible[rows], row_visible[rows]
    num_gt = np.bincount(lane_frame[lanes[lane_is_gt[lanes]]], minlength=len(frames))
    num_pred = np.bincount(lane_frame[lanes[~lane_is_gt[lanes]]], minlength=len(frames))
    if mode == BEVLANEDET_MODE:
        padded = np.pad(z, ((0, 0), (1, 1)))
        third = 1.0 / 3.0
        smoothed = padded[:, :-2] * third + padded[:, 1:-1] * third + padded[:, 2:] * third
        z = np.where(lane_is_gt[lanes][:, None], z, smoothed)
    return _score_pairs(x, z, visible, row_visible, categories[lanes], num_gt, num_pred, mode,
                        protocol)


def evaluate_frame_batch(frames: Sequence[Tuple[LaneGroups, LaneGroups]],
                         mode: str = OFFICIAL_MODE,
                         protocol: OpenLaneProtocol = OPENLANE_PROTOCOL,
                         frame_names: Optional[Sequence[str]] = None) -> FrameBatchResult:
    """Score several frames at once; equal to scoring them one by one with
    :func:`evaluate_frame`.

    Args:
        frames (Sequence[tuple[LaneGroups, LaneGroups]]): per frame its (GT, prediction)
            lanes; GT points in annotation order, prediction points in increasing y.
        mode (str): ``'official'`` (default) or ``'bevlanedet'``.
        protocol (OpenLaneProtocol): protocol constants. Defaults to the official ones.
        frame_names (Sequence[str], optional): names used in error messages (default: the
            GT ``file_path``).

    Returns:
        FrameBatchResult: (F, 6) counts and the per-match errors in frame order.

    Raises:
        LaneInputError: on NaN/inf values or duplicate end points, naming the first
            frame (in order) that has one, as a frame-by-frame run would.
    """
    check_eval_mode(mode)
    names = list(frame_names) if frame_names is not None else [gt.file_path for gt, _ in frames]
    if len(frames) == 0:
        return FrameBatchResult(np.zeros((0, len(COUNT_KEYS)), dtype=np.int64),
                                *[np.zeros(0) for _ in range(4)])
    try:
        return _evaluate_batch(frames, names, mode, protocol)
    except LaneInputError:
        if len(frames) == 1:
            raise
        for frame, name in zip(frames, names):  # re-raises the first frame's error
            _evaluate_batch([frame], [name], mode, protocol)
        raise


def _check_lanes(lanes: Sequence, what: str, frame_name: str, allow_empty: bool) -> None:
    for idx, lane in enumerate(lanes):
        if not isinstance(lane, np.ndarray) or lane.ndim != 2 or lane.shape[1] != 3:
            shape = getattr(lane, 'shape', type(lane).__name__)
            raise LaneInputError(f'{frame_name}: {what} lane {idx} must be an (n, 3) '
                                     f'array of (x, y, z) rows, got {shape}')
        if lane.shape[0] == 0 and not allow_empty:
            raise LaneInputError(f'{frame_name}: {what} lane {idx} has no points')


def _as_groups(lanes: Sequence[np.ndarray], visibility: List[np.ndarray],
               categories: Sequence[int]) -> LaneGroups:
    counts = np.array([lane.shape[0] for lane in lanes], dtype=np.int64)
    points = np.concatenate(lanes).astype(np.float64, copy=False) if len(lanes) else \
        np.zeros((0, 3))
    return LaneGroups('', points, counts,
                      np.concatenate(visibility) if visibility else np.zeros(0),
                      np.asarray(categories, dtype=np.int64).reshape(-1))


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
        LaneInputError: on malformed lanes, mismatched lengths or non-finite values.
    """
    check_eval_mode(mode)
    if not (len(gt_lanes) == len(gt_visibility) == len(gt_categories)):
        raise LaneInputError(
            f'{frame_name}: got {len(gt_lanes)} GT lanes, {len(gt_visibility)} visibility '
            f'arrays and {len(gt_categories)} categories')
    if len(pred_lanes) != len(pred_categories):
        raise LaneInputError(f'{frame_name}: got {len(pred_lanes)} predicted lanes and '
                                 f'{len(pred_categories)} categories')
    _check_lanes(gt_lanes, 'GT', frame_name, allow_empty=True)
    _check_lanes(pred_lanes, 'predicted', frame_name, allow_empty=False)
    for idx, (lane, visibility) in enumerate(zip(gt_lanes, gt_visibility)):
        if np.shape(visibility) != (lane.shape[0], ):
            raise LaneInputError(f'{frame_name}: GT lane {idx} has {lane.shape[0]} points '
                                     f'but visibility of shape {np.shape(visibility)}')
    gt = _as_groups(gt_lanes, [np.asarray(v, dtype=np.float64) for v in gt_visibility],
                    gt_categories)
    pred = _as_groups(pred_lanes, [np.ones(lane.shape[0]) for lane in pred_lanes], pred_categories)
    batch = evaluate_frame_batch([(gt, pred)], mode, protocol, [frame_name])
    return batch.frame_results()[0]
