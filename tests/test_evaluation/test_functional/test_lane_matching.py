# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The assignment is the kit's min-cost flow: hand-checked optima, and on random (often tied)
costs the pairs of a flow built arc by arc in the kit's order."""
import numpy as np
from ortools.graph.python.min_cost_flow import SimpleMinCostFlow

from projects.HSDF_Lane.hsdf_lane_core.evaluation import lane_matching


def assigned(cost):
    gt_idx, pred_idx, solved = lane_matching.min_cost_lane_assignment(np.array(cost))
    assert solved
    return list(zip(gt_idx.tolist(), pred_idx.tolist()))


def kit_order_pairs(cost: np.ndarray) -> list:
    """The kit's ``SolveMinCostFlow``: one arc at a time, source arcs, then GT -> prediction
    arcs GT-major, then sink arcs; the pairs with flow."""
    num_gt, num_pred = cost.shape
    solver = SimpleMinCostFlow()
    for gt in range(num_gt):
        solver.add_arc_with_capacity_and_unit_cost(0, gt + 1, 1, 0)
    for gt in range(num_gt):
        for pred in range(num_pred):
            solver.add_arc_with_capacity_and_unit_cost(gt + 1, num_gt + pred + 1, 1,
                                                       int(cost[gt, pred]))
    sink = num_gt + num_pred + 1
    for pred in range(num_pred):
        solver.add_arc_with_capacity_and_unit_cost(num_gt + pred + 1, sink, 1, 0)
    solver.set_node_supply(0, min(num_gt, num_pred))
    solver.set_node_supply(sink, -min(num_gt, num_pred))
    assert solver.solve() == solver.OPTIMAL
    return [(solver.tail(arc) - 1, solver.head(arc) - num_gt - 1)
            for arc in range(num_gt, num_gt + num_gt * num_pred) if solver.flow(arc) > 0]


def test_hand_checked_optima():
    assert assigned([[1, 5, 9], [6, 2, 9]]) == [(0, 0), (1, 1)]
    assert assigned([[3], [1], [7]]) == [(1, 0)]
    assert assigned([[9, 1], [2, 8], [5, 7]]) == [(0, 1), (1, 0)]
    # Both rows prefer column 0, but (0, 1) + (1, 0) = 3 is the only optimum.
    assert assigned([[1, 2], [1, 100]]) == [(0, 1), (1, 0)]
    assert assigned([[2, 9], [2, 1], [7, 7]]) == [(0, 0), (1, 1)]


def test_batch_equals_the_kit_order_frame_by_frame():
    rng = np.random.default_rng(0)
    for _ in range(300):
        frames = int(rng.integers(1, 8))
        num_gt, num_pred = rng.integers(0, 7, frames), rng.integers(0, 7, frames)
        costs = [
            rng.integers(0, int(rng.choice([2, 5, 50, 1000])), (g, p))  # 2, 5: many ties
            for g, p in zip(num_gt, num_pred)
        ]
        pairs, unsolved = lane_matching.assign_lanes_in_frames(
            np.concatenate([cost.ravel() for cost in costs]).astype(np.int64), num_gt, num_pred)
        expected, start = [], 0
        for cost, num_cols in zip(costs, num_pred):
            if cost.size:
                expected += [start + gt * num_cols + pred for gt, pred in kit_order_pairs(cost)]
            start += cost.size
        assert pairs.tolist() == sorted(expected) and not unsolved.any()


def test_frames_outside_the_mask_get_no_pairs():
    cost = np.array([1, 5, 6, 2, 3, 3], dtype=np.int64)  # frames of 2 x 2 and 1 x 2
    pairs, _ = lane_matching.assign_lanes_in_frames(cost, np.array([2, 1]), np.array([2, 2]),
                                                    np.array([False, True]))
    assert pairs.shape == (1, ) and pairs[0] in (4, 5)
    pairs, _ = lane_matching.assign_lanes_in_frames(cost, np.array([2, 1]), np.array([2, 2]),
                                                    np.array([True, False]))
    assert pairs.tolist() == [0, 3]


def test_a_cost_out_of_the_solver_range_matches_nothing():
    gt_idx, pred_idx, solved = lane_matching.min_cost_lane_assignment(np.array([[2**62, 1]]))
    assert not solved and gt_idx.size == pred_idx.size == 0
