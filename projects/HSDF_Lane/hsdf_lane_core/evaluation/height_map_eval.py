# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Dense height-map errors (``docs/evaluation.md``, "Height maps"), pooled over all valid cells.

The counted cells are those whose GT mask is > 0.5. The errors of all such cells of all
frames form one pool: MAE = mean |e|, RMSE = sqrt(mean e^2), Acc@t = fraction with |e| < t.
Per frame we only keep the sums that make the pool exact to merge (count, sum |e|, sum e^2,
hits per threshold); frames without valid cells add nothing, and with no valid cell at all
every metric is 0.
"""
from typing import Dict, Mapping, Optional, Sequence

import numpy as np

HEIGHT_ACCURACY_THRESHOLDS = (0.05, 0.1, 0.2)


def height_map_error_sums(
        pred_height: np.ndarray,
        gt_height: np.ndarray,
        gt_mask: np.ndarray,
        regions: Optional[Mapping[str, np.ndarray]] = None,
        thresholds: Sequence[float] = HEIGHT_ACCURACY_THRESHOLDS) -> Dict[str, np.ndarray]:
    """Error sums of one frame over its valid cells, for the whole map and sub-regions.

    Args:
        pred_height (np.ndarray): (H, W) or (1, H, W) predicted height in metres.
        gt_height (np.ndarray): GT height, same shape.
        gt_mask (np.ndarray): GT validity, same shape; a cell counts where it is > 0.5.
        regions (Mapping[str, np.ndarray], optional): extra (H, W) boolean masks (e.g.
            ``close`` / ``far``); the region ``'all'`` is always included.
        thresholds (Sequence[float]): accuracy thresholds in metres.

    Returns:
        dict[str, np.ndarray]: per region a float64 vector
        ``[count, sum |e|, sum e^2, hits(t_0), hits(t_1), ...]``.

    Raises:
        ValueError: if the shapes differ or a valid cell is not finite.
    """
    pred = np.asarray(pred_height, dtype=np.float64)
    gt = np.asarray(gt_height, dtype=np.float64)
    mask = np.asarray(gt_mask)
    if not (pred.shape == gt.shape == mask.shape):
        raise ValueError(f'height maps must share one shape, got pred {pred.shape}, gt '
                         f'{gt.shape}, mask {mask.shape}')
    pred, gt, mask = pred.reshape(pred.shape[-2:]), gt.reshape(gt.shape[-2:]), \
        mask.reshape(mask.shape[-2:])
    valid = mask > 0.5
    error = pred[valid] - gt[valid]
    if not np.isfinite(error).all():
        raise ValueError('height maps have NaN/inf values in valid GT cells')
    masks = {'all': None}
    masks.update(regions or {})
    sums = {}
    for name, region in masks.items():
        if region is None:
            region_error = error
        else:
            region = np.asarray(region, dtype=bool)
            if region.shape != valid.shape:
                raise ValueError(f'region {name!r} has shape {region.shape}, expected '
                                 f'{valid.shape}')
            region_error = error[region[valid]]
        absolute = np.abs(region_error)
        sums[name] = np.array(
            [absolute.size, absolute.sum(),
             np.square(region_error).sum()] + [np.count_nonzero(absolute < t) for t in thresholds],
            dtype=np.float64)
    return sums


def summarize_height_map_sums(
        sums: np.ndarray,
        thresholds: Sequence[float] = HEIGHT_ACCURACY_THRESHOLDS) -> Dict[str, float]:
    """Metrics of pooled sums from :func:`height_map_error_sums` (added over frames).

    Args:
        sums (np.ndarray): ``[count, sum |e|, sum e^2, hits...]`` of one region.
        thresholds (Sequence[float]): the thresholds the hits were counted with.

    Returns:
        dict[str, float]: ``MAE``, ``RMSE`` (metres), ``acc_<t>`` (fractions), ``cells``.
    """
    count = sums[0]
    metrics = dict(MAE=0.0, RMSE=0.0)
    if count > 0:
        metrics = dict(MAE=float(sums[1] / count), RMSE=float(np.sqrt(sums[2] / count)))
    for idx, threshold in enumerate(thresholds):
        metrics[f'acc_{threshold:g}'] = float(sums[3 + idx] / count) if count > 0 else 0.0
    metrics['cells'] = int(count)
    return metrics
