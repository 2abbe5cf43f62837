# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Apollo-Sim 3D-lane evaluation: the Gen-LaneNet protocol with AP (``docs/evaluation.md``).

Per frame, as OpenLane's ``bench()`` (same samples y = 3..102, x window, 1.5 m, 75 %, 40 m
split, min-cost flow) except:

* GT is pruned by visibility, the first/last-point overlap test and a 3x wider x window
  (-30 < x < 30, 0 < y < 200), keeping lanes with more than 1 point; predictions are neither
  pruned nor filtered (each needs at least 2 points), so all of them count in ``pred_count``;
* there is no visible-sample filter; any sample where either lane is invisible has d = 1.5
  (no both-invisible = 0 rule), ``num_match = #(d < 1.5)``, cost = int(sum d);
* a range without both-visible samples has error 1.5 (not -1), and errors are averaged
  unfiltered; R = sum r / (sum gt + 1e-6), P likewise, F = 2RP / (R + P + 1e-6).

AP: R and P at lane-probability thresholds linspace(0.05, 0.95, 19) (a lane is kept if its
probability is > the threshold), with (R=1, P=0) prepended and (R=0, P=1) appended, P(R)
linearly interpolated (``interp1d`` arithmetic) and averaged at R = linspace(0.05, 0.95, 19).
F1 and the errors are those of the threshold with the highest F.
"""
from typing import Dict, List, Sequence

import numpy as np

from .lane_matching import min_cost_lane_assignment
from .lane_resampling import resample_lanes_in_y
from .lane_summary import ERROR_KEYS, LaneMetricAccumulator
from .openlane_protocol import (OPENLANE_PROTOCOL, LaneInputError, OpenLaneFrameResult,
                                OpenLaneProtocol)

APOLLO_PROB_THRESHOLDS = np.linspace(0.05, 0.95, 19)
APOLLO_RECALL_SAMPLES = np.linspace(0.05, 0.95, 19)
APOLLO_GT_X_SCALE = 3.0
ApolloFrameResult = OpenLaneFrameResult


def _prune_gt(lane: np.ndarray, visibility: np.ndarray, protocol: OpenLaneProtocol):
    lane = lane[visibility > 0]
    y_samples = protocol.y_samples
    if lane.shape[0] <= 1 or not (lane[0, 1] < y_samples[-1] and lane[-1, 1] > y_samples[0]):
        return None
    x, y = lane[:, 0], lane[:, 1]
    keep = ((y > protocol.prune_y_range[0]) & (y < protocol.prune_y_range[1]) &
            (x > APOLLO_GT_X_SCALE * protocol.x_range[0]) &
            (x < APOLLO_GT_X_SCALE * protocol.x_range[1]))
    lane = lane[keep]
    return lane if lane.shape[0] > 1 else None


def _resample(lanes: List[np.ndarray], protocol: OpenLaneProtocol):
    y_samples = protocol.y_samples
    x, z, y_min, y_max = resample_lanes_in_y(lanes, y_samples)
    visible = ((x >= protocol.x_range[0]) & (x <= protocol.x_range[1]) &
               (y_samples >= y_min[:, None]) & (y_samples <= y_max[:, None]))
    return x, z, visible


def _range_error(diff: np.ndarray, both_visible: np.ndarray, fill: float) -> np.ndarray:
    count = both_visible.sum(axis=-1)
    total = (diff * both_visible).sum(axis=-1)
    return np.where(count > 0, total / np.maximum(count, 1), fill)


def evaluate_apollo_frame(gt_lanes: Sequence[np.ndarray],
                          gt_visibility: Sequence[np.ndarray],
                          pred_lanes: Sequence[np.ndarray],
                          protocol: OpenLaneProtocol = OPENLANE_PROTOCOL,
                          frame_name: str = 'frame') -> ApolloFrameResult:
    """Score one Apollo-Sim frame (Gen-LaneNet ``bench``) for already thresholded lanes.

    Args:
        gt_lanes (Sequence[np.ndarray]): GT lanes, (n_i, 3) ground-frame points.
        gt_visibility (Sequence[np.ndarray]): per GT lane (n_i,) 0/1 visibility.
        pred_lanes (Sequence[np.ndarray]): predicted lanes, (m_j, 3) with m_j >= 2.
        protocol (OpenLaneProtocol): sampling constants. Defaults to the official ones.
        frame_name (str): name used in error messages.

    Returns:
        ApolloFrameResult: counts and per-match errors (``category_hits`` is 0).
    """
    if len(gt_lanes) != len(gt_visibility):
        raise LaneInputError(f'{frame_name}: {len(gt_lanes)} GT lanes but '
                                 f'{len(gt_visibility)} visibility arrays')
    for what, lanes in (('GT', gt_lanes), ('predicted', pred_lanes)):
        for idx, lane in enumerate(lanes):
            minimum = 1 if what == 'GT' else 2
            if lane.ndim != 2 or lane.shape[1] != 3 or lane.shape[0] < minimum or \
                    not np.isfinite(lane).all():
                raise LaneInputError(f'{frame_name}: {what} lane {idx} must be a finite '
                                         f'({minimum}+, 3) array, got shape {lane.shape}')
    gt_kept = []
    for lane, visibility in zip(gt_lanes, gt_visibility):
        visibility = np.asarray(visibility)
        if visibility.shape != (lane.shape[0], ):
            raise LaneInputError(f'{frame_name}: GT lane with {lane.shape[0]} points has '
                                     f'visibility of shape {visibility.shape}')
        lane = _prune_gt(lane, visibility, protocol)
        if lane is not None:
            gt_kept.append(lane)
    result = ApolloFrameResult(gt_count=len(gt_kept), pred_count=len(pred_lanes))
    if not gt_kept or not pred_lanes:
        return result
    with np.errstate(divide='ignore', invalid='ignore'):
        gt_x, gt_z, gt_vis = _resample(gt_kept, protocol)
        pred_x, pred_z, pred_vis = _resample(list(pred_lanes), protocol)
        if not (np.isfinite(pred_x).all() and np.isfinite(pred_z).all() and np.isfinite(gt_x).all()
                and np.isfinite(gt_z).all()):
            raise LaneInputError(f'{frame_name}: a lane has two points with the same y at '
                                     'an end of its sampled range; remove the duplicate')
        dx = np.abs(gt_x[:, None, :] - pred_x[None, :, :])
        dz = np.abs(gt_z[:, None, :] - pred_z[None, :, :])
        both_visible = gt_vis[:, None, :] & pred_vis[None, :, :]
        dist = np.where(both_visible, np.sqrt(dx**2 + dz**2), protocol.dist_threshold)
        num_match = (dist < protocol.dist_threshold).sum(axis=-1)
        cost = dist.sum(axis=-1).astype(np.int64)
        gt_idx, pred_idx, _ = min_cost_lane_assignment(cost)
        matched = cost[gt_idx, pred_idx] < protocol.dist_threshold * protocol.num_samples
        gt_idx, pred_idx = gt_idx[matched], pred_idx[matched]
        pair_match = num_match[gt_idx, pred_idx].astype(np.float64)
        result.match_count = int(gt_idx.shape[0])
        result.recall_tp = int(
            np.sum(pair_match / gt_vis[gt_idx].sum(axis=1) >= protocol.ratio_threshold))
        result.precision_tp = int(
            np.sum(pair_match / pred_vis[pred_idx].sum(axis=1) >= protocol.ratio_threshold))
    close, fill = protocol.close_index, protocol.dist_threshold
    pair_vis = both_visible[gt_idx, pred_idx]
    pair_dx, pair_dz = dx[gt_idx, pred_idx], dz[gt_idx, pred_idx]
    result.x_error_close = _range_error(pair_dx[:, :close], pair_vis[:, :close], fill)
    result.x_error_far = _range_error(pair_dx[:, close:], pair_vis[:, close:], fill)
    result.z_error_close = _range_error(pair_dz[:, :close], pair_vis[:, :close], fill)
    result.z_error_far = _range_error(pair_dz[:, close:], pair_vis[:, close:], fill)
    return result


def evaluate_apollo_frame_thresholds(gt_lanes: Sequence[np.ndarray],
                                     gt_visibility: Sequence[np.ndarray],
                                     pred_lanes: Sequence[np.ndarray],
                                     pred_probs: Sequence[float],
                                     thresholds: Sequence[float] = APOLLO_PROB_THRESHOLDS,
                                     frame_name: str = 'frame') -> List[ApolloFrameResult]:
    """:func:`evaluate_apollo_frame` once per probability threshold (lanes with prob > t)."""
    probs = np.asarray(pred_probs, dtype=np.float64).reshape(-1)
    if probs.shape[0] != len(pred_lanes):
        raise LaneInputError(f'{frame_name}: {len(pred_lanes)} predicted lanes but '
                                 f'{probs.shape[0]} probabilities')
    return [
        evaluate_apollo_frame(gt_lanes,
                              gt_visibility, [lane for lane, p in zip(pred_lanes, probs) if p > t],
                              frame_name=frame_name) for t in thresholds
    ]


def apollo_average_precision(recalls: Sequence[float], precisions: Sequence[float]) -> float:
    """Gen-LaneNet AP: mean interpolated precision at recall 0.05, 0.10, ..., 0.95.

    Args:
        recalls (Sequence[float]): (K,) recall per probability threshold.
        precisions (Sequence[float]): (K,) precision per threshold.

    Returns:
        float: AP, with (R=1, P=0) and (R=0, P=1) added as end points.
    """
    recall = np.concatenate([[1.0], np.asarray(recalls, dtype=np.float64), [0.0]])
    precision = np.concatenate([[0.0], np.asarray(precisions, dtype=np.float64), [1.0]])
    curve = np.stack([precision, recall, np.zeros_like(recall)], axis=1)
    with np.errstate(divide='ignore', invalid='ignore'):
        interpolated, _, _, _ = resample_lanes_in_y([curve], APOLLO_RECALL_SAMPLES)
    return float(np.mean(interpolated[0]))


def apollo_threshold_curve(accumulators: Sequence[LaneMetricAccumulator],
                           thresholds: Sequence[float] = APOLLO_PROB_THRESHOLDS
                           ) -> Dict[str, List[float]]:
    """Recall, precision and F per probability threshold (Gen-LaneNet's arithmetic).

    Args:
        accumulators (Sequence[LaneMetricAccumulator]): one per threshold, fed with
            :func:`evaluate_apollo_frame_thresholds` results.
        thresholds (Sequence[float]): the thresholds, same order.

    Returns:
        dict[str, list[float]]: ``prob_threshold``, ``recall`` = TP / (GT + 1e-6),
        ``precision`` = TP / (pred + 1e-6) and ``F1`` = 2RP / (R + P + 1e-6), one per threshold.
    """
    curve = dict(prob_threshold=[float(t) for t in thresholds], recall=[], precision=[], F1=[])
    for acc in accumulators:
        recall = acc.counts['recall_tp'] / (acc.counts['gt_count'] + 1e-6)
        precision = acc.counts['precision_tp'] / (acc.counts['pred_count'] + 1e-6)
        curve['recall'].append(recall)
        curve['precision'].append(precision)
        curve['F1'].append(2 * recall * precision / (recall + precision + 1e-6))
    return curve


def summarize_apollo(accumulators: Sequence[LaneMetricAccumulator],
                     thresholds: Sequence[float] = APOLLO_PROB_THRESHOLDS) -> Dict[str, float]:
    """AP, and F1 / recall / precision / errors at the best-F threshold.

    Args:
        accumulators (Sequence[LaneMetricAccumulator]): one per threshold, fed with
            :func:`evaluate_apollo_frame_thresholds` results.
        thresholds (Sequence[float]): the thresholds, same order.

    Returns:
        dict[str, float]: ``AP``, ``F1``, ``recall``, ``precision``, ``prob_threshold`` and
        the four errors (metres) at the best threshold (the first of equal F), plus its raw
        counts.
    """
    curve = apollo_threshold_curve(accumulators, thresholds)
    best = int(np.argmax(curve['F1']))
    metrics = dict(AP=apollo_average_precision(curve['recall'], curve['precision']),
                   F1=curve['F1'][best],
                   recall=curve['recall'][best],
                   precision=curve['precision'][best],
                   prob_threshold=curve['prob_threshold'][best])
    for key in ERROR_KEYS:
        values = accumulators[best].errors(key)
        metrics[key] = float(np.mean(values)) if values.size else float('nan')
    for key in ('recall_tp', 'precision_tp', 'gt_count', 'pred_count', 'match_count'):
        metrics[key] = accumulators[best].counts[key]
    return metrics
