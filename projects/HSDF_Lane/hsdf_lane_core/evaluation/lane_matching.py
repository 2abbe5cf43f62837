# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Min-cost GT-to-prediction lane assignment with OR-Tools, in the official kits' arc order.

The OpenLane and Gen-LaneNet kits match lanes with a min-cost flow: source -> GT i
(capacity 1, cost 0) -> prediction j (capacity 1, cost ``cost[i, j]``) -> sink (capacity 1,
cost 0), with supply ``min(G, P)`` at the source. The integer costs are truncated sums of
distances, so equal-cost assignments are common and which one the solver returns depends on
the order in which the arcs were added. We add them exactly as the kits do (source arcs,
then GT -> prediction arcs GT-major, then sink arcs) through OR-Tools' current
``ortools.graph.python.min_cost_flow`` API, so ties break the same way.

Every frame handed to :func:`assign_lanes_in_frames` is solved by OR-Tools (imported on
first use). A shortcut that skipped the solver for frames whose optimum is provably unique was
measured at 1000 frames and removed (``docs/evaluation.md``, "Speed").
"""
from typing import Optional, Tuple

import numpy as np


def _solve_min_cost_flow(cost: np.ndarray) -> Tuple[np.ndarray, np.ndarray, bool]:
    """The kit's min-cost flow on one (G, P) cost matrix: the assigned GT and prediction
    indices and whether OR-Tools reported an optimal flow."""
    from ortools.graph.python.min_cost_flow import SimpleMinCostFlow

    num_gt, num_pred = cost.shape
    empty = np.zeros(0, dtype=np.int64)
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
        import logging  # only on this path

        logging.getLogger(__name__).warning(
            'min-cost lane assignment: OR-Tools returned status %s for a %dx%d cost '
            'matrix; no lanes are matched in this frame', status, num_gt, num_pred)
        return empty, empty, False
    pair_arcs = np.arange(num_gt, num_gt + num_gt * num_pred, dtype=np.int32)
    assigned = np.flatnonzero(np.asarray(solver.flows(pair_arcs)) > 0)
    return assigned // num_pred, assigned % num_pred, True


def assign_lanes_in_frames(
        cost: np.ndarray,
        num_gt: np.ndarray,
        num_pred: np.ndarray,
        frame_mask: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
    """:func:`min_cost_lane_assignment` for the cost matrices of many frames at once.

    Args:
        cost (np.ndarray): (T,) int64 costs of all frames, frame after frame, each frame's
            (G_f, P_f) matrix in row-major (GT-major) order.
        num_gt (np.ndarray): (F,) int64 G_f.
        num_pred (np.ndarray): (F,) int64 P_f.
        frame_mask (np.ndarray, optional): (F,) bool, the frames to assign (default: all).

    Returns:
        tuple[np.ndarray, np.ndarray]: the indices into ``cost`` of all assigned pairs,
        sorted (so by frame, then GT, then prediction), and a (F,) bool mask of the frames
        that OR-Tools could not solve optimally (they get no pairs).
    """
    num_pairs = num_gt * num_pred
    pair_start = np.cumsum(num_pairs) - num_pairs
    wanted = num_pairs > 0
    if frame_mask is not None:
        wanted &= frame_mask
    frames = np.flatnonzero(wanted)
    unsolved = np.zeros(num_gt.shape[0], dtype=bool)
    if frames.shape[0] == 0:
        return np.zeros(0, dtype=np.int64), unsolved
    parts = [np.zeros(0, dtype=np.int64)]
    for frame in frames.tolist():
        start, columns = int(pair_start[frame]), int(num_pred[frame])
        matrix = cost[start:start + int(num_gt[frame]) * columns].reshape(-1, columns)
        gt_idx, pred_idx, solved = _solve_min_cost_flow(matrix)
        parts.append(start + gt_idx * columns + pred_idx)
        unsolved[frame] = not solved
    return np.sort(np.concatenate(parts)), unsolved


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
    cost = np.asarray(cost, dtype=np.int64)
    num_gt, num_pred = cost.shape
    pairs, unsolved = assign_lanes_in_frames(cost.ravel(), np.array([num_gt]), np.array([num_pred]))
    columns = max(num_pred, 1)
    return pairs // columns, pairs % columns, not unsolved[0]
