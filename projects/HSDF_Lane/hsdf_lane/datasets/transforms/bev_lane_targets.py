# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``GenerateBEVLaneTargets``: BEV segmentation, instances, offsets and heatmap of the GT lanes."""
from typing import List, Optional, Tuple

import numpy as np
from mmcv.transforms import BaseTransform

from ...registry import TRANSFORMS
from ...structures.bev_grid import BEVGrid
from .lane_target_utils import (densify_lanes_along_rows, gaussian_lane_heatmap,
                                rasterize_lane_samples)


def select_target_lanes(lanes: List[np.ndarray], visibility: List[np.ndarray],
                        visibility_threshold: float,
                        min_lane_length: float) -> Tuple[List[int], List[np.ndarray]]:
    """Visible points of the lanes that get BEV targets.

    Args:
        lanes (list[np.ndarray]): (n_i, 3) ground-frame points.
        visibility (list[np.ndarray]): (n_i,) visibilities.
        visibility_threshold (float): points with visibility >= it are used.
        min_lane_length (float): lanes whose first-to-last visible point planar (x, y)
            distance is below it are skipped.

    Returns:
        tuple[list[int], list[np.ndarray]]: indices of the kept lanes and their visible finite
        points (k_i, 3), k_i >= 2.
    """
    kept, kept_points = [], []
    for index, (points, vis) in enumerate(zip(lanes, visibility)):
        points = np.asarray(points, np.float64).reshape(-1, 3)
        use = (np.asarray(vis).reshape(-1) >= visibility_threshold) & np.isfinite(points).all(1)
        points = points[use]
        if len(points) < 2:
            continue
        if np.hypot(*(points[-1, :2] - points[0, :2])) < min_lane_length:
            continue
        kept.append(index)
        kept_points.append(points)
    return kept, kept_points


@TRANSFORMS.register_module()
class GenerateBEVLaneTargets(BaseTransform):
    """BEV training targets of the lane head and the heatmap head (vectorised).

    Semantics (the official loader with its bugs fixed; docs/paper_vs_official.md, "Training
    targets and augmentation"):

    * Only points with visibility >= ``visibility_threshold`` are used. Lanes with fewer than two
      such points (the official loader crashes on zero) or whose first-to-last visible point
      planar distance is below ``min_lane_length`` get no BEV target; they stay in the GT lanes.
    * Each kept lane is densified along rows every ``1 / row_samples_per_cell`` row with linear
      interpolation of the column (no extrapolation past the ends; lanes that turn back in rows
      are handled per segment), and the samples are binned by floor with proper bounds
      ``0 <= row < H``, ``0 <= col < W`` (the official strict ``0 <`` never marks row/column 0).
    * ``instance``: lane rank + 1 among the kept lanes (contiguous 1..N; the official JSON index
      + 1 has gaps); later lanes win shared cells. ``seg`` = instance > 0.
    * ``offset``: per-cell mean of the fractional column of the lane's samples, in [0, 1)
      (0 = left edge of the cell, 1 = right edge). Per-cell z is not produced (unused by the
      official losses).
    * ``heatmap``: CenterNet Gaussians (``heatmap_sigma`` cells, square window of
      ``heatmap_radius``) at every lane cell, max-combined; exactly 1.0 on lane cells.

    Required keys: ``lanes_3d`` (list of (n_i, 3) ground-frame points), ``lane_visibility``.
    Added keys: ``gt_bev_targets`` dict with ``seg`` (1, H, W) float32, ``instance`` (1, H, W)
    int64, ``offset`` (1, H, W) float32, ``heatmap`` (1, H, W) float32, and
    ``bev_target_lane_indices`` (N,) int64, the GT lane index of instance id ``i + 1``.

    Args:
        bev_grid (dict): BEV grid config (``BEVGrid.from_cfg``).
        heatmap_sigma (float): Gaussian sigma in cells. Defaults to 2.0.
        heatmap_radius (int): stamp half-size in cells. Defaults to 6.
        min_lane_length (float): minimum planar lane length in metres. Defaults to 3.0.
        visibility_threshold (float): visibility of the used points. Defaults to 0.5.
        row_samples_per_cell (int): densification samples per row. Defaults to 20 (0.05 row).
    """

    def __init__(self,
                 bev_grid: dict,
                 heatmap_sigma: float = 2.0,
                 heatmap_radius: int = 6,
                 min_lane_length: float = 3.0,
                 visibility_threshold: float = 0.5,
                 row_samples_per_cell: int = 20) -> None:
        self.bev_grid = BEVGrid.from_cfg(bev_grid)
        if heatmap_sigma <= 0:
            raise ValueError(f'GenerateBEVLaneTargets: heatmap_sigma must be > 0, got '
                             f'{heatmap_sigma}')
        if int(heatmap_radius) != heatmap_radius or heatmap_radius < 0:
            raise ValueError(f'GenerateBEVLaneTargets: heatmap_radius must be an integer >= 0, '
                             f'got {heatmap_radius}')
        if int(row_samples_per_cell) != row_samples_per_cell or row_samples_per_cell < 1:
            raise ValueError('GenerateBEVLaneTargets: row_samples_per_cell must be an integer '
                             f'>= 1, got {row_samples_per_cell}')
        if min_lane_length < 0:
            raise ValueError(f'GenerateBEVLaneTargets: min_lane_length must be >= 0, got '
                             f'{min_lane_length}')
        self.heatmap_sigma = float(heatmap_sigma)
        self.heatmap_radius = int(heatmap_radius)
        self.min_lane_length = float(min_lane_length)
        self.visibility_threshold = float(visibility_threshold)
        self.row_samples_per_cell = int(row_samples_per_cell)

    def generate(self, lanes: List[np.ndarray],
                 visibility: List[np.ndarray]) -> Tuple[dict, np.ndarray]:
        """Targets of one frame.

        Args:
            lanes (list[np.ndarray]): (n_i, 3) ground-frame lane points.
            visibility (list[np.ndarray]): (n_i,) visibilities.

        Returns:
            tuple[dict, np.ndarray]: the ``gt_bev_targets`` dict (see the class docstring) and
            the (N,) int64 GT lane index of each instance id.
        """
        if len(lanes) != len(visibility):
            raise ValueError(f'GenerateBEVLaneTargets: {len(lanes)} lanes but '
                             f'{len(visibility)} visibility arrays')
        grid = self.bev_grid
        kept, kept_points = select_target_lanes(lanes, visibility, self.visibility_threshold,
                                                self.min_lane_length)
        if kept:
            points = np.concatenate(kept_points)
            ranks = np.repeat(np.arange(len(kept)), [len(p) for p in kept_points])
            rows, cols = grid.ground_to_grid(points[:, 0], points[:, 1])
            rows, cols, ranks = densify_lanes_along_rows(rows, cols, ranks,
                                                         self.row_samples_per_cell, grid.num_rows)
        else:
            rows = cols = np.zeros(0)
            ranks = np.zeros(0, np.int64)
        instance, offset = rasterize_lane_samples(rows, cols, ranks, len(kept), grid.shape)
        heatmap = gaussian_lane_heatmap(instance > 0, self.heatmap_sigma, self.heatmap_radius)
        targets = dict(seg=(instance > 0).astype(np.float32)[None],
                       instance=instance[None],
                       offset=offset[None],
                       heatmap=heatmap[None])
        return targets, np.asarray(kept, np.int64)

    def transform(self, results: dict) -> Optional[dict]:
        """Add ``gt_bev_targets`` and ``bev_target_lane_indices`` to ``results``."""
        for key in ('lanes_3d', 'lane_visibility'):
            if key not in results:
                raise KeyError(f'GenerateBEVLaneTargets needs results["{key}"] (from the '
                               'dataset)')
        targets, kept = self.generate(results['lanes_3d'], results['lane_visibility'])
        results['gt_bev_targets'] = targets
        results['bev_target_lane_indices'] = kept
        return results

    def __repr__(self) -> str:
        return (f'{type(self).__name__}(bev_grid={self.bev_grid.to_cfg()}, '
                f'heatmap_sigma={self.heatmap_sigma}, heatmap_radius={self.heatmap_radius}, '
                f'min_lane_length={self.min_lane_length}, '
                f'visibility_threshold={self.visibility_threshold}, '
                f'row_samples_per_cell={self.row_samples_per_cell})')
