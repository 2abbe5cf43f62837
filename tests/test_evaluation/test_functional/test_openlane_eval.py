# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Hand-computed cases for every rule of the official OpenLane ``bench()``.

The GT lane of most cases is straight at x = 1 m with points at y = 3, 4, ..., 100 m, so it
is visible at the 98 samples y = 3..100 (samples 101 and 102 lie beyond its last point).
"""
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane_core.evaluation import (LaneGroups, LaneInputError,
                                                          LaneMetricAccumulator, evaluate_frame,
                                                          evaluate_frame_batch,
                                                          min_cost_lane_assignment)


def lane(x, y_start, y_stop, z=0.0, step=1.0):
    y = np.arange(y_start, y_stop + step / 2, step)
    return np.stack([np.full_like(y, x), y, np.full_like(y, z)], axis=1)


GT = lane(1.0, 3, 100)


def score(pred_lanes, gt_lanes=(GT, ), gt_cats=None, pred_cats=None, gt_vis=None, **kwargs):
    gt_lanes = list(gt_lanes)
    gt_vis = gt_vis or [np.ones(len(g)) for g in gt_lanes]
    gt_cats = gt_cats or [1] * len(gt_lanes)
    pred_cats = pred_cats or [1] * len(pred_lanes)
    return evaluate_frame(gt_lanes, gt_vis, gt_cats, list(pred_lanes), pred_cats, **kwargs)


def counts(result):
    return (result.recall_tp, result.precision_tp, result.category_hits, result.gt_count,
            result.pred_count, result.match_count)


def test_offset_of_1_4_m_matches_with_its_error():
    result = score([lane(2.4, 3, 100)])
    assert counts(result) == (1, 1, 1, 1, 1, 1)
    np.testing.assert_allclose(result.x_error_close, [1.4], atol=1e-12)
    np.testing.assert_allclose(result.x_error_far, [1.4], atol=1e-12)
    np.testing.assert_array_equal(result.z_error_close, [0.0])


def test_offset_of_1_6_m_does_not_match():
    # 98 both-visible samples at 1.6 m: cost int(156.8) = 156 >= 150.
    result = score([lane(2.6, 3, 100)])
    assert counts(result) == (0, 0, 0, 1, 1, 0)
    assert result.x_error_close.size == 0


def test_half_length_prediction_is_a_precision_tp_only():
    # 49 both-visible samples (d = 0) + 49 GT-only samples (d = 1.5): cost 73, a match;
    # recall 49 / 98 < 0.75, precision 49 / 49.
    result = score([lane(1.0, 3, 51)])
    assert counts(result) == (0, 1, 1, 1, 1, 1)
    np.testing.assert_array_equal(result.x_error_far, [0.0])


def test_exactly_75_percent_coverage_is_a_recall_tp():
    result = score([lane(1.0, 3, 62)], gt_lanes=[lane(1.0, 3, 82)])
    assert counts(result)[:2] == (1, 1)


def test_descending_prediction_ending_at_3_m_vanishes():
    result = score([lane(1.0, 3, 100)[::-1]])
    assert counts(result) == (0, 0, 0, 1, 0, 0)


def test_descending_prediction_ending_after_3_m_is_resampled_as_sorted():
    # Last point y = 4 > 3 keeps it; sorted it covers samples 4..100 (97 of 98).
    result = score([lane(1.0, 4, 100)[::-1]])
    assert counts(result) == (1, 1, 1, 1, 1, 1)


def test_two_point_prediction_has_no_far_error():
    # Visible at samples 3, 4, 5: cost int(95 * 1.5) = 142, matched; far error is -1.
    result = score([np.array([[1.0, 3.0, 0.0], [1.0, 5.0, 0.0]])])
    assert counts(result) == (0, 1, 1, 1, 1, 1)
    np.testing.assert_array_equal(result.x_error_close, [0.0])
    np.testing.assert_array_equal(result.x_error_far, [-1.0])
    np.testing.assert_array_equal(result.z_error_far, [-1.0])


def test_two_point_gt_counts_when_it_covers_two_samples():
    assert score([], gt_lanes=[np.array([[1.0, 10.0, 0.0], [1.0, 11.5, 0.0]])]).gt_count == 1
    assert score([], gt_lanes=[np.array([[1.0, 10.2, 0.0], [1.0, 10.8, 0.0]])]).gt_count == 0


def test_empty_gt_and_empty_predictions():
    assert counts(score([lane(1.0, 3, 100)], gt_lanes=[])) == (0, 0, 0, 0, 1, 0)
    assert counts(score([])) == (0, 0, 0, 1, 0, 0)
    accumulator = LaneMetricAccumulator()
    accumulator.add(score([], gt_lanes=[]))
    summary = accumulator.summary()
    assert summary['F1'] == 0.0 and summary['recall'] == 0.0
    assert np.isnan(summary['x_error_close'])


def test_category_20_for_21_is_a_hit_but_not_the_reverse():
    assert score([lane(1.0, 3, 100)], gt_cats=[21], pred_cats=[20]).category_hits == 1
    assert score([lane(1.0, 3, 100)], gt_cats=[20], pred_cats=[21]).category_hits == 0
    assert score([lane(1.0, 3, 100)], gt_cats=[2], pred_cats=[1]).category_hits == 0


def test_invisible_gt_points_are_dropped_first():
    visibility = (GT[:, 1] <= 50).astype(float)
    result = score([lane(1.0, 3, 100)], gt_vis=[visibility])
    # GT now covers 3..50 (48 samples): recall 48 / 48, precision 48 / 98.
    assert counts(result) == (1, 0, 1, 1, 1, 1)


def test_lanes_outside_the_x_window_are_pruned():
    assert score([lane(10.5, 3, 100)], gt_lanes=[lane(-11.0, 3, 100)]).gt_count == 0
    assert score([lane(10.5, 3, 100)]).pred_count == 0


def test_distance_includes_z_and_matched_non_tp_pairs_still_count():
    # d = sqrt(0.8^2 + 1.3^2) = 1.526 > 1.5 at all 98 samples: no TP, cost int(149.6) = 149
    # is a match, whose errors enter the averages.
    result = score([lane(1.8, 3, 100, z=1.3)])
    assert counts(result) == (0, 0, 1, 1, 1, 1)
    np.testing.assert_allclose(result.x_error_close, [0.8], atol=1e-12)
    np.testing.assert_allclose(result.z_error_far, [1.3], atol=1e-12)


def test_assignment_is_min_cost_not_greedy():
    gt_idx, pred_idx, solved = min_cost_lane_assignment(np.array([[1, 2], [2, 100]]))
    assert solved and list(zip(gt_idx, pred_idx)) == [(0, 1), (1, 0)]
    gt_idx, pred_idx, _ = min_cost_lane_assignment(np.array([[7, 3, 9]]))
    assert list(zip(gt_idx, pred_idx)) == [(0, 1)]
    assert min_cost_lane_assignment(np.zeros((0, 3), dtype=int))[0].size == 0


def test_two_gt_lanes_and_one_prediction_match_the_closer():
    result = score([lane(1.2, 3, 100)], gt_lanes=[lane(-3.0, 3, 100), GT])
    assert counts(result) == (1, 1, 1, 2, 1, 1)
    np.testing.assert_allclose(result.x_error_close, [0.2], atol=1e-12)


def test_bevlanedet_mode_drops_short_gt_and_scores_no_category():
    short = lane(5.0, 10, 12.5, step=0.5)  # 2.5 m long, visible at samples 10, 11, 12
    official = score([], gt_lanes=[GT, short])
    variant = score([], gt_lanes=[GT, short], mode='bevlanedet')
    assert (official.gt_count, variant.gt_count) == (2, 1)
    assert score([lane(1.0, 3, 100)], gt_cats=[2], mode='bevlanedet').category_hits == 0


def test_bevlanedet_mode_smooths_predicted_z_with_zero_padding():
    gt = lane(1.0, 3, 102, z=1.0)
    official = score([lane(1.0, 3, 102, z=1.0)], gt_lanes=[gt])
    variant = score([lane(1.0, 3, 102, z=1.0)], gt_lanes=[gt], mode='bevlanedet')
    np.testing.assert_array_equal(official.z_error_close, [0.0])
    # The first and last of 100 samples become (0 + 1 + 1) / 3: |dz| = 1/3 once per range.
    np.testing.assert_allclose(variant.z_error_close, [1 / 3 / 38], atol=1e-12)
    np.testing.assert_allclose(variant.z_error_far, [1 / 3 / 62], atol=1e-12)


@pytest.mark.parametrize('pred,message', [
    (np.array([[1.0, 3.0, np.nan], [1.0, 9.0, 0.0]]), 'NaN/inf'),
    (np.zeros((5, 2)), r'\(n, 3\)'),
    (np.zeros((0, 3)), 'no points'),
    (np.array([[1.0, 50.0, 0.0], [1.0, 60.0, 0.0], [1.0, 60.0, 0.0]]), 'same y'),
])
def test_bad_predictions_raise_naming_the_lane(pred, message):
    with pytest.raises(LaneInputError, match=message):
        score([pred], frame_name='frame_a')


def test_bad_gt_and_mode_raise():
    with pytest.raises(LaneInputError, match='visibility of shape'):
        score([], gt_vis=[np.ones(3)])
    with pytest.raises(LaneInputError, match='categories'):
        evaluate_frame([GT], [np.ones(len(GT))], [1, 2], [], [])
    with pytest.raises(ValueError, match='mode'):
        score([], mode='kit')


def groups(lanes, categories):
    lanes = [np.asarray(lane, dtype=float) for lane in lanes]
    points = np.concatenate(lanes) if lanes else np.zeros((0, 3))
    return LaneGroups('', points, np.array([len(lane) for lane in lanes], dtype=np.int64),
                      np.ones(len(points)), np.array(categories, dtype=np.int64))


BATCH = [
    ([GT], [1], [lane(2.4, 3, 100)], [1]),
    ([GT], [21], [lane(1.0, 3, 51), lane(-3.0, 3, 100)], [20, 2]),
    ([], [], [lane(1.0, 3, 100)], [1]),
    ([lane(-3.0, 3, 100), GT], [1, 2], [lane(1.2, 3, 100)], [2]),
    ([GT, lane(4.0, 10, 60)], [1, 1], [], []),
    ([GT, lane(1.5, 3, 100)], [1, 1], [lane(1.2, 3, 100), lane(1.3, 3, 100)], [1, 1]),
]


def test_a_batch_equals_its_frames_scored_one_by_one():
    batch = evaluate_frame_batch([(groups(g, gc), groups(p, pc)) for g, gc, p, pc in BATCH])
    assert batch.counts.shape == (len(BATCH), 6)
    for result, (gt, gt_cats, pred, pred_cats) in zip(batch.frame_results(), BATCH):
        single = score(pred, gt_lanes=gt, gt_cats=gt_cats, pred_cats=pred_cats) if gt else \
            score(pred, gt_lanes=[], pred_cats=pred_cats)
        assert counts(result) == counts(single)
        for key in ('x_error_close', 'x_error_far', 'z_error_close', 'z_error_far'):
            np.testing.assert_array_equal(getattr(result, key), getattr(single, key))
    # Frame 1: half-length match (precision TP only) whose category 20 hits GT 21.
    assert batch.counts[1].tolist() == [0, 1, 1, 1, 2, 1]


def test_a_batch_names_its_first_bad_frame():
    duplicate_end = np.array([[1.0, 50.0, 0.0], [1.0, 60.0, 0.0], [1.0, 60.0, 0.0]])
    frames = [(groups([GT], [1]), groups([lane(1.0, 3, 100)], [1])),
              (groups([GT], [1]), groups([lane(1.0, 3, 100), duplicate_end], [1, 1])),
              (groups([GT], [1]), groups([np.array([[1.0, 3.0, np.nan], [1.0, 9.0, 0.0]])], [1]))]
    with pytest.raises(LaneInputError, match=r'^b.json: a predicted lane \(number 1 after'):
        evaluate_frame_batch(frames, frame_names=['a.json', 'b.json', 'c.json'])
    with pytest.raises(LaneInputError, match=r'^c.json: predicted lane 0 has NaN/inf'):
        evaluate_frame_batch(frames[::2], frame_names=['a.json', 'c.json'])
