# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Matplotlib panels of the lane figures: BEV lanes, 3D lanes, height maps and their error.

Every function draws into an ``Axes`` it is given (no pyplot state), so the figure can be
rendered off screen by :class:`~matplotlib.backends.backend_agg.FigureCanvasAgg` and handed to
mmengine's visualisation backends as an RGB array (``docs/inference_and_visualization.md``).
Heights and errors are in metres; BEV axes are the ground frame (x right, y forward).
"""
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colorbar import Colorbar
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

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
                  origin='upper', aspect='equal', alpha=0.6)
    for points in gt_lanes:
        ax.plot(points[:, 0], points[:, 1], '--', color=_rgb(gt_color), linewidth=1.5)
    for points, color in zip(pred_lanes, pred_colors):
        ax.plot(points[:, 0], points[:, 1], '-', color=_rgb(color), linewidth=2.0)
    ax.set_xlim(*grid.lateral_range)
    ax.set_ylim(*grid.forward_range)
    ax.set_aspect('equal')
    ax.set_xlabel('x (m, right)')
    ax.set_ylabel('y (m, forward)')
    ax.set_title('BEV lanes: pred (solid)\nvs GT (dashed)' if len(gt_lanes) else 'BEV lanes',
                 fontsize=9)
    ax.tick_params(labelsize=8)
    ax.grid(True, linewidth=0.3)


def _z_limits(lanes: Sequence[np.ndarray]) -> Tuple[float, float]:
    """z range (m) of the lanes, padded; (-1, 1) without lanes."""
    values = [p[:, 2] for p in lanes if len(p)]
    if not values:
        return -1.0, 1.0
    values = np.concatenate(values)
    low, high = float(values.min()), float(values.max())
    pad = max(0.5, 0.1 * (high - low))
    return low - pad, high + pad


def z_exaggeration(grid: BEVGrid, z_limits: Tuple[float, float]) -> int:
    """Factor the 3D view stretches z by: 1 (equal scaling) when the z range is at least a
    0.4 of the lateral window, else the integer that brings it to about that (a few
    metres of height are invisible next to 100 m of road otherwise)."""
    lateral = grid.lateral_range[1] - grid.lateral_range[0]
    span = z_limits[1] - z_limits[0]
    return max(1, int(round(0.4 * lateral / span))) if span > 0 else 1


def plot_3d_lanes(ax: Axes, pred_lanes: Sequence[np.ndarray],
                  pred_colors: Sequence[Tuple[int, int, int]],
                  gt_lanes: Sequence[np.ndarray] = (), gt_color=(255, 0, 0),
                  grid: Optional[BEVGrid] = None) -> int:
    """3D plot (x, y, z) of the lanes on a ``projection='3d'`` axes, seen from the left rear.

    With ``grid`` the axes span the grid window and x and y are scaled equally in metres; z
    is scaled equally too unless the lanes' height range is too small to see, then it is
    stretched by :func:`z_exaggeration` (named in the z label).

    Args:
        ax (Axes): a 3D axes.
        pred_lanes (Sequence[np.ndarray]): per lane (n, 3) ground-frame points.
        pred_colors (Sequence[tuple]): RGB 0..255 per predicted lane.
        gt_lanes (Sequence[np.ndarray]): per GT lane (n, 3) points.
        gt_color (tuple): RGB of the GT lanes.
        grid (BEVGrid, optional): the window and the scaling of the axes.

    Returns:
        int: the z stretch factor (1: all axes equally scaled).
    """
    for points in gt_lanes:
        ax.plot(points[:, 0], points[:, 1], points[:, 2], '--', color=_rgb(gt_color),
                linewidth=1.2)
    for points, color in zip(pred_lanes, pred_colors):
        ax.plot(points[:, 0], points[:, 1], points[:, 2], '-', color=_rgb(color), linewidth=1.8)
    stretch = 1
    if grid is not None:
        z_low, z_high = _z_limits(list(gt_lanes) + list(pred_lanes))
        stretch = z_exaggeration(grid, (z_low, z_high))
        ax.set_xlim(*grid.lateral_range)
        ax.set_ylim(*grid.forward_range)
        ax.set_zlim(z_low, z_high)
        ax.set_box_aspect((grid.lateral_range[1] - grid.lateral_range[0],
                           grid.forward_range[1] - grid.forward_range[0],
                           (z_high - z_low) * stretch), zoom=1.05)
    ax.view_init(elev=25.0, azim=-40.0)
    ax.zaxis.set_major_locator(MaxNLocator(3))
    ax.set_xlabel('x (m)', fontsize=8)
    ax.set_ylabel('y (m)', fontsize=8)
    ax.set_zlabel('z (m)' if stretch == 1 else f'z (m, x{stretch})', fontsize=8)
    ax.tick_params(labelsize=7)
    ax.set_title('3D lanes' if stretch == 1 else f'3D lanes (z stretched x{stretch})',
                 fontsize=9)
    return stretch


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


def height_panels(pred: Optional[np.ndarray], gt: Optional[np.ndarray]) -> List[str]:
    """Names of the height-map panels there is content for: ``'pred'``, ``'gt'``, ``'error'``."""
    names = [name for name, value in (('pred', pred), ('gt', gt)) if value is not None]
    return names + (['error'] if len(names) == 2 else [])


def _map_axes(ax: Axes, title: str) -> None:
    ax.set_title(title, fontsize=9)
    ax.set_xlabel('x (m)')
    ax.tick_params(labelsize=8)


def plot_height_maps(fig: Figure, axes: Sequence[Axes], grid: BEVGrid,
                     pred: Optional[np.ndarray], gt: Optional[np.ndarray] = None,
                     mask: Optional[np.ndarray] = None) -> Dict[str, Colorbar]:
    """Height-map panels with colour bars: prediction, GT (valid cells) and error, those given.

    There is one axes per name of :func:`height_panels` (``pred``, ``gt``, ``error`` in that
    order; the error map needs both maps). The predicted and GT maps share one colour bar
    spanning :func:`height_range`; the error map (prediction - GT, valid GT cells only) has a
    symmetric bar of +- its largest error. Cells are drawn to scale (equal aspect in metres).

    Args:
        fig (Figure): the figure (colour bars are added to it).
        axes (Sequence[Axes]): one axes per panel of :func:`height_panels`.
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
    names = height_panels(pred, gt)
    if len(axes) != len(names):
        raise ValueError(f'plot_height_maps: {len(names)} panels ({", ".join(names) or "none"}) '
                         f'need as many axes, got {len(axes)}')
    bars: Dict[str, Colorbar] = {}
    if not names:
        return bars
    panel = dict(zip(names, axes))
    low, high = height_range(pred, gt, mask)
    show = dict(extent=grid_extent(grid), origin='upper', aspect='equal',
                interpolation='nearest', cmap=HEIGHT_CMAP, vmin=low, vmax=high)
    image = None
    if pred is not None:
        image = panel['pred'].imshow(pred, **show)
        _map_axes(panel['pred'], 'height map (pred)')
    if gt is not None:
        valid = _valid(gt, mask)
        image = panel['gt'].imshow(np.where(valid, gt, np.nan), **show)
        _map_axes(panel['gt'], 'height map (GT)')
    height_axes = [panel[name] for name in ('pred', 'gt') if name in panel]
    bars['height'] = fig.colorbar(image, ax=height_axes, label='height (m)', shrink=0.8)
    if 'error' not in panel:
        return bars
    error = np.where(valid, pred - gt, np.nan)
    bound = float(np.nanmax(np.abs(error))) if valid.any() else 0.0
    bound = bound if bound > 0 else 1e-3
    show.update(cmap=ERROR_CMAP, vmin=-bound, vmax=bound)
    err_image = panel['error'].imshow(error, **show)
    _map_axes(panel['error'], 'error pred - GT')
    bars['error'] = fig.colorbar(err_image, ax=panel['error'], label='error (m)', shrink=0.8)
    return bars
