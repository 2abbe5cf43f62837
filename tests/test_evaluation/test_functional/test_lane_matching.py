# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The batched assignment equals OR-Tools frame by frame and skips it only when provable."""
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane_core.evaluation import lane_matching

ORTOOLS = lane_matching._solve_min_cost_flow


@pytest.fixture()
def solver_calls(monkeypatch):
    """The cost matrices that reach OR-Tools during a test."""
    calls = []

    def counting(cost):
        calls.append(cost.shape)
        return ORTOOLS(cost)

    monkeypatch.setattr(lane_matching, '_solve_min_cost_flow', counting)
    return calls


def assigned(cost):
    gt_idx, pred_idx, solved = lane_matching.min_cost_lane_assignment(np.array(cost))
    assert solved
    return list(zip(gt_idx.tolist(), pred_idx.tolist()))


def test_unique_optima_need_no_solver(solver_calls):
    # Rows with unique minima in different columns (G <= P), columns likewise (G > P).
    assert assigned([[1, 5, 9], [6, 2, 9]]) == [(0, 0), (1, 1)]
    assert assigned([[3], [1], [7]]) == [(1, 0)]
    assert assigned([[9, 1], [2, 8], [5, 7]]) == [(0, 1), (1, 0)]
    assert solver_calls == []


def test_shared_partners_go_to_the_solver_and_match_it(solver_calls):
    # Both rows prefer column 0, but (0, 1) + (1, 0) = 3 is the only optimum.
    assert assigned([[1, 2], [1, 100]]) == [(0, 1), (1, 0)]
    # G > P with a tied column minimum.
    assert assigned([[2, 9], [2, 1], [7, 7]]) == [(0, 0), (1, 1)]
    assert solver_calls == [(2, 2), (3, 2)]


def test_several_optima_and_negative_costs_go_to_the_solver(solver_calls):
    for cost in ([[1, 1]], [[4, 4], [4, 4]], [[1, 2], [2, 3]], [[-1, 3], [4, 5]]):
        gt_idx, pred_idx, _ = ORTOOLS(np.array(cost))
        assert assigned(cost) == list(zip(gt_idx.tolist(), pred_idx.tolist()))
    assert len(solver_calls) == 4


def test_batch_equals_ortools_frame_by_frame(solver_calls):
    rng = np.random.default_rng(0)
    expected_calls = 0
    for _ in range(300):
        frames = int(rng.integers(1, 8))
        num_gt, num_pred = rng.integers(0, 7, frames), rng.integers(0, 7, frames)
        costs = [
            rng.integers(0, int(rng.choice([5, 50, 1000])), (g, p))
            for g, p in zip(num_gt, num_pred)
        ]
        pairs, unsolved = lane_matching.assign_lanes_in_frames(
            np.concatenate([cost.ravel() for cost in costs]).astype(np.int64), num_gt, num_pred)
        expected, start = [], 0
        for cost, num_cols in zip(costs, num_pred):
            if cost.size:
                expected_calls += 1
                gt_idx, pred_idx, _ = ORTOOLS(cost)
                expected += (start + gt_idx * num_cols + pred_idx).tolist()
            start += cost.size
        assert pairs.tolist() == sorted(expected) and not unsolved.any()
    # The shortcut answered many frames; the others went to OR-Tools.
    assert 0.05 * expected_calls < len(solver_calls) < 0.8 * expected_calls


def test_frames_outside_the_mask_get_no_pairs(solver_calls):
    cost = np.array([1, 5, 6, 2, 3, 3], dtype=np.int64)  # frames of 2 x 2 and 1 x 2
    pairs, _ = lane_matching.assign_lanes_in_frames(cost, np.array([2, 1]), np.array([2, 2]),
                                                    np.array([False, True]))
    assert pairs.shape == (1, ) and pairs[0] in (4, 5) and len(solver_calls) == 1
    pairs, _ = lane_matching.assign_lanes_in_frames(cost, np.array([2, 1]), np.array([2, 2]),
                                                    np.array([True, False]))
    assert pairs.tolist() == [0, 3] and len(solver_calls) == 1
