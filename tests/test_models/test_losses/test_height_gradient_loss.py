# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import pytest
import torch
from mmengine.registry import init_default_scope

from projects.HSDF_Lane.hsdf_lane.models.losses import HeightGradientLoss
from projects.HSDF_Lane.hsdf_lane.registry import MODELS
from projects.HSDF_Lane.hsdf_lane.testing import create_lane_inputs, tiny_model_cfg

init_default_scope('mmdet3d')


def _map(rows):
    return torch.tensor(rows, dtype=torch.float32)[None, None]


def test_row_of_three_cells_by_hand_and_masking():
    height, gt = _map([[0.0, 1.0, 3.0]]), torch.zeros(1, 1, 1, 3)
    loss = HeightGradientLoss(beta=0.01, loss_weight=2.0)
    # differences 1 and 2 against 0: SmoothL1 = |d| - beta / 2 -> (0.995 + 1.995) / 2 pairs
    assert loss(height, gt, torch.ones(1, 1, 1, 3)).item() == pytest.approx(2 * 1.495)
    # the last cell masked: only the first pair is left
    assert loss(height, gt, _map([[1.0, 1.0, 0.0]])).item() == pytest.approx(2 * 0.995)
    # no valid pair: zero, not NaN
    assert loss(height, gt, _map([[1.0, 0.0, 1.0]])).item() == 0.0


def test_both_axes_and_the_quadratic_zone():
    gt = _map([[0.0, 0.1], [0.0, 0.1]])
    mask = torch.ones(1, 1, 2, 2)
    # rows rise by 0.2 where the GT is level: 2 pairs of error 0.2 (0.195 each); the column
    # differences match the GT (2 pairs of 0): 0.39 / 4 pairs
    assert HeightGradientLoss()(_map([[0.0, 0.1], [0.2, 0.3]]), gt, mask).item() == \
        pytest.approx(0.0975)
    # one cell 0.004 too high: one row pair and one column pair off by 0.004, below beta 0.01,
    # so quadratic: 2 * 0.5 * 0.004^2 / 0.01 over 4 pairs
    slightly = _map([[0.0, 0.104], [0.0, 0.1]])
    assert HeightGradientLoss()(slightly, gt, mask).item() == \
        pytest.approx(2 * 0.5 * 0.004**2 / 0.01 / 4, rel=1e-3)


def test_an_offset_costs_nothing_and_bad_beta_is_refused():
    gt = torch.randn(2, 1, 4, 5)
    mask = torch.rand(2, 1, 4, 5) > 0.3
    assert HeightGradientLoss()(gt + 5.0, gt, mask).item() == pytest.approx(0.0, abs=1e-6)
    assert HeightGradientLoss()(gt * 0.25, gt, mask).item() > 0
    with pytest.raises(ValueError, match='beta'):
        HeightGradientLoss(beta=0.0)


def test_view_transform_reports_it_only_when_configured():
    torch.manual_seed(0)
    cfg = tiny_model_cfg()
    images, samples = create_lane_inputs(cfg.bev_grid, cfg.input_size, batch_size=1,
                                         image_target_size=cfg.aux_head_2d.output_size)
    plain = MODELS.build(cfg)
    assert 'loss_height_gradient' not in plain(images, samples, mode='loss')
    cfg.view_transform.loss_height_gradient = dict(type='HeightGradientLoss', loss_weight=3.0)
    torch.manual_seed(0)
    model = MODELS.build(cfg)
    losses = model(images, samples, mode='loss')
    assert losses['loss_height_gradient'].item() > 0
    model.zero_grad()
    losses['loss_height_gradient'].backward()
    assert model.view_transform.field.layer2[4].weight.grad.abs().sum() > 0
