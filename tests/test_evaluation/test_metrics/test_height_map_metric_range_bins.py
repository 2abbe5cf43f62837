# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""HeightMapMetric(range_bins=...): per-range errors and the line pred ~ slope * gt +
intercept by hand, pooling over frames, deduplication, and the default output unchanged."""
import numpy as np
import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.registry import METRICS

# Rows centred 3.5, 2.5, 1.5, 0.5 m ahead (row 0 farthest), two columns.
GRID = dict(forward_range=(0.0, 4.0), lateral_range=(-1.0, 1.0), resolution=1.0)
DEFAULT_KEYS = [
    f'height_map/{region}{key}' for region in ('', 'close/', 'far/')
    for key in ('MAE', 'RMSE', 'acc_0.05', 'acc_0.1', 'acc_0.2', 'cells')
]
RANGE_KEYS = ('MAE', 'RMSE', 'cells', 'flat_MAE', 'bias', 'slope', 'intercept', 'corr')


def sample(name, pred, gt, mask):
    return dict(file_path=name,
                pred_height_map=dict(height=torch.tensor(pred, dtype=torch.float32)[None]),
                gt_height_map=dict(height=torch.tensor(gt, dtype=torch.float32)[None],
                                   mask=torch.tensor(mask, dtype=torch.float32)[None]))


def evaluate(samples, **kwargs):
    metric = METRICS.build(dict(type='HeightMapMetric', bev_grid=GRID, **kwargs))
    metric.process({}, samples)
    return metric.evaluate(len(samples))


def test_per_range_line_bias_and_flat_mae_by_hand():
    # [0, 2) holds rows 2-3: gt -1, 0, 1, 2 -> pred 0, 0, 1, 1;
    # [2, 4] holds rows 0-1: gt 0, 1, 2, 3 -> pred 0.5, 1, 1.5, 2 = 0.5 gt + 0.5.
    gt = np.array([[2.0, 3.0], [0.0, 1.0], [1.0, 2.0], [-1.0, 0.0]])
    pred = np.array([[1.5, 2.0], [0.5, 1.0], [1.0, 1.0], [0.0, 0.0]])
    metrics = evaluate([sample('a.jpg', pred, gt, np.ones((4, 2)))], range_bins=(0, 2, 4))
    near = {key: metrics[f'height_map/range_0-2/{key}'] for key in RANGE_KEYS}
    assert near['cells'] == 4
    assert near['slope'] == pytest.approx(0.4)  # cov 0.5 / var(gt) 1.25
    assert near['intercept'] == pytest.approx(0.3)  # 0.5 - 0.4 * 0.5
    assert near['corr'] == pytest.approx(0.5 / np.sqrt(1.25 * 0.25))
    assert near['bias'] == pytest.approx(0.0) and near['flat_MAE'] == pytest.approx(1.0)
    assert near['MAE'] == pytest.approx(0.5) and near['RMSE'] == pytest.approx(np.sqrt(0.5))
    far = {key: metrics[f'height_map/range_2-4/{key}'] for key in RANGE_KEYS}
    assert (far['slope'], far['intercept'], far['corr']) == pytest.approx((0.5, 0.5, 1.0))
    assert far['bias'] == pytest.approx(-0.25) and far['flat_MAE'] == pytest.approx(1.5)
    assert far['MAE'] == pytest.approx(0.5)
    assert far['RMSE'] == pytest.approx(np.sqrt(1.5 / 4))
    # the bins' cells and errors are those of the whole map
    assert metrics['height_map/cells'] == 8
    assert metrics['height_map/MAE'] == pytest.approx(0.5)


def test_masked_cells_do_not_count():
    gt = np.array([[2.0, 3.0], [0.0, 1.0], [1.0, 2.0], [-1.0, 0.0]])
    pred = np.array([[1.5, 2.0], [0.5, 9.0], [1.0, 1.0], [0.0, 0.0]])
    mask = np.ones((4, 2))
    mask[1, 1] = 0
    metrics = evaluate([sample('a.jpg', pred, gt, mask)], range_bins=(0, 2, 4))
    assert metrics['height_map/range_2-4/cells'] == 3
    # gt 0, 2, 3 -> pred 0.5, 1.5, 2: still exactly 0.5 gt + 0.5
    assert metrics['height_map/range_2-4/slope'] == pytest.approx(0.5)
    assert metrics['height_map/range_2-4/MAE'] == pytest.approx(2.0 / 3)


def test_two_frames_pool_like_one_frame_of_their_cells():
    rng = np.random.default_rng(0)
    frames = [(rng.normal(size=(4, 2)), rng.normal(size=(4, 2)), rng.random((4, 2)))
              for _ in range(2)]
    samples = [sample(f'{i}.jpg', p, g, m) for i, (p, g, m) in enumerate(frames)]
    pooled = evaluate(samples + samples[:1], range_bins=(0, 2, 4))  # a repeat is dropped
    rows = np.array([3.5, 2.5, 1.5, 0.5])[:, None].repeat(2, axis=1)
    for name, inside in (('range_0-2', rows < 2), ('range_2-4', rows >= 2)):
        # float32 like the tensors the metric sees
        g = np.concatenate([np.float32(g)[(m > 0.5) & inside] for _, g, m in frames])
        p = np.concatenate([np.float32(p)[(m > 0.5) & inside] for p, _, m in frames])
        g, p = g.astype(np.float64), p.astype(np.float64)
        slope, intercept = np.polyfit(g, p, 1)
        assert pooled[f'height_map/{name}/cells'] == g.size >= 3
        assert pooled[f'height_map/{name}/slope'] == pytest.approx(slope)
        assert pooled[f'height_map/{name}/intercept'] == pytest.approx(intercept)
        assert pooled[f'height_map/{name}/corr'] == pytest.approx(np.corrcoef(g, p)[0, 1])
        assert pooled[f'height_map/{name}/bias'] == pytest.approx(np.mean(p - g))
        assert pooled[f'height_map/{name}/RMSE'] == pytest.approx(np.sqrt(np.mean((p - g)**2)))
        assert pooled[f'height_map/{name}/flat_MAE'] == pytest.approx(np.abs(g).mean())


def test_default_output_is_unchanged():
    rng = np.random.default_rng(1)
    samples = [sample('a.jpg', rng.normal(size=(4, 2)), rng.normal(size=(4, 2)),
                      rng.random((4, 2)))]
    plain = evaluate(samples)
    assert list(plain) == DEFAULT_KEYS
    binned = evaluate(samples, range_bins=(0, 1, 4))
    assert list(binned)[:len(DEFAULT_KEYS)] == DEFAULT_KEYS
    assert {key: binned[key] for key in DEFAULT_KEYS} == plain
    assert list(binned)[len(DEFAULT_KEYS):] == [
        f'height_map/range_{stem}/{key}' for stem in ('0-1', '1-4') for key in RANGE_KEYS]


def test_bins_outside_the_grid_are_refused():
    with pytest.raises(ValueError, match=r'HeightMapMetric: range bin \[4, 10\] holds no row'):
        METRICS.build(dict(type='HeightMapMetric', bev_grid=GRID, range_bins=(0, 4, 10)))
    with pytest.raises(ValueError, match='strictly increasing'):
        METRICS.build(dict(type='HeightMapMetric', bev_grid=GRID, range_bins=(3, 1)))
