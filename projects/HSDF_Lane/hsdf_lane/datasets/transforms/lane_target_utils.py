# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Vectorised NumPy/OpenCV building blocks of the lane training targets (no per-pixel loops).

Used by :class:`GenerateBEVLaneTargets` and :class:`GenerateImageLaneTargets`; the semantics and
their deviations from the official loader (docs/paper_vs_official.md, "Training targets and
augmentation") are documented on each function.
"""
from typing import List, Sequence, Tuple

import cv2
import numpy as np


def densify_lanes_along_rows(rows: np.ndarray, cols: np.ndarray, lane_ids: np.ndarray,
                             samples_per_row: int,
                             num_rows: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample polylines at a fixed lattice of rows (every ``1 / samples_per_row`` row).

    Consecutive points with the same lane id form a segment. Every segment is sampled at the
    lattice rows ``k / samples_per_row`` inside its half-open row span ``[min, max)`` and its
    column is interpolated linearly, so a lane that is monotonic in rows gets exactly the
    ``np.interp`` samples of the official ``interp1d(row -> col)`` densification, and a lane that
    turns back in rows is still sampled correctly (the official 1-D interpolation cannot). Rows
    outside ``[0, num_rows)`` are not sampled; there is no extrapolation past the lane's ends.

    Args:
        rows (np.ndarray): (M,) continuous row of the concatenated lane points.
        cols (np.ndarray): (M,) continuous column.
        lane_ids (np.ndarray): (M,) int lane id of each point (lanes are contiguous runs).
        samples_per_row (int): lattice density (20 -> every 0.05 row).
        num_rows (int): H, rows are sampled in [0, H).

    Returns:
        tuple[np.ndarray, np.ndarray, np.ndarray]: ``rows`` (S,), ``cols`` (S,) and
        ``lane_ids`` (S,) of the dense samples.
    """
    same_lane = lane_ids[:-1] == lane_ids[1:]
    row0, row1 = rows[:-1][same_lane], rows[1:][same_lane]
    col0, col1 = cols[:-1][same_lane], cols[1:][same_lane]
    segment_lane = lane_ids[:-1][same_lane]
    low, high = np.minimum(row0, row1), np.maximum(row0, row1)
    first = np.maximum(np.ceil(low * samples_per_row), 0).astype(np.int64)
    stop = np.minimum(np.ceil(high * samples_per_row), num_rows * samples_per_row)
    counts = np.maximum(stop.astype(np.int64) - first, 0)
    segment = np.repeat(np.arange(len(counts)), counts)
    position = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    dense_rows = (first[segment] + position) / samples_per_row
    fraction = (dense_rows - row0[segment]) / (row1[segment] - row0[segment])
    dense_cols = col0[segment] + fraction * (col1[segment] - col0[segment])
    return dense_rows, dense_cols, segment_lane[segment]


def rasterize_lane_samples(rows: np.ndarray, cols: np.ndarray, lane_ranks: np.ndarray,
                           num_lanes: int, shape: Tuple[int, int]) -> Tuple[np.ndarray, np.ndarray]:
    """Bin dense lane samples into cells: instance ids and mean lateral offsets.

    A sample falls into cell ``(floor(row), floor(col))`` when ``0 <= row < H`` and
    ``0 <= col < W`` (the official loader's strict ``0 <`` never marks row 0 or column 0: fixed).
    The offset of a cell is the mean of ``col - floor(col)`` of the lane's samples in it (0 = left
    edge of the cell, 1 = right edge). Where lanes share a cell the later lane wins, as the
    official sequential drawing does.

    Args:
        rows (np.ndarray): (S,) continuous rows.
        cols (np.ndarray): (S,) continuous columns.
        lane_ranks (np.ndarray): (S,) int in [0, num_lanes); the cell's instance id is rank + 1.
        num_lanes (int): number of lanes.
        shape (tuple[int, int]): (H, W).

    Returns:
        tuple[np.ndarray, np.ndarray]: ``instance`` (H, W) int64 (0 = background) and
        ``offset`` (H, W) float32 in [0, 1) (0 on background).
    """
    height, width = shape
    offset = np.zeros(height * width, np.float32)
    owner = np.zeros(height * width, np.int64)
    row_index = np.floor(rows).astype(np.int64)
    col_index = np.floor(cols).astype(np.int64)
    inside = (row_index >= 0) & (row_index < height) & (col_index >= 0) & (col_index < width)
    if num_lanes > 0 and inside.any():
        cell = row_index[inside] * width + col_index[inside]
        lane_id = lane_ranks[inside].astype(np.int64) + 1
        np.maximum.at(owner, cell, lane_id)
        winner = owner[cell] == lane_id
        counts = np.bincount(cell[winner], minlength=height * width)
        sums = np.bincount(cell[winner],
                           weights=(cols[inside] - col_index[inside])[winner],
                           minlength=height * width)
        marked = counts > 0
        offset[marked] = sums[marked] / counts[marked]
    instance = owner
    return instance.reshape(shape), offset.reshape(shape)


def gaussian_lane_heatmap(lane_mask: np.ndarray, sigma: float, radius: int) -> np.ndarray:
    """CenterNet heatmap: max over lane cells of a Gaussian stamped in a (2r+1)^2 window.

    Equals stamping ``exp(-(dx^2 + dy^2) / (2 sigma^2))`` for ``|dx|, |dy| <= radius`` at every
    lane cell and combining by element-wise max (the official loader), computed exactly as
    ``exp(-d^2 / (2 sigma^2))`` with ``d^2`` the windowed squared distance to the nearest lane
    cell, from two separable passes of ``2 * radius`` shifted minima each. Lane cells are exactly
    1.0.

    Args:
        lane_mask (np.ndarray): (H, W) bool, the lane cells.
        sigma (float): Gaussian sigma in cells.
        radius (int): half-size of the square stamp in cells.

    Returns:
        np.ndarray: (H, W) float32 heatmap in [0, 1].
    """
    lane_mask = np.asarray(lane_mask, bool)
    if not lane_mask.any():
        return np.zeros(lane_mask.shape, np.float32)
    # pass 1: squared column distance to the nearest lane cell of the same row within radius
    along_row = np.where(lane_mask, 0.0, np.inf)
    for shift in range(1, radius + 1):
        cost = float(shift * shift)
        np.minimum(along_row[:, shift:],
                   np.where(lane_mask[:, :-shift], cost, np.inf),
                   out=along_row[:, shift:])
        np.minimum(along_row[:, :-shift],
                   np.where(lane_mask[:, shift:], cost, np.inf),
                   out=along_row[:, :-shift])
    # pass 2: add the squared row distance, minimum over the rows of the window
    squared = along_row.copy()
    for shift in range(1, radius + 1):
        cost = float(shift * shift)
        np.minimum(squared[shift:], along_row[:-shift] + cost, out=squared[shift:])
        np.minimum(squared[:-shift], along_row[shift:] + cost, out=squared[:-shift])
    return np.exp(-squared / (2.0 * sigma * sigma)).astype(np.float32)


def clip_segments(points: np.ndarray, box: Tuple[float, float, float, float]) -> np.ndarray:
    """Clip the segments of a polyline to an axis-aligned box (vectorised Liang-Barsky).

    Args:
        points (np.ndarray): (n, 2) polyline vertices (x, y).
        box (tuple[float, float, float, float]): (x_min, y_min, x_max, y_max).

    Returns:
        np.ndarray: (k, 2, 2) clipped segments (start, end), segments outside the box removed.
    """
    start, delta = points[:-1], points[1:] - points[:-1]
    t_low = np.zeros(len(start))
    t_high = np.ones(len(start))
    keep = np.ones(len(start), bool)
    for axis, (low, high) in enumerate(((box[0], box[2]), (box[1], box[3]))):
        step = delta[:, axis]
        parallel = np.abs(step) < 1e-12
        keep &= ~(parallel & ((start[:, axis] < low) | (start[:, axis] > high)))
        with np.errstate(divide='ignore', invalid='ignore'):
            t_a = (low - start[:, axis]) / step
            t_b = (high - start[:, axis]) / step
        t_enter = np.where(parallel, -np.inf, np.minimum(t_a, t_b))
        t_leave = np.where(parallel, np.inf, np.maximum(t_a, t_b))
        t_low = np.maximum(t_low, t_enter)
        t_high = np.minimum(t_high, t_leave)
    keep &= t_low <= t_high
    segments = np.stack([start + t_low[:, None] * delta, start + t_high[:, None] * delta], 1)
    return segments[keep]


def draw_lane_polylines(canvas: np.ndarray,
                        polylines: Sequence[np.ndarray],
                        values: Sequence[int],
                        thickness: int,
                        shift: int = 4,
                        tolerance: float = 0.05) -> np.ndarray:
    """Draw polylines (sub-pixel, clipped) into ``canvas`` with one value per polyline.

    Later polylines overwrite earlier ones where they overlap. Each polyline is first simplified
    with Douglas-Peucker (``cv2.approxPolyDP``) to ``tolerance`` pixels: dense lanes have many
    sub-pixel segments, and OpenCV draws every one as a thick line with round joints.

    Args:
        canvas (np.ndarray): (h, w) uint8/uint16/int32 image, drawn in place.
        polylines (Sequence[np.ndarray]): (n_i, 2) pixel coordinates (x, y), pixel centres at
            integers.
        values (Sequence[int]): the value drawn for each polyline.
        thickness (int): line thickness in pixels.
        shift (int): fractional bits of the coordinates passed to OpenCV. Defaults to 4.
        tolerance (float): simplification tolerance in pixels. Defaults to 0.05.

    Returns:
        np.ndarray: ``canvas``.
    """
    height, width = canvas.shape[:2]
    margin = float(thickness + 1)
    box = (-margin, -margin, width - 1 + margin, height - 1 + margin)
    scale = float(1 << shift)
    for points, value in zip(polylines, values):
        if len(points) < 2:
            continue
        if len(points) > 2 and tolerance > 0:
            points = cv2.approxPolyDP(np.ascontiguousarray(points, np.float32), tolerance,
                                      False).reshape(-1, 2).astype(np.float64)
        inside = ((points[:, 0] >= box[0]) & (points[:, 0] <= box[2]) & (points[:, 1] >= box[1]) &
                  (points[:, 1] <= box[3]))
        if inside.all():
            pieces: List[np.ndarray] = [np.round(points * scale).astype(np.int32)]
        else:
            segments = clip_segments(points, box)
            if not len(segments):
                continue
            pieces = list(np.round(segments * scale).astype(np.int32))
        cv2.polylines(canvas, pieces, False, int(value), thickness, cv2.LINE_8, shift)
    return canvas
