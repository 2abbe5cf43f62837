# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""HeightMapMetric: pooled errors, close/far split from the BEV grid, dedupe."""
import numpy as np
import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.evaluation import HeightMapMetric
from projects.HSDF_Lane.hsdf_lane.registry import METRICS

GRID = dict(forward_range=(38.0, 42.0), lateral_range=(-1.0, 1.0), resolution=1.0)


def sample(name, pred, gt, mask):
    return dict(file_path=name,
                pred_height_map=dict(height=torch.tensor(pred)[None]),
                gt_height_map=dict(height=torch.tensor(gt)[None], mask=torch.tensor(mask)[None]))


def test_close_far_split_and_pooling():
    # Rows are centred at 41.5, 40.5 (far) and 39.5, 38.5 m (close).
    gt = np.zeros((4, 2))
    mask = np.ones((4, 2))
    pred = np.array([[0.3, 0.3], [0.3, 0.3], [0.04, 0.04], [0.08, 0.08]])
    assert METRICS.get('HeightMapMetric') is HeightMapMetric
    metric = METRICS.build(dict(type='HeightMapMetric', bev_grid=GRID))
    metric.process({}, [sample('a.jpg', pred, gt, mask), sample('a.jpg', pred, gt, mask)])
    metric.process({}, [sample('b.jpg', pred, gt, np.zeros((4, 2)))])
    metrics = metric.evaluate(3)
    assert metrics['height_map/cells'] == 8
    assert metrics['height_map/MAE'] == pytest.approx((4 * 0.3 + 2 * 0.04 + 2 * 0.08) / 8)
    assert metrics['height_map/close/MAE'] == pytest.approx(0.06)
    assert metrics['height_map/close/RMSE'] == pytest.approx(np.sqrt((0.04**2 + 0.08**2) / 2))
    assert metrics['height_map/close/acc_0.05'] == 0.5
    assert metrics['height_map/far/acc_0.2'] == 0.0 and metrics['height_map/far/cells'] == 4


def test_grid_shape_is_checked():
    metric = METRICS.build(dict(type='HeightMapMetric', bev_grid=GRID))
    with pytest.raises(ValueError, match='does not match the BEV grid'):
        metric.process({}, [sample('a.jpg', np.zeros((3, 2)), np.zeros((3, 2)), np.ones((3, 2)))])
