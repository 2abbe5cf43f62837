# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Pseudo height maps from the lanes (row E) or the LiDAR and the lanes (row F) of the paper's
height-supervision ablation; ``tools/dataset_converters/make_pseudo_height_maps.py`` is the
command line, which says what each row is."""
import argparse
import os
import os.path as osp
from functools import partial
from typing import Dict, List

import numpy as np
from mmengine.config import Config
from mmengine.utils import track_parallel_progress, track_progress
from scipy.interpolate import LinearNDInterpolator
from scipy.spatial import QhullError, cKDTree

from ...structures.bev_grid import BEVGrid
from ...structures.camera_frames import (OPENCV_TO_WAYMO_CAM, check_rigid,
                                         openlane_opencv_cam_to_ground)
from ..lane_parsing import load_openlane_json, unpack_lanes
from ..openlane_dataset import scan_openlane_annotations


def resample_lane_points(lanes: List[np.ndarray], visibility: List[np.ndarray],
                         spacing: float) -> np.ndarray:
    """Visible lane points resampled every ``spacing`` metres along each lane.

    Args:
        lanes (list[np.ndarray]): (n_i, 3) ground-frame lane points.
        visibility (list[np.ndarray]): (n_i,) visibility of each point (> 0.5 = visible).
        spacing (float): arc-length step in metres.

    Returns:
        np.ndarray: (M, 3) float64 points of all lanes (original vertices included).
    """
    out = []
    for points, vis in zip(lanes, visibility):
        points = np.asarray(points, np.float64)[np.asarray(vis) > 0.5]
        if len(points) == 0:
            continue
        if len(points) == 1:
            out.append(points)
            continue
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points[:, :2], axis=0),
                                                              axis=1))])
        steps = np.union1d(np.arange(0.0, arc[-1], spacing), arc)
        out.append(np.stack([np.interp(steps, arc, points[:, k]) for k in range(3)], axis=1))
    return np.concatenate(out) if out else np.zeros((0, 3))


def lane_height_map(lane_points: np.ndarray, grid: BEVGrid,
                    lateral_margin: float) -> np.ndarray:
    """Row-E height map: linear interpolation over the lanes' triangulation, nearest beyond.

    Args:
        lane_points (np.ndarray): (M, 3) ground-frame lane points.
        grid (BEVGrid): the output grid.
        lateral_margin (float): cells outside the convex hull within this distance (m) of a lane
            point are filled with the nearest point's height.

    Returns:
        np.ndarray: (2, H, W) float32, height and 0/1 mask.
    """
    x, y = grid.cell_centers()
    cells = np.stack([x.ravel(), y.ravel()], axis=1)
    height = np.full(len(cells), np.nan)
    if len(lane_points) >= 3:
        try:
            height = LinearNDInterpolator(lane_points[:, :2], lane_points[:, 2])(cells)
        except QhullError:  # all points collinear (a single straight lane): no 2D hull
            pass
    if len(lane_points):
        distance, nearest = cKDTree(lane_points[:, :2]).query(cells)
        fill = np.isnan(height) & (distance <= lateral_margin)
        height[fill] = lane_points[nearest[fill], 2]
    valid = np.isfinite(height)
    height = np.where(valid, height, 0.0).reshape(grid.shape)
    return np.stack([height, valid.reshape(grid.shape)]).astype(np.float32)


def vehicle_to_ground(points: np.ndarray, extrinsic: np.ndarray) -> np.ndarray:
    """Waymo vehicle-frame points -> the ground frame of the lanes and height maps.

    Vehicle -> Waymo camera (inverse of ``extrinsic``) -> OpenCV camera -> ground, with the
    same transforms the annotation parser uses for the lanes.

    Args:
        points (np.ndarray): (N, 3) vehicle-frame points (x forward, y left, z up).
        extrinsic (np.ndarray): (4, 4) Waymo camera -> vehicle transform of the frame.

    Returns:
        np.ndarray: (N, 3) float64 ground-frame points (x right, y forward, z up).
    """
    extrinsic = check_rigid(extrinsic, 'extrinsic')
    vehicle_to_cam = np.linalg.inv(extrinsic)
    transform = openlane_opencv_cam_to_ground(extrinsic)
    transform[:3, :3] = transform[:3, :3] @ np.linalg.inv(OPENCV_TO_WAYMO_CAM)
    transform = transform @ vehicle_to_cam
    points = np.asarray(points, np.float64)
    return points @ transform[:3, :3].T + transform[:3, 3]


def lidar_cell_heights(points: np.ndarray, grid: BEVGrid, min_points: int,
                       inlier_band: float) -> np.ndarray:
    """Robust per-cell road height from ground-frame LiDAR points.

    Args:
        points (np.ndarray): (N, 3) ground-frame points.
        grid (BEVGrid): the output grid.
        min_points (int): cells with fewer points get no height.
        inlier_band (float): points higher than the cell's lower quartile + this (m) are
            discarded before the median.

    Returns:
        np.ndarray: (H, W) float64 heights, NaN where the cell has no estimate.
    """
    out = np.full(grid.shape[0] * grid.shape[1], np.nan)
    inside = grid.contains(points[:, 0], points[:, 1])
    points = points[inside]
    if len(points) == 0:
        return out.reshape(grid.shape)
    row, col = grid.ground_to_grid(points[:, 0], points[:, 1])
    row = np.clip(np.floor(row).astype(np.int64), 0, grid.shape[0] - 1)
    col = np.clip(np.floor(col).astype(np.int64), 0, grid.shape[1] - 1)
    cell = row * grid.shape[1] + col
    order = np.lexsort((points[:, 2], cell))  # by cell, then by height
    cell, z = cell[order], points[order, 2]
    starts = np.flatnonzero(np.r_[True, cell[1:] != cell[:-1]])
    sizes = np.diff(np.r_[starts, len(cell)])
    # lower quartile with linear interpolation (np.quantile's default) per cell
    position = 0.25 * (sizes - 1)
    below = starts + np.floor(position).astype(np.int64)
    above = np.minimum(below + 1, starts + sizes - 1)
    low = z[below] + (position - np.floor(position)) * (z[above] - z[below])
    group = np.repeat(np.arange(len(starts)), sizes)
    # the kept points (<= low + band) are a prefix of each sorted cell: median of the prefix
    kept = np.bincount(group, weights=z <= low[group] + inlier_band).astype(np.int64)
    median = 0.5 * (z[starts + (kept - 1) // 2] + z[starts + kept // 2])
    enough = sizes >= min_points
    out[cell[starts[enough]]] = median[enough]
    return out.reshape(grid.shape)


def lidar_lane_height_map(lidar_heights: np.ndarray, lane_map: np.ndarray, grid: BEVGrid,
                          road_margin: float, max_deviation: float) -> np.ndarray:
    """Row-F height map: robust LiDAR cells on the road, the lane surface elsewhere.

    Args:
        lidar_heights (np.ndarray): (H, W) from :func:`lidar_cell_heights` (NaN = none).
        lane_map (np.ndarray): (2, H, W) from :func:`lane_height_map`.
        grid (BEVGrid): the grid (its resolution converts ``road_margin`` to cells).
        road_margin (float): LiDAR cells farther than this (m) from the lane region are dropped.
        max_deviation (float): LiDAR cells more than this (m) from the lane surface are dropped.

    Returns:
        np.ndarray: (2, H, W) float32, height and 0/1 mask.
    """
    lane_valid = lane_map[1] > 0.5
    road = lane_valid.copy()
    for _ in range(int(np.ceil(road_margin / grid.resolution))):  # 4-neighbour dilation
        grown = road.copy()
        grown[1:] |= road[:-1]
        grown[:-1] |= road[1:]
        grown[:, 1:] |= road[:, :-1]
        grown[:, :-1] |= road[:, 1:]
        road = grown
    keep = np.isfinite(lidar_heights) & road
    deviation = np.abs(np.nan_to_num(lidar_heights) - lane_map[0])
    keep &= ~lane_valid | (deviation <= max_deviation)
    height = np.where(keep, lidar_heights, np.where(lane_valid, lane_map[0], 0.0))
    valid = keep | lane_valid
    return np.stack([np.where(valid, height, 0.0), valid]).astype(np.float32)


def load_lidar(path: str, bin_columns: int) -> np.ndarray:
    """(N, 3) x, y, z of a ``.npy`` (N, >= 3) or float32 ``.bin`` point file.

    Raises:
        FileNotFoundError / ValueError naming the file.
    """
    if not osp.isfile(path):
        raise FileNotFoundError(f'{path}: LiDAR file does not exist')
    if path.endswith('.bin'):
        raw = np.fromfile(path, dtype=np.float32)
        if raw.size % bin_columns:
            raise ValueError(f'{path}: {raw.size} float32 values are not a multiple of '
                             f'--bin-columns {bin_columns}')
        points = raw.reshape(-1, bin_columns)
    else:
        points = np.load(path, allow_pickle=False)
    if points.ndim != 2 or points.shape[1] < 3:
        raise ValueError(f'{path}: points must have shape (N, >= 3), got {points.shape}')
    points = points[:, :3].astype(np.float64)
    return points[np.all(np.isfinite(points), axis=1)]


def lidar_path(lidar_dir: str, segment: str, timestamp: str) -> str:
    """The frame's point file: ``.npy`` if present, else ``.bin``."""
    stem = osp.join(lidar_dir, segment, timestamp)
    return stem + '.npy' if osp.isfile(stem + '.npy') else stem + '.bin'


def make_frame(frame: str, args: argparse.Namespace, grid: BEVGrid) -> Dict[str, float]:
    """Write the pseudo map of one frame; return error sums against the dense GT if asked."""
    ann_dir = osp.join(args.data_root, args.version)
    info = unpack_lanes(load_openlane_json(osp.join(ann_dir, osp.splitext(frame)[0] + '.json'),
                                           expected_file_path=frame))
    lane_points = resample_lane_points(info['lanes_3d'], info['lane_visibility'], args.spacing)
    result = lane_height_map(lane_points, grid, args.lateral_margin)
    if args.mode == 'lidar':
        points = vehicle_to_ground(
            load_lidar(lidar_path(args.lidar_dir, info['segment'], info['timestamp']),
                       args.bin_columns), info['extrinsic'])
        heights = lidar_cell_heights(points, grid, args.min_points, args.inlier_band)
        result = lidar_lane_height_map(heights, result, grid, args.road_margin,
                                       args.max_deviation)
    out_path = osp.join(args.out_dir, info['height_map_path'])
    os.makedirs(osp.dirname(out_path), exist_ok=True)
    np.save(out_path, result)
    if not args.compare_gt:
        return {}
    gt = np.load(osp.join(args.data_root, info['height_map_path']))
    both = (gt[1] > 0.5) & (result[1] > 0.5)
    error = np.abs(result[0] - gt[0])[both]
    return dict(abs_sum=float(error.sum()), sq_sum=float((error**2).sum()),
                count=int(both.sum()), gt_count=int((gt[1] > 0.5).sum()))


def make_pseudo_height_maps(args: argparse.Namespace) -> Dict[str, float]:
    """Write the pseudo maps of every frame of ``args.split`` (the arguments of
    ``tools/dataset_converters/make_pseudo_height_maps.py``); with ``args.compare_gt`` return
    the MAE, RMSE and coverage against the dense maps (else an empty dict)."""
    grid = BEVGrid.from_cfg(Config.fromfile(args.grid_config).bev_grid)
    frames = scan_openlane_annotations(osp.join(args.data_root, args.version), args.split)
    task = partial(make_frame, args=args, grid=grid)
    if args.workers > 0:
        results = track_parallel_progress(task, frames, args.workers)
    else:
        results = track_progress(task, frames)
    print(f'wrote {len(frames)} {args.mode} pseudo height maps to '
          f'{osp.join(args.out_dir, "heightmap_" + args.split)}')
    if not args.compare_gt:
        return {}
    count = sum(r['count'] for r in results)
    summary = dict(mae=sum(r['abs_sum'] for r in results) / max(count, 1),
                   rmse=float(np.sqrt(sum(r['sq_sum'] for r in results) / max(count, 1))),
                   coverage=count / max(sum(r['gt_count'] for r in results), 1))
    print(f'against the dense maps: MAE {summary["mae"]:.4f} m, RMSE {summary["rmse"]:.4f} m '
          f'over the {100 * summary["coverage"]:.1f}% of valid GT cells the pseudo maps cover')
    return summary
