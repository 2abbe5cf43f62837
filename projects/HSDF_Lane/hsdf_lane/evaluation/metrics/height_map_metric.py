# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``HeightMapMetric``: MAE / RMSE / threshold accuracy of the dense BEV height map, and
optionally per forward-range bin the bias and the slope of predicted vs GT height."""
from collections import OrderedDict
from typing import Dict, Mapping, Optional, Sequence, Union

import numpy as np
from mmengine.evaluator import BaseMetric
from mmengine.logging import print_log

from ....hsdf_lane_core.evaluation.height_map_eval import (HEIGHT_MOMENT_FIELDS,
                                                            height_map_moment_sums,
                                                            range_bin_regions,
                                                            summarize_height_map_moments)
from ...registry import METRICS
from ...structures.bev_grid import BEVGrid
from ..functional import (HEIGHT_ACCURACY_THRESHOLDS, height_map_error_sums,
                          summarize_height_map_sums)
from .sample_fields import (as_sample_dict, count_unseen_frames, sample_field, sample_name,
                            skipped_frame_names, to_numpy)


@METRICS.register_module()
class HeightMapMetric(BaseMetric):
    """Height-map errors over valid GT cells, pooled over all frames (docs/evaluation.md).

    Reports ``MAE`` and ``RMSE`` (metres), ``acc_<t>`` (fraction of cells with |error| < t)
    and ``cells`` for the whole grid, and the same under ``close/`` (cells whose forward
    centre is at most ``close_range``) and ``far/``. With ``range_bins`` it also reports, for
    each forward-range bin ``[a, b)`` (the last one closed) under ``range_<a>-<b>/``: ``MAE``,
    ``RMSE``, ``cells``, ``flat_MAE`` (mean |gt|), ``bias`` (mean pred - gt), ``slope`` and
    ``intercept`` of the least-squares line pred ~ slope * gt + intercept (NaN when the bin's
    GT variance is 0) and ``corr`` (Pearson). Frames are deduplicated by ``file_path``, and
    only per-frame sums are collected, so distributed runs are exact.

    Args:
        bev_grid (dict | BEVGrid): the BEV grid of the height maps.
        close_range (float): close/far split in metres on the cell's forward centre.
            Defaults to 40, the split of the OpenLane protocol.
        thresholds (Sequence[float]): accuracy thresholds in metres.
        range_bins (Sequence[float], optional): forward-range bin edges in metres, strictly
            increasing, e.g. ``(3, 20, 40, 60, 80, 103)``; a cell belongs to a bin by its
            forward centre. None (the default) reports no bins.
        collect_device (str): ``'cpu'`` or ``'gpu'``.
        prefix (str, optional): metric-name prefix; defaults to ``'height_map'``.
    """

    default_prefix = 'height_map'

    def __init__(self,
                 bev_grid: Union[dict, BEVGrid],
                 close_range: float = 40.0,
                 thresholds: Sequence[float] = HEIGHT_ACCURACY_THRESHOLDS,
                 range_bins: Optional[Sequence[float]] = None,
                 collect_device: str = 'cpu',
                 prefix: Optional[str] = None) -> None:
        super().__init__(collect_device=collect_device, prefix=prefix)
        self.bev_grid = BEVGrid.from_cfg(bev_grid)
        self.thresholds = tuple(float(t) for t in thresholds)
        close_rows = self.bev_grid.row_centers() <= close_range
        close = np.repeat(close_rows[:, None], self.bev_grid.num_cols, axis=1)
        self.regions = OrderedDict(close=close, far=~close)
        self.range_regions = None
        if range_bins is not None:
            try:
                self.range_regions = range_bin_regions(self.bev_grid.row_centers(),
                                                       self.bev_grid.num_cols, range_bins)
            except ValueError as err:
                raise ValueError(f'HeightMapMetric: {err}') from None

    def process(self, data_batch, data_samples: Sequence) -> None:
        """Accumulate the error sums of every sample.

        Args:
            data_batch: the batch (unused).
            data_samples (Sequence[dict]): with ``pred_height_map.height`` (1, H, W) and
                ``gt_height_map.height`` / ``gt_height_map.mask`` (1, H, W).
        """
        for sample in data_samples:
            sample = as_sample_dict(sample)
            name = sample_name(sample)
            pred = sample_field(sample, 'pred_height_map', name)
            gt = sample_field(sample, 'gt_height_map', name)
            for field, container, key in (('pred_height_map', pred, 'height'),
                                          ('gt_height_map', gt, 'height'), ('gt_height_map', gt,
                                                                            'mask')):
                if key not in container:
                    raise ValueError(f'{name}: {field} has no "{key}"')
            pred_height = to_numpy(pred['height'])
            if pred_height.shape[-2:] != self.bev_grid.shape:
                raise ValueError(f'{name}: height map shape {pred_height.shape} does not match '
                                 f'the BEV grid {self.bev_grid.shape}')
            gt_height, gt_mask = to_numpy(gt['height']), to_numpy(gt['mask'])
            try:
                sums = height_map_error_sums(pred_height, gt_height, gt_mask, self.regions,
                                             self.thresholds)
                if self.range_regions is not None:
                    sums = dict(sums, **height_map_moment_sums(pred_height, gt_height, gt_mask,
                                                               self.range_regions))
            except ValueError as err:
                raise ValueError(f'{name}: {err}') from None
            self.results.append(dict(key=name, sums=sums, skipped=skipped_frame_names(sample)))

    def compute_metrics(self, results: list) -> Dict[str, float]:
        """Pool the sums of unique frames.

        Returns:
            dict[str, float]: ``MAE``, ``RMSE``, ``acc_<t>``, ``cells`` and the same under
            ``close/`` and ``far/``; with ``range_bins`` per bin ``range_<a>-<b>/`` ``MAE``,
            ``RMSE``, ``cells``, ``flat_MAE``, ``bias``, ``slope``, ``intercept``, ``corr``;
            ``skipped_frames`` (frames skipped as invalid data)
            when the dataset skips.
        """
        unseen = count_unseen_frames('HeightMapMetric', self.dataset_meta,
                                     (name for item in results for name in item['skipped']))
        unique: Dict[str, Mapping] = OrderedDict()
        for item in results:
            unique.setdefault(item['key'], item['sums'])
        if len(unique) < len(results):
            print_log(f'HeightMapMetric: dropped {len(results) - len(unique)} repeated frames',
                      logger='current')
        metrics = {}
        for region in ('all', ) + tuple(self.regions):
            total = np.zeros(3 + len(self.thresholds))
            for sums in unique.values():
                total += sums[region]
            prefix = '' if region == 'all' else f'{region}/'
            metrics.update({
                prefix + key: value
                for key, value in summarize_height_map_sums(total, self.thresholds).items()
            })
        for region in self.range_regions or ():
            total = np.zeros(len(HEIGHT_MOMENT_FIELDS))
            for sums in unique.values():
                total += sums[region]
            metrics.update({
                f'{region}/{key}': value
                for key, value in summarize_height_map_moments(total).items()
            })
        if unseen is not None:
            metrics['skipped_frames'] = unseen
        return metrics
