# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Global aggregation: sums over frames, kit denominators, per-pair error means."""
import numpy as np

from projects.HSDF_Lane.hsdf_lane_core.evaluation import (ERROR_KEYS, FrameBatchResult,
                                                          LaneMetricAccumulator,
                                                          OpenLaneFrameResult)


def frame(r, p, c, gt, pred, errors):
    errors = np.asarray(errors, dtype=float)
    sentinel = errors < 0
    return OpenLaneFrameResult(r, p, c, gt, pred, len(errors), errors,
                               np.where(sentinel, -1.0, errors * 2),
                               np.where(sentinel, -1.0, errors / 2), errors)


def test_rates_are_ratios_of_global_sums_and_errors_means_over_pairs():
    accumulator = LaneMetricAccumulator()
    accumulator.add(frame(1, 2, 2, 4, 2, [0.1, -1.0]))
    accumulator.add(frame(3, 3, 1, 4, 6, [0.3, 0.5, 0.7]))
    metrics = accumulator.summary()
    assert metrics['recall'] == 4 / 8 and metrics['precision'] == 5 / 8
    assert metrics['F1'] == 2 * (4 / 8) * (5 / 8) / (4 / 8 + 5 / 8)
    assert metrics['category_accuracy'] == 3 / 5
    # The -1 sentinel is dropped: mean of 0.1, 0.3, 0.5, 0.7 (not a mean of frame means).
    np.testing.assert_allclose(metrics['x_error_close'], 0.4, atol=1e-15)
    np.testing.assert_allclose(metrics['z_error_close'], 0.2, atol=1e-15)
    assert (metrics['gt_count'], metrics['match_count'], metrics['frames']) == (8, 5, 2)


def test_merge_in_order_equals_one_pass():
    frames = [
        frame(1, 1, 1, 2, 2, [0.25]),
        frame(0, 1, 0, 3, 1, [0.125, 0.5]),
        frame(2, 2, 2, 2, 2, [])
    ]
    single, first = LaneMetricAccumulator(), LaneMetricAccumulator()
    second = LaneMetricAccumulator()
    for item in frames:
        single.add(item)
    first.add(frames[0])
    for item in frames[1:]:
        second.add(item)
    first.merge(second)
    assert first.summary() == single.summary()


def test_bevlanedet_rule_adds_epsilon_and_reports_no_category():
    accumulator = LaneMetricAccumulator()
    accumulator.add(frame(1, 1, 1, 2, 4, [0.1]))
    metrics = accumulator.summary('bevlanedet')
    recall, precision = 1 / (2 + 1e-6), 1 / (4 + 1e-6)
    assert metrics['recall'] == recall and metrics['precision'] == precision
    assert metrics['F1'] == 2 * recall * precision / (recall + precision + 1e-6)
    assert metrics['category_accuracy'] is None


def test_a_batch_result_adds_and_splits_like_its_frames():
    frames = [
        frame(1, 1, 1, 2, 2, [0.25]),
        frame(0, 1, 0, 3, 1, [0.125, -1.0]),
        frame(2, 2, 2, 2, 2, [])
    ]
    batch = FrameBatchResult(
        np.array([[1, 1, 1, 2, 2, 1], [0, 1, 0, 3, 1, 2], [2, 2, 2, 2, 2, 0]]),
        *[np.concatenate([getattr(item, key) for item in frames]) for key in ERROR_KEYS])
    one_by_one, batched = LaneMetricAccumulator(), LaneMetricAccumulator()
    for item in frames:
        one_by_one.add(item)
    batched.add_batch(batch)
    assert batched.summary() == one_by_one.summary()
    for split, item in zip(batch.frame_results(), frames):
        assert split.match_count == item.match_count and split.gt_count == item.gt_count
        for key in ERROR_KEYS:
            np.testing.assert_array_equal(getattr(split, key), getattr(item, key))
