# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Matplotlib panels of the lane figures: BEV lanes, 3D lanes, height maps and their error.

Every function draws into an ``Axes`` it is given (no pyplot state), so the figure can be
rendered off screen by :class:`~matplotlib.backends.backend_agg.FigureCanvasAgg` and handed to
mmengine's visualisation backends as an RGB array (``docs/inference_and_visualization.md``).
Heights and errors are in metres; BEV axes are the ground frame (x right, y forward).
"""
from typing import Dict, Optional, Sequence, Tuple

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colorbar import Colorbar
from matplotlib.figure import Figure

from ..structures.bev_grid import BEVGrid

#: Matplotlib colour maps of the height and error panels.
HEIGHT_CMAP = 'viridis'
ERROR_CMAP = 'RdBu_r'


def _rgb(color: Tuple[int, int, int]) -> Tuple[float, float, float]:
    return tuple(c / 255.0 for c in color)


def grid_extent(grid: BEVGrid) -> Tuple[float, float, float, float]:
    """``imshow`` extent (left, right, bottom, top) in metres of a BEV raster (row 0 farthest)."""
    return (grid.lateral_range[0], grid.lateral_range[1], grid.forward_range[0],
            grid.forward_range[1])


def plot_bev_lanes(ax: Axes, grid: BEVGrid, pred_lanes: Sequence[np.ndarray],
                   pred_colors: Sequence[Tuple[int, int, int]],
                   gt_lanes: Sequence[np.ndarray] = (), gt_color=(255, 0, 0),
                   seg_prob: Optional[np.ndarray] = None) -> None:
    """BEV plot of predicted (solid) vs GT (red dashed) lanes over the grid window.

    Args:
        ax (Axes): target axes.
        grid (BEVGrid): the grid whose window is shown.
        pred_lanes (Sequence[np.ndarray]): per lane (n, 3) ground-frame points.
        pred_colors (Sequence[tuple]): RGB 0..255 per predicted lane.
        gt_lanes (Sequence[np.ndarray]): per GT lane (n, 3) points.
        gt_color (tuple): RGB of the GT lanes.
        seg_prob (np.ndarray, optional): (H, W) lane probability drawn as a grey background.
    """
    if seg_prob is not None:
        ax.imshow(seg_prob, cmap='Greys', vmin=0.0, vmax=1.0, extent=grid_extent(grid),
                  origin='upper', aspect='auto', alpha=0.6)
    for points in gt_lanes:
        ax.plot(points[:, 0], points[:, 1], '--', color=_rgb(gt_color), linewidth=1.5)
    for points, color in zip(pred_lanes, pred_colors):
        ax.plot(points[:, 0], points[:, 1], '-', color=_rgb(color), linewidth=2.0)
    ax.set_xlim(*grid.lateral_range)
    ax.set_ylim(*grid.forward_range)
    ax.set_xlabel('x (m, right)')
    ax.set_ylabel('y (m, forward)')
    ax.set_title('BEV: prediction (solid) vs GT (dashed)', fontsize=9)
    ax.grid(True, linewidth=0.3)


def plot_3d_lanes(ax: Axes, pred_lanes: Sequence[np.ndarray],
                  pred_colors: Sequence[Tuple[int, int, int]],
                  gt_lanes: Sequence[np.ndarray] = (), gt_color=(255, 0, 0),
                  grid: Optional[BEVGrid] = None) -> None:
    """3D plot (x, y, z) of the lanes on a ``projection='3d'`` axes."""
    for points in gt_lanes:
        ax.plot(points[:, 0], points[:, 1], points[:, 2], '--', color=_rgb(gt_color),
                linewidth=1.2)
    for points, color in zip(pred_lanes, pred_colors):
        ax.plot(points[:, 0], points[:, 1], points[:, 2], '-', color=_rgb(color), linewidth=1.8)
    if grid is not None:
        ax.set_xlim(*grid.lateral_range)
        ax.set_ylim(*grid.forward_range)
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_zlabel('z (m)')
    ax.set_title('3D lanes', fontsize=9)


def _valid(gt: np.ndarray, mask: Optional[np.ndarray]) -> np.ndarray:
    return np.isfinite(gt) if mask is None else (mask > 0.5) & np.isfinite(gt)


def height_range(pred: Optional[np.ndarray], gt: Optional[np.ndarray],
                 mask: Optional[np.ndarray]) -> Tuple[float, float]:
    """Shared colour range (min, max) in metres of the predicted map and the valid GT cells."""
    values = [np.zeros(0)]
    if pred is not None:
        values.append(pred[np.isfinite(pred)])
    if gt is not None:
        values.append(gt[_valid(gt, mask)])
    values = np.concatenate(values)
    if values.size == 0:
        return 0.0, 1.0
    low, high = float(values.min()), float(values.max())
    return (low, high) if high > low else (low - 0.5, high + 0.5)


def _blank(ax: Axes, text: str) -> None:
    ax.text(0.5, 0.5, text, ha='center', va='center', transform=ax.transAxes)
    ax.set_axis_off()


def plot_height_maps(fig: Figure, axes: Sequence[Axes], grid: BEVGrid,
                     pred: Optional[np.ndarray], gt: Optional[np.ndarray] = None,
                     mask: Optional[np.ndarray] = None) -> Dict[str, Colorbar]:
    """Predicted height map, GT height map and error map (masked by valid GT), with colour bars.

    The predicted and GT maps share one colour bar spanning :func:`height_range`; the error
    map (prediction - GT, valid GT cells only) has a symmetric bar of +- its largest error.
    A missing map leaves its panel (and the error panel) blank.

    Args:
        fig (Figure): the figure (colour bars are added to it).
        axes (Sequence[Axes]): three axes: prediction, GT, error.
        grid (BEVGrid): the grid of the maps.
        pred (np.ndarray, optional): (H, W) predicted heights (m).
        gt (np.ndarray, optional): (H, W) GT heights (m).
        mask (np.ndarray, optional): (H, W) GT validity (1 = valid).

    Returns:
        dict[str, Colorbar]: ``'height'`` (when a map is given) and ``'error'`` (with both).
    """
    for name, value in (('prediction', pred), ('GT', gt)):
        if value is not None and value.shape != grid.shape:
            raise ValueError(f'{name} height map has shape {value.shape}, the BEV grid is '
                             f'{grid.shape}')
    bars: Dict[str, Colorbar] = {}
    if pred is None and gt is None:
        for ax in axes:
            _blank(ax, 'no height map')
        return bars
    low, high = height_range(pred, gt, mask)
    show = dict(extent=grid_extent(grid), origin='upper', aspect='auto',
                interpolation='nearest', cmap=HEIGHT_CMAP, vmin=low, vmax=high)
    image = None
    if pred is not None:
        image = axes[0].imshow(pred, **show)
        axes[0].set_title('height map H (pred)', fontsize=9)
    else:
        _blank(axes[0], 'no prediction')
    if gt is not None:
        valid = _valid(gt, mask)
        image = axes[1].imshow(np.where(valid, gt, np.nan), **show)
        axes[1].set_title('H (GT)', fontsize=9)
    else:
        _blank(axes[1], 'no GT')
    bars['height'] = fig.colorbar(image, ax=list(axes[:2]), label='height (m)')
    if pred is None or gt is None:
        _blank(axes[2], 'no error map')
        return bars
    error = np.where(valid, pred - gt, np.nan)
    bound = float(np.nanmax(np.abs(error))) if valid.any() else 0.0
    bound = bound if bound > 0 else 1e-3
    show.update(cmap=ERROR_CMAP, vmin=-bound, vmax=bound)
    err_image = axes[2].imshow(error, **show)
    axes[2].set_title('error pred - GT (valid GT)', fontsize=9)
    bars['error'] = fig.colorbar(err_image, ax=axes[2], label='error (m)')
    for ax in axes:
        ax.set_xlabel('x (m)')
    return bars
