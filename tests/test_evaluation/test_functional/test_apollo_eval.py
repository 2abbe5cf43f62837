# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Gen-LaneNet (Apollo-Sim) rules and AP, by hand."""
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane_core.evaluation import (LaneInputError, LaneMetricAccumulator,
                                                          apollo_average_precision,
                                                          evaluate_apollo_frame,
                                                          evaluate_apollo_frame_thresholds,
                                                          evaluate_frame, summarize_apollo)


def lane(x, y_stop=100.0):
    y = np.arange(3.0, y_stop + 0.5)
    return np.stack([np.full_like(y, x), y, np.zeros_like(y)], axis=1)


def apollo(gt, pred):
    return evaluate_apollo_frame(gt, [np.ones(len(g)) for g in gt], pred)


def test_perfect_and_partial_predictions():
    result = apollo([lane(1.0)], [lane(1.0)])
    assert (result.recall_tp, result.precision_tp, result.match_count) == (1, 1, 1)
    np.testing.assert_array_equal(result.x_error_far, [0.0])
    # 28 of 98 GT samples: cost int(70 * 1.5 + 2 * 1.5) = 108; no far both-visible sample,
    # so the far error is the 1.5 fill value (OpenLane would give -1).
    result = apollo([lane(1.0)], [lane(1.0, 30.0)])
    assert (result.recall_tp, result.precision_tp, result.match_count) == (0, 1, 1)
    np.testing.assert_array_equal(result.x_error_far, [1.5])
    np.testing.assert_array_equal(result.x_error_close, [0.0])


def test_gt_window_is_three_times_wider_and_predictions_are_not_pruned():
    gt, pred = [lane(15.0)], [lane(50.0)]
    result = apollo(gt, pred)
    assert (result.gt_count, result.pred_count, result.match_count) == (1, 1, 0)
    official = evaluate_frame(gt, [np.ones(len(gt[0]))], [1], pred, [1])
    assert (official.gt_count, official.pred_count) == (0, 0)
    with pytest.raises(LaneInputError, match='predicted lane 0'):
        apollo(gt, [lane(1.0)[:1]])


def test_probability_thresholds_keep_lanes_strictly_above():
    results = evaluate_apollo_frame_thresholds([lane(1.0)], [np.ones(98)],
                                               [lane(1.0), lane(-3.0)], [0.9, 0.3],
                                               thresholds=[0.2, 0.3, 0.5, 0.9])
    assert [r.pred_count for r in results] == [2, 1, 1, 0]


def test_average_precision_by_hand():
    # Constant R = 0.5, P = 1: P(R) = 1 up to R = 0.5, then falls linearly to (1, 0):
    # 10 samples of 1 and 0.9, 0.8, ..., 0.1 -> AP = 14.5 / 19.
    assert apollo_average_precision([0.5] * 19, [1.0] * 19) == pytest.approx(14.5 / 19, abs=1e-12)


def test_summary_reports_the_best_f_threshold():
    good, bad = LaneMetricAccumulator(), LaneMetricAccumulator()
    good.add(apollo([lane(1.0)], [lane(1.0)]))
    bad.add(apollo([lane(1.0)], [lane(1.0), lane(-4.0)]))
    metrics = summarize_apollo([bad, good], thresholds=[0.1, 0.6])
    assert metrics['prob_threshold'] == 0.6 and metrics['pred_count'] == 1
    assert metrics['F1'] == pytest.approx(1.0, abs=1e-5)
