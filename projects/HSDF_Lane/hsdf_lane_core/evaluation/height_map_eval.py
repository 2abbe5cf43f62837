# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Dense height-map errors (``docs/evaluation.md``, "Height maps"), pooled over all valid cells.

The counted cells are those whose GT mask is > 0.5. The errors of all such cells of all
frames form one pool: MAE = mean |e|, RMSE = sqrt(mean e^2), Acc@t = fraction with |e| < t.
Per frame we only keep the sums that make the pool exact to merge (count, sum |e|, sum e^2,
hits per threshold); frames without valid cells add nothing, and with no valid cell at all
every metric is 0.

Optionally the cells are also split into forward-range bins (``docs/evaluation.md``, "Height
errors by forward range"): per bin, moment sums (count, sum gt, sum pred, sum gt^2, sum pred^2,
sum gt*pred, sum |e|, sum e^2, sum |gt|) from which the pooled MAE, RMSE, flat-ground MAE, bias
and the least-squares line pred ~ slope * gt + intercept with Pearson's correlation follow.
"""
from collections import OrderedDict
from typing import Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

HEIGHT_ACCURACY_THRESHOLDS = (0.05, 0.1, 0.2)
#: The entries of a moment-sum vector of :func:`height_map_moment_sums`, in order.
HEIGHT_MOMENT_FIELDS = ('cells', 'sum_gt', 'sum_pred', 'sum_gt2', 'sum_pred2', 'sum_gt_pred',
                        'sum_abs_error', 'sum_sq_error', 'sum_abs_gt')
#: A variance at most this fraction of the mean square counts as 0 (rounding of the sums).
_VARIANCE_RTOL = 1e-12


def _valid_cells(pred_height: np.ndarray, gt_height: np.ndarray,
                 gt_mask: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (H, W) validity mask and the float64 pred / GT heights of the valid cells.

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
    pred, gt = pred[valid], gt[valid]
    if not (np.isfinite(pred).all() and np.isfinite(gt).all()):
        raise ValueError('height maps have NaN/inf values in valid GT cells')
    return valid, pred, gt


def _region_of_valid(name: str, region: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """The region mask restricted to the valid cells, as a vector over them."""
    region = np.asarray(region, dtype=bool)
    if region.shape != valid.shape:
        raise ValueError(f'region {name!r} has shape {region.shape}, expected {valid.shape}')
    return region[valid]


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
    valid, pred, gt = _valid_cells(pred_height, gt_height, gt_mask)
    error = pred - gt
    masks = {'all': None}
    masks.update(regions or {})
    sums = {}
    for name, region in masks.items():
        region_error = error if region is None else error[_region_of_valid(name, region, valid)]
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


def check_range_bins(range_bins: Sequence[float]) -> Tuple[float, ...]:
    """Validate forward-range bin edges (metres): at least two, finite, strictly increasing.

    Args:
        range_bins (Sequence[float]): edges ``e_0 < e_1 < ... < e_K`` of the bins
            ``[e_0, e_1), ..., [e_{K-1}, e_K]`` (the last bin closed).

    Returns:
        tuple[float, ...]: the edges as floats.

    Raises:
        ValueError: naming the problem and the edges.
    """
    try:
        edges = tuple(float(edge) for edge in range_bins)
    except (TypeError, ValueError):
        raise ValueError(f'range_bins must be a sequence of numbers, got {range_bins!r}') \
            from None
    if len(edges) < 2:
        raise ValueError(f'range_bins needs at least two edges, got {list(edges)}')
    if not all(np.isfinite(edges)):
        raise ValueError(f'range_bins must be finite, got {list(edges)}')
    if any(b <= a for a, b in zip(edges[:-1], edges[1:])):
        raise ValueError(f'range_bins must be strictly increasing, got {list(edges)}')
    names = [range_bin_name(a, b) for a, b in zip(edges[:-1], edges[1:])]
    if len(set(names)) < len(names):
        raise ValueError(f'range_bins {list(edges)} give repeated names {names}')
    return edges


def range_bin_name(start: float, end: float) -> str:
    """The metric-name stem of the bin ``[start, end)``, e.g. ``range_3-20``."""
    return f'range_{start:g}-{end:g}'


def range_bin_regions(row_centers: np.ndarray, num_cols: int,
                      range_bins: Sequence[float]) -> 'OrderedDict[str, np.ndarray]':
    """(H, W) cell masks of the forward-range bins, by the forward centre of each row.

    A row whose centre ``y`` satisfies ``e_k <= y < e_{k+1}`` belongs to bin k, the last bin
    also takes ``y == e_K``; rows outside ``[e_0, e_K]`` belong to none.

    Args:
        row_centers (np.ndarray): (H,) forward distance of each grid row's centre (metres).
        num_cols (int): W, the number of grid columns.
        range_bins (Sequence[float]): the bin edges (see :func:`check_range_bins`).

    Returns:
        OrderedDict[str, np.ndarray]: ``range_<a>-<b>`` -> (H, W) bool mask, in bin order.

    Raises:
        ValueError: if the edges are invalid or a bin holds no row centre.
    """
    edges = check_range_bins(range_bins)
    centers = np.asarray(row_centers, dtype=np.float64).reshape(-1)
    regions = OrderedDict()
    for index, (start, end) in enumerate(zip(edges[:-1], edges[1:])):
        last = index == len(edges) - 2
        rows = (centers >= start) & ((centers <= end) if last else (centers < end))
        if not rows.any():
            raise ValueError(f'range bin [{start:g}, {end:g}{"]" if last else ")"} holds no row '
                             f'centre of the BEV grid (rows centred {centers.min():g} to '
                             f'{centers.max():g} m)')
        regions[range_bin_name(start, end)] = np.repeat(rows[:, None], num_cols, axis=1)
    return regions


def height_map_moment_sums(pred_height: np.ndarray, gt_height: np.ndarray, gt_mask: np.ndarray,
                           regions: Mapping[str, np.ndarray]) -> Dict[str, np.ndarray]:
    """Moment sums of one frame's valid cells in each region (e.g. the forward-range bins).

    Args:
        pred_height (np.ndarray): (H, W) or (1, H, W) predicted height in metres.
        gt_height (np.ndarray): GT height, same shape.
        gt_mask (np.ndarray): GT validity, same shape; a cell counts where it is > 0.5.
        regions (Mapping[str, np.ndarray]): (H, W) boolean masks, e.g. from
            :func:`range_bin_regions`.

    Returns:
        dict[str, np.ndarray]: per region a float64 vector of :data:`HEIGHT_MOMENT_FIELDS`:
        ``[n, sum g, sum p, sum g^2, sum p^2, sum g p, sum |p - g|, sum (p - g)^2, sum |g|]``.
        Sums of frames add up to the sums of their pooled cells.

    Raises:
        ValueError: if the shapes differ or a valid cell is not finite.
    """
    valid, pred, gt = _valid_cells(pred_height, gt_height, gt_mask)
    sums = {}
    for name, region in regions.items():
        inside = _region_of_valid(name, region, valid)
        g, p = gt[inside], pred[inside]
        error = p - g
        sums[name] = np.array([
            g.size, g.sum(), p.sum(), np.dot(g, g), np.dot(p, p), np.dot(g, p),
            np.abs(error).sum(), np.dot(error, error), np.abs(g).sum()
        ], dtype=np.float64)
    return sums


def summarize_height_map_moments(sums: np.ndarray) -> Dict[str, float]:
    """Metrics of pooled moment sums from :func:`height_map_moment_sums` (added over frames).

    With n cells, errors e = pred - gt and means over the cells:
    ``MAE`` = mean |e|, ``RMSE`` = sqrt(mean e^2), ``flat_MAE`` = mean |gt| (the MAE of
    predicting height 0), ``bias`` = mean e, ``slope`` = cov(gt, pred) / var(gt),
    ``intercept`` = mean pred - slope * mean gt (the least-squares line pred ~ slope * gt +
    intercept) and ``corr`` = cov(gt, pred) / sqrt(var(gt) var(pred)) (Pearson). ``slope`` and
    ``intercept`` are NaN when var(gt) is 0, ``corr`` also when var(pred) is 0 (a variance at
    most 1e-12 of the mean square counts as 0). Without cells MAE, RMSE, flat_MAE and bias
    are 0 and the line is NaN.

    Args:
        sums (np.ndarray): (9,) pooled vector of :data:`HEIGHT_MOMENT_FIELDS`.

    Returns:
        dict[str, float]: ``MAE``, ``RMSE``, ``cells``, ``flat_MAE``, ``bias``, ``slope``,
        ``intercept``, ``corr``.

    Raises:
        ValueError: if ``sums`` does not have one entry per field.
    """
    sums = np.asarray(sums, dtype=np.float64)
    if sums.shape != (len(HEIGHT_MOMENT_FIELDS), ):
        raise ValueError(f'moment sums must have shape ({len(HEIGHT_MOMENT_FIELDS)},) '
                         f'{HEIGHT_MOMENT_FIELDS}, got {sums.shape}')
    count, s_g, s_p, s_gg, s_pp, s_gp, s_abs, s_sq, s_abs_g = sums
    nan = float('nan')
    metrics = dict(MAE=0.0, RMSE=0.0, cells=int(count), flat_MAE=0.0, bias=0.0, slope=nan,
                   intercept=nan, corr=nan)
    if count <= 0:
        return metrics
    mean_g, mean_p = s_g / count, s_p / count
    var_g = s_gg / count - mean_g * mean_g
    var_p = s_pp / count - mean_p * mean_p
    cov = s_gp / count - mean_g * mean_p
    metrics.update(MAE=float(s_abs / count), RMSE=float(np.sqrt(max(s_sq, 0.0) / count)),
                   flat_MAE=float(s_abs_g / count), bias=float(mean_p - mean_g))
    if var_g <= _VARIANCE_RTOL * (s_gg / count):
        return metrics
    slope = cov / var_g
    metrics.update(slope=float(slope), intercept=float(mean_p - slope * mean_g))
    if var_p > _VARIANCE_RTOL * (s_pp / count):
        metrics['corr'] = float(np.clip(cov / np.sqrt(var_g * var_p), -1.0, 1.0))
    return metrics
