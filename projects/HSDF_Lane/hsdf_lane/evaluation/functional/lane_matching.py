# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Min-cost GT-to-prediction lane assignment with OR-Tools, in the official kits' arc order.

The OpenLane and Gen-LaneNet kits match lanes with a min-cost flow: source -> GT i
(capacity 1, cost 0) -> prediction j (capacity 1, cost ``cost[i, j]``) -> sink (capacity 1,
cost 0), with supply ``min(G, P)`` at the source. The integer costs are truncated sums of
distances, so equal-cost assignments are common and which one the solver returns depends on
the order in which the arcs were added. We add them exactly as the kits do (source arcs,
then GT -> prediction arcs GT-major, then sink arcs) through OR-Tools' current
``ortools.graph.python.min_cost_flow`` API, so ties break the same way.
"""
import logging
from typing import Tuple

import numpy as np
from ortools.graph.python.min_cost_flow import SimpleMinCostFlow

logger = logging.getLogger(__name__)


def min_cost_lane_assignment(cost: np.ndarray) -> Tuple[np.ndarray, np.ndarray, bool]:
    """Assign ``min(G, P)`` GT/prediction pairs of minimum total integer cost.

    Args:
        cost (np.ndarray): (G, P) non-negative integer cost of every GT/prediction pair.

    Returns:
        tuple[np.ndarray, np.ndarray, bool]: ``gt_index`` (M,) and ``pred_index`` (M,) of the
        assigned pairs, sorted by GT then prediction index (the kits' order), and ``solved``:
        False when OR-Tools did not report an optimal flow, in which case no pair is returned
        (the kits print a message and match nothing).
    """
    num_gt, num_pred = cost.shape
    empty = np.zeros(0, dtype=np.int64)
    if num_gt == 0 or num_pred == 0:
        return empty, empty, True
    gt_nodes = np.arange(1, num_gt + 1, dtype=np.int32)
    pred_nodes = np.arange(num_gt + 1, num_gt + num_pred + 1, dtype=np.int32)
    sink = num_gt + num_pred + 1
    tails = np.concatenate(
        [np.zeros(num_gt, dtype=np.int32),
         np.repeat(gt_nodes, num_pred), pred_nodes])
    heads = np.concatenate(
        [gt_nodes, np.tile(pred_nodes, num_gt),
         np.full(num_pred, sink, dtype=np.int32)])
    unit_costs = np.concatenate([
        np.zeros(num_gt, dtype=np.int64),
        np.asarray(cost, dtype=np.int64).ravel(),
        np.zeros(num_pred, dtype=np.int64)
    ])
    capacities = np.ones(tails.shape[0], dtype=np.int64)
    supplies = np.zeros(sink + 1, dtype=np.int64)
    supplies[0] = min(num_gt, num_pred)
    supplies[sink] = -supplies[0]

    solver = SimpleMinCostFlow()
    solver.add_arcs_with_capacity_and_unit_cost(tails, heads, capacities, unit_costs)
    solver.set_nodes_supplies(np.arange(sink + 1, dtype=np.int32), supplies)
    status = solver.solve()
    if status != solver.OPTIMAL:
        logger.warning(
            'min-cost lane assignment: OR-Tools returned status %s for a %dx%d cost '
            'matrix; no lanes are matched in this frame', status, num_gt, num_pred)
        return empty, empty, False
    pair_arcs = np.arange(num_gt, num_gt + num_gt * num_pred, dtype=np.int32)
    assigned = np.flatnonzero(np.asarray(solver.flows(pair_arcs)) > 0)
    return assigned // num_pred, assigned % num_pred, True
