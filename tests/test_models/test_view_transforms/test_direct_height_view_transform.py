# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import math

import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.registry import MODELS
from projects.HSDF_Lane.hsdf_lane.testing import create_lane_inputs

# 20 rows (forward 3..13 m) x 8 columns (lateral -2..2 m)
GRID = dict(forward_range=(3., 13.), lateral_range=(-2., 2.), resolution=0.5)
INPUT_SIZE = (96, 128)


def _build(in_channels=8, **kwargs):
    cfg = dict(type='DirectHeightViewTransform',
               in_channels=in_channels,
               sampler=dict(type='DenseVerticalSampler', bev_grid=GRID, input_size=INPUT_SIZE),
               compress_channels=4,
               hidden_channels=16,
               loss_render=dict(type='HSDFRenderLoss', loss_weight=10.0))
    cfg.update(kwargs)
    return MODELS.build(cfg)


def _inputs(batch=2, channels=8):
    torch.manual_seed(0)
    _, samples = create_lane_inputs(GRID, INPUT_SIZE, batch_size=batch, image_target_size=None)
    intrinsic = torch.stack([torch.as_tensor(s.metainfo['intrinsic']).float() for s in samples])
    ground2cam = torch.stack(
        [torch.as_tensor(s.metainfo['ground2cam']).float() for s in samples])
    feat = torch.randn(batch, channels, INPUT_SIZE[0] // 8, INPUT_SIZE[1] // 8)
    return feat, intrinsic, ground2cam, samples


def test_height_is_placed_in_the_sampled_range():
    model = _build()
    feat, intrinsic, ground2cam, _ = _inputs()
    last = model.regressor[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.fill_(0.5)
    out = model(feat, intrinsic, ground2cam)
    assert out['height'].shape == (2, 1, 20, 8)
    # z range of a row at forward distance y is +-y tan(5 deg): H = 0 + 0.5 * y tan(5 deg)
    rows = model.grid.row_centers()
    for row in (0, 7, 19):
        expected = 0.5 * rows[row] * math.tan(math.radians(5.0))
        torch.testing.assert_close(out['height_raw'][:, 0, row],
                                   torch.full((2, 8), expected), rtol=1e-5, atol=1e-6)
    # the residual smoothing is zero-initialised
    torch.testing.assert_close(out['height'], out['height_raw'])


def test_features_are_the_mean_of_the_valid_slots():
    model = _build()
    feat, intrinsic, ground2cam, _ = _inputs()
    out = model(feat, intrinsic, ground2cam)
    sampled = model.sampler(feat, intrinsic, ground2cam)
    mask = sampled['sample_mask']
    for row, col in ((0, 0), (12, 5)):
        valid = mask[:, row, col]
        expected = sampled['volume'][1, :, valid, row, col].mean(dim=1)
        torch.testing.assert_close(out['features'][1, :, row, col], expected)
    assert out['features'].shape == (2, 8, 20, 8)


def test_loss_is_the_height_loss_and_trains_the_regressor():
    model = _build()
    feat, intrinsic, ground2cam, samples = _inputs()
    out = model(feat, intrinsic, ground2cam)
    gt_height = torch.stack([s.gt_height_map.height for s in samples])
    gt_mask = torch.stack([s.gt_height_map.mask for s in samples])
    losses = model.loss(out, gt_height, gt_mask)
    assert set(losses) == {'loss_height_regression'}
    losses['loss_height_regression'].backward()
    assert model.compress[0].weight.grad.abs().sum() > 0
    assert model.regressor[0].weight.grad.abs().sum() > 0
    exact = model.loss(dict(out, height=gt_height), gt_height, gt_mask)
    assert exact['loss_height_regression'].item() == 0.0
    with pytest.raises(ValueError, match='gt_mask must have shape'):
        model.loss(out, gt_height, gt_mask[:, :, :5])
    assert _build(loss_render=None).loss(out, gt_height, gt_mask) == {}


def test_bad_input_raises():
    model = _build()
    feat, intrinsic, ground2cam, _ = _inputs(channels=5)
    with pytest.raises(ValueError, match='img_feat must be'):
        model(feat, intrinsic, ground2cam)
    with pytest.raises(ValueError, match='must be positive'):
        _build(compress_channels=0)
