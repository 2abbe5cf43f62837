# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``Lane3DLocalVisualizer``: the 3D-lane figure of one frame, for mmengine's vis backends."""
from typing import Any, Dict, List, Optional, Sequence, Tuple

import mmcv
import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mmengine.dist import master_only
from mmengine.visualization import Visualizer

from ..registry import VISUALIZERS
from ..structures.bev_grid import BEVGrid
from .lane_drawing import GT_COLOR, draw_lanes_on_image, intrinsic_for_image, lane_color
from .lane_figure import height_panels, plot_3d_lanes, plot_bev_lanes, plot_height_maps


def _numpy(value) -> np.ndarray:
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy()
    return np.asarray(value)


def _lanes(sample, field: str, score_thr: float) -> Tuple[List[np.ndarray], List[int]]:
    """(n, 3) float64 lanes and their labels of ``sample.<field>`` (scores >= ``score_thr``)."""
    if sample is None or field not in sample:
        return [], []
    instances = sample.get(field)
    points = [_numpy(p).astype(np.float64).reshape(-1, 3) for p in instances.points]
    labels = _numpy(instances.labels).reshape(-1).tolist() if 'labels' in instances else \
        [None] * len(points)
    if 'scores' in instances:
        keep = _numpy(instances.scores).reshape(-1) >= score_thr
        points = [p for p, k in zip(points, keep) if k]
        labels = [lab for lab, k in zip(labels, keep) if k]
    return points, labels


def _map(sample, field: str, key: str) -> Optional[np.ndarray]:
    """``sample.<field>.<key>`` as an (H, W) float64 array, or None when absent."""
    if sample is None or field not in sample or key not in sample.get(field):
        return None
    value = _numpy(sample.get(field).get(key))
    return value.reshape(value.shape[-2:]).astype(np.float64)


@VISUALIZERS.register_module()
class Lane3DLocalVisualizer(Visualizer):
    """Draws one frame as the paper's qualitative figures do, for any mmengine vis backend.

    Only the panels there is content for are laid out. Left column: the image with the
    predicted lanes projected (coloured by ``color_by``) and the GT lanes (red, dashed), over a
    3D view of the lanes (x and y equally scaled in metres; z too unless its range is too small
    to see, then stretched by the factor its label names). Right, as full-height columns drawn
    to scale: the BEV lanes, prediction vs GT when there is GT (over the predicted lane
    probability when the sample has ``pred_bev_maps``), then the predicted height map and,
    when the sample has one, the GT height map (valid cells) and the error map, with colour
    bars in metres. See ``docs/inference_and_visualization.md``.

    Args:
        name (str): instance name. Defaults to ``'visualizer'``.
        vis_backends (list[dict], optional): e.g. ``LocalVisBackend``, ``TensorboardVisBackend``.
        save_dir (str, optional): directory of the backends.
        bev_grid (dict, optional): the BEV grid of the height maps; the visualisation hook and
            the inference API set it from the model (:meth:`set_bev_grid`).
        color_by (str): prediction colours: ``'instance'`` (default; the BEV head predicts no
            category, every lane gets the post-processor's label), ``'category'`` or ``'single'``.
        figure_height (float): figure height in inches; the width follows from the panels
            drawn. Defaults to 9.
        dpi (int): figure resolution. Defaults to 80 (720 pixels high).
        line_width (int): width in pixels of predicted lanes on an image up to 1000 px wide,
            proportionally more on larger ones (GT: half, at least 1).
    """

    def __init__(self,
                 name: str = 'visualizer',
                 vis_backends: Optional[List[dict]] = None,
                 save_dir: Optional[str] = None,
                 bev_grid: Optional[dict] = None,
                 color_by: str = 'instance',
                 figure_height: float = 9.0,
                 dpi: int = 80,
                 line_width: int = 3,
                 **kwargs) -> None:
        super().__init__(name=name, vis_backends=vis_backends, save_dir=save_dir, **kwargs)
        lane_color(0, 1, color_by)  # validates color_by
        self.color_by = color_by
        if figure_height <= 0:
            raise ValueError(f'figure_height must be positive, got {figure_height}')
        self.figure_height = float(figure_height)
        self.dpi = int(dpi)
        self.line_width = int(line_width)
        self.bev_grid = BEVGrid.from_cfg(bev_grid) if bev_grid is not None else None

    def set_bev_grid(self, bev_grid) -> None:
        """Set the grid of the height maps (a config dict or :class:`BEVGrid`)."""
        self.bev_grid = BEVGrid.from_cfg(bev_grid)

    # ------------------------------------------------------------------ panels
    def draw_image_panel(self, image: np.ndarray, data_sample, draw_gt: bool = True,
                         draw_pred: bool = True, pred_score_thr: float = 0.0) -> np.ndarray:
        """Panel 1: ``image`` (H, W, 3) RGB uint8 with the lanes projected; returns a copy.

        ``K`` for the image comes from :func:`intrinsic_for_image` (any image size works);
        ``ground2cam`` from the sample metainfo.
        """
        metainfo = data_sample.metainfo
        intrinsic = intrinsic_for_image(metainfo, image.shape)
        ground2cam = np.asarray(metainfo['ground2cam'], np.float64)
        canvas = np.ascontiguousarray(image)
        # widths are for a ~1000 px wide image; larger images get proportionally wider lines
        width = max(self.line_width, int(round(self.line_width * image.shape[1] / 1000)))
        if draw_pred:
            lanes, labels = _lanes(data_sample, 'pred_lanes_3d', pred_score_thr)
            colors = [lane_color(i, lab, self.color_by) for i, lab in enumerate(labels)]
            canvas = draw_lanes_on_image(canvas, lanes, intrinsic, ground2cam, colors,
                                         thickness=width)
        if draw_gt:
            lanes, _ = _lanes(data_sample, 'gt_lanes_3d', 0.0)
            canvas = draw_lanes_on_image(canvas, lanes, intrinsic, ground2cam,
                                         [GT_COLOR] * len(lanes),
                                         thickness=max(1, width // 2),
                                         dash=4.0 * width)
        return canvas

    def build_figure(self, image: np.ndarray, data_sample, draw_gt: bool = True,
                     draw_pred: bool = True,
                     pred_score_thr: float = 0.0) -> Tuple[Figure, Dict[str, Any]]:
        """The figure of one frame (not rendered yet).

        Args:
            image (np.ndarray): (H, W, 3) RGB uint8 camera image of the frame, any size.
            data_sample (LaneDataSample): with ``ground2cam`` / ``intrinsic`` / ``img_shape``
                metainfo and any of ``pred_lanes_3d``, ``gt_lanes_3d``, ``pred_height_map``,
                ``gt_height_map``, ``pred_bev_maps``.
            draw_gt (bool): draw the GT lanes and height map.
            draw_pred (bool): draw the predictions.
            pred_score_thr (float): hide predicted lanes scored below it.

        Returns:
            tuple[Figure, dict]: the figure and ``image`` (the drawn image panel array),
            ``colorbars`` (dict of the height-map colour bars), ``axes`` (dict of the axes).
        """
        if self.bev_grid is None:
            raise RuntimeError('Lane3DLocalVisualizer: call set_bev_grid (or pass bev_grid) '
                               'before drawing')
        if not (isinstance(image, np.ndarray) and image.ndim == 3 and image.shape[2] == 3
                and image.dtype == np.uint8):
            raise ValueError('Lane3DLocalVisualizer: image must be an (H, W, 3) RGB uint8 array, '
                             f'got {getattr(image, "shape", None)} {getattr(image, "dtype", None)}')
        drawn = self.draw_image_panel(image, data_sample, draw_gt, draw_pred, pred_score_thr)
        pred, labels = _lanes(data_sample, 'pred_lanes_3d', pred_score_thr) if draw_pred \
            else ([], [])
        colors = [lane_color(i, lab, self.color_by) for i, lab in enumerate(labels)]
        gt = _lanes(data_sample, 'gt_lanes_3d', 0.0)[0] if draw_gt else []
        pred_height = _map(data_sample, 'pred_height_map', 'height') if draw_pred else None
        gt_height = _map(data_sample, 'gt_height_map', 'height') if draw_gt else None
        gt_mask = _map(data_sample, 'gt_height_map', 'mask') if draw_gt else None
        maps = height_panels(pred_height, gt_height)

        fig, spec = self._layout(image.shape, len(maps))
        axes = dict(image=fig.add_subplot(spec[0, 0]),
                    lanes_3d=fig.add_subplot(spec[1, 0], projection='3d'),
                    bev=fig.add_subplot(spec[:, 1]),
                    height=[fig.add_subplot(spec[:, 2 + k]) for k in range(len(maps))])
        axes['image'].imshow(drawn)
        # folder and frame on two lines: an OpenLane path is wider than the image
        head, _, tail = str(data_sample.metainfo.get('file_path', '')).rpartition('/')
        axes['image'].set_title(f'{head}/\n{tail}' if head else tail, fontsize=8)
        axes['image'].set_axis_off()
        seg = _map(data_sample, 'pred_bev_maps', 'seg') if draw_pred else None
        plot_bev_lanes(axes['bev'], self.bev_grid, pred, colors, gt, GT_COLOR,
                       seg_prob=None if seg is None else 1.0 / (1.0 + np.exp(-seg)))
        plot_3d_lanes(axes['lanes_3d'], pred, colors, gt, GT_COLOR, grid=self.bev_grid)
        bars = plot_height_maps(fig, axes['height'], self.bev_grid, pred_height, gt_height,
                                gt_mask)
        return fig, dict(image=drawn, colorbars=bars, axes=axes)

    def _layout(self, image_shape: Sequence[int], num_maps: int) -> Tuple[Figure, Any]:
        """Figure and grid: image over 3D view on the left, BEV and ``num_maps`` height maps
        as full-height columns on the right, each column as wide as its content needs."""
        height = self.figure_height
        grid = self.bev_grid
        image_width = max(6.0, 0.5 * height * image_shape[1] / image_shape[0])
        # a BEV column: the grid window to scale over the figure height, plus its axis labels
        window = (grid.lateral_range[1] - grid.lateral_range[0]) / \
            (grid.forward_range[1] - grid.forward_range[0])
        column = max(1.8, 0.8 * height * window) + 0.6
        bars = (num_maps > 0) + (num_maps == 3)
        widths = [image_width, column + 0.3] + [column + 0.5 * bars / max(num_maps, 1)] * num_maps
        fig = Figure(figsize=(sum(widths), height), dpi=self.dpi, layout='constrained')
        return fig, fig.add_gridspec(2, 2 + num_maps, width_ratios=widths,
                                     height_ratios=(1.0, 1.0))

    @staticmethod
    def render(fig: Figure) -> np.ndarray:
        """Rasterise a figure off screen: (H, W, 3) RGB uint8."""
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    # ------------------------------------------------------------------ mmengine API
    @master_only
    def add_datasample(self,
                       name: str,
                       image: np.ndarray,
                       data_sample=None,
                       draw_gt: bool = True,
                       draw_pred: bool = True,
                       show: bool = False,
                       wait_time: float = 0.0,
                       out_file: Optional[str] = None,
                       pred_score_thr: float = 0.0,
                       step: int = 0) -> None:
        """Draw the figure of one frame and show it, save it to ``out_file`` or send it to
        every vis backend (``add_image(name, figure, step)``), as mmdet's visualizers do.

        Args:
            name (str): image name for the backends.
            image (np.ndarray): (H, W, 3) RGB uint8 camera image.
            data_sample (LaneDataSample): the frame (see :meth:`build_figure`).
            draw_gt (bool): draw GT. Defaults to True.
            draw_pred (bool): draw predictions. Defaults to True.
            show (bool): open a window. Defaults to False.
            wait_time (float): seconds the window stays open.
            out_file (str, optional): write the figure here (PNG) instead of the backends.
            pred_score_thr (float): hide predicted lanes scored below it.
            step (int): global step for the backends.
        """
        if data_sample is None:
            raise ValueError('Lane3DLocalVisualizer.add_datasample needs a data_sample')
        fig, _ = self.build_figure(image, data_sample, draw_gt, draw_pred, pred_score_thr)
        drawn = self.render(fig)
        self.set_image(drawn)
        if show:
            self.show(drawn, win_name=name, wait_time=wait_time)
        if out_file is not None:
            mmcv.imwrite(mmcv.rgb2bgr(drawn), out_file)
        else:
            self.add_image(name, drawn, step)
