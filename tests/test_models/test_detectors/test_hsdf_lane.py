# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import math

import numpy as np
import pytest
import torch
from mmengine.registry import init_default_scope
from torch import nn

from projects.HSDF_Lane.hsdf_lane.registry import MODELS
from projects.HSDF_Lane.hsdf_lane.testing import (create_lane_inputs, get_model_cfg,
                                                  tiny_model_cfg)

init_default_scope('mmdet3d')


def _counts(model):
    total = sum(p.numel() for p in model.parameters())
    aux = sum(p.numel() for p in model.aux_head_2d.parameters())
    embedding = sum(p.numel() for m in model.modules() if isinstance(m, nn.Embedding)
                    for p in m.parameters())
    return total, total - aux, total - embedding


@pytest.mark.parametrize('model_base, expected', [
    ('hsdf-lane_r50.py', (38306482, 37107823, 28349106)),
    ('hsdf-lane_r50-fpn.py', (33743122, 33085135, 31253778)),
])
def test_official_parameter_counts(model_base, expected):
    model = MODELS.build(get_model_cfg(model_base, official=True))
    assert _counts(model) == expected


def test_paper_switches_change_only_lspe_and_tau():
    paper = MODELS.build(get_model_cfg('hsdf-lane_r50.py'))
    official = MODELS.build(get_model_cfg('hsdf-lane_r50.py', official=True))
    # learnable tau0 (+1); LSPE height encoding: Linear(39 -> 1024) instead of the tables
    lspe_paper = (3 + 6 * 6 + 1) * 1024 + 1024
    assert _counts(paper)[0] == _counts(official)[0] + 1 - 128000 + lspe_paper


@pytest.fixture(scope='module', params=[False, True], ids=['paper', 'official'])
def tiny(request):
    torch.manual_seed(0)
    cfg = tiny_model_cfg(official=request.param)
    model = MODELS.build(cfg)
    model.init_weights()
    images, samples = create_lane_inputs(cfg.bev_grid, cfg.input_size, batch_size=2,
                                         image_target_size=cfg.aux_head_2d.output_size)
    return model, images, samples


def test_loss_mode_finite_and_gradients_reach_every_parameter(tiny):
    model, images, samples = tiny
    model.train()
    losses = model(images, samples, mode='loss')
    expected = {'loss_bev_seg', 'loss_bev_embedding', 'loss_bev_offset', 'loss_hsdf_render',
                'loss_hsdf_field', 'loss_hsdf_eikonal', 'loss_heatmap', 'loss_2d_seg',
                'loss_2d_embedding'}
    assert expected <= set(losses)
    for name, value in losses.items():
        assert torch.isfinite(value).all(), name
    model.zero_grad()
    sum(losses.values()).backward()
    missing = [name for name, p in model.named_parameters()
               if p.requires_grad and p.grad is None]
    assert missing == []
    non_finite = [name for name, p in model.named_parameters()
                  if p.grad is not None and not torch.isfinite(p.grad).all()]
    assert non_finite == []
    # the field, the heatmap head, the lane head and the backbone are really trained
    for name in ('view_transform.field.layer2.4.weight', 'heatmap_head.heatmap_conv.weight',
                 'lane_head.branches.branches.offset.2.weight', 'backbone.conv1.weight'):
        grad = dict(model.named_parameters())[name].grad
        assert grad.abs().sum() > 0, name


def test_predict_and_tensor_modes(tiny, monkeypatch):
    model, images, samples = tiny
    model.eval()
    # Every cell above the threshold, so the untrained model's maps still give lanes to check.
    monkeypatch.setattr(model.post_processor, 'seg_threshold', -1e9)
    with torch.no_grad():
        raw = model(images, samples, mode='tensor')
        results = model(images, [s.clone() for s in samples], mode='predict')
    rows, cols = model.view_transform.grid.shape
    assert raw['seg'].shape == (2, 1, rows, cols)
    assert raw['embedding'].shape == (2, 2, rows, cols)
    assert raw['height'].shape == (2, 1, rows, cols)
    assert 'seg_2d' not in raw  # the 2D head only runs for losses
    for sample in results:
        assert sample.pred_height_map.height.shape == (1, rows, cols)
        lanes = sample.pred_lanes_3d
        assert len(lanes.points) == len(lanes.scores) == len(lanes.labels)
        for points in lanes.points:
            assert points.shape[1] == 3 and np.all(np.diff(points[:, 1]) > 0)
    assert sum(len(sample.pred_lanes_3d.points) for sample in results) > 0


def test_predict_lifts_lanes_into_the_ground_frame(tiny):
    """With the seg/embedding/offset of a known lane, predict returns it on the height map."""
    model, images, samples = tiny
    model.eval()
    grid = model.view_transform.grid
    rows, cols = grid.shape
    seg = torch.full((2, 1, rows, cols), -10.0)
    seg[:, :, :, 8] = 10.0  # column 8: x in [0, 0.5) m
    outputs = dict(seg=seg, embedding=torch.zeros(2, 2, rows, cols),
                   offset=torch.zeros(2, 1, rows, cols),
                   height=torch.full((2, 1, rows, cols), 0.3))
    lanes = model.post_processor(outputs)
    points = lanes[0].points[0]
    np.testing.assert_allclose(points[:, 0], 0.25, atol=1e-6)  # sigmoid(0) = 0.5 of a cell
    np.testing.assert_allclose(points[:, 2], 0.3, atol=1e-6)
    expected_y = np.sort(grid.row_centers())
    if model.post_processor.row_coordinate == 'top_edge':
        expected_y = expected_y + grid.resolution / 2
    np.testing.assert_allclose(points[:, 1], expected_y, atol=1e-6)


def test_bad_inputs_raise(tiny):
    model, images, samples = tiny
    with pytest.raises(ValueError, match='inputs must be'):
        model(images[:, :, :50], samples, mode='tensor')
    broken = [s.clone() for s in samples]
    broken[0].set_metainfo(dict(intrinsic=np.full((3, 3), np.nan)))
    with pytest.raises(ValueError, match='intrinsic contains NaN'):
        model(images, broken, mode='tensor')
    with pytest.raises(ValueError, match='mode'):
        model(images, samples, mode='train')


def test_full_paper_size_forward_one_image():
    torch.manual_seed(0)
    cfg = get_model_cfg('hsdf-lane_r50.py')
    model = MODELS.build(cfg).eval()
    images, samples = create_lane_inputs(cfg.bev_grid, cfg.input_size, batch_size=1)
    with torch.no_grad():
        results = model(images, samples, mode='predict')
    height = results[0].pred_height_map.height
    assert height.shape == (1, 200, 48) and torch.isfinite(height).all()
    assert math.isfinite(float(results[0].pred_lanes_3d.scores.sum()))


def _tiny_loss_and_outputs(cfg, with_outputs=True):
    """Losses, one backward and (``with_outputs``) the tensor and predict outputs of a tiny
    model: (model, losses, outputs, predicted, parameters without a gradient)."""
    torch.manual_seed(0)
    model = MODELS.build(cfg)
    model.init_weights()
    images, samples = create_lane_inputs(cfg.bev_grid, cfg.input_size, batch_size=2,
                                         image_target_size=cfg.aux_head_2d.output_size)
    model.train()
    losses = model(images, samples, mode='loss')
    sum(losses.values()).backward()
    outputs = predicted = None
    if with_outputs:
        model.eval()
        with torch.no_grad():
            outputs = model(images, samples, mode='tensor')
            predicted = model(images, [s.clone() for s in samples], mode='predict')
    missing = [name for name, p in model.named_parameters() if p.grad is None]
    return model, losses, outputs, predicted, missing


def test_no_lspe_removes_the_heatmap_head_and_its_loss():
    cfg = tiny_model_cfg()
    cfg.heatmap_head = None
    cfg.lspe.semantic_encoding = 'none'
    model, losses, outputs, predicted, missing = _tiny_loss_and_outputs(cfg)
    assert model.heatmap_head is None and 'loss_heatmap' not in losses
    assert 'heatmap' not in outputs and {'loss_bev_seg', 'loss_hsdf_render'} <= set(losses)
    assert len(predicted) == 2
    # with the learned BEV queries nothing reads F_hsdf without the heatmap head: only its
    # refinement block gets no gradient (the no-LSPE configs set find_unused_parameters)
    assert missing and all(name.startswith('view_transform.renderer.feature_smooth.')
                           for name in missing)
    cfg.transformer.query_content = 'embedding+hsdf'  # F_hsdf in the queries: every parameter
    assert _tiny_loss_and_outputs(cfg, with_outputs=False)[-1] == []
    cfg.lspe.semantic_encoding = 'vector'
    with pytest.raises(ValueError, match="semantic_encoding='none'"):
        MODELS.build(cfg)


@pytest.mark.parametrize('encoding', ['mlp', 'concat'])
def test_lspe_variants_train_end_to_end(encoding):
    cfg = tiny_model_cfg()
    cfg.lspe.semantic_encoding = encoding
    model, losses, _, _, missing = _tiny_loss_and_outputs(cfg, with_outputs=False)
    assert 'loss_heatmap' in losses and missing == []


def test_direct_height_regression_replaces_the_hsdf():
    cfg = tiny_model_cfg()
    view = cfg.view_transform
    cfg.view_transform = dict(type='DirectHeightViewTransform', in_channels=view.in_channels,
                              sampler=view.sampler, loss_render=view.loss_render,
                              compress_channels=8, hidden_channels=32)
    model, losses, outputs, predicted, missing = _tiny_loss_and_outputs(cfg)
    assert type(model.view_transform).__name__ == 'DirectHeightViewTransform'
    assert 'loss_height_regression' in losses
    assert not any(name.startswith('loss_hsdf') for name in losses)
    assert missing == []
    rows, cols = model.view_transform.grid.shape
    assert outputs['height'].shape == (2, 1, rows, cols)
    assert predicted[0].pred_height_map.height.shape == (1, rows, cols)
