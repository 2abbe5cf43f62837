# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import math

import pytest
import torch
from torch import nn

from projects.HSDF_Lane.hsdf_lane.models.heads import ImageLaneAuxHead
from projects.HSDF_Lane.hsdf_lane.models.losses import LanePushPullLoss, LaneSegLoss
from projects.HSDF_Lane.hsdf_lane.registry import MODELS


@pytest.mark.parametrize('in_channels, expected', [(1024, 1_198_659), (256, 657_987)])
def test_official_parameter_counts(in_channels, expected):
    head = MODELS.build(dict(type='ImageLaneAuxHead', in_channels=in_channels))
    assert sum(p.numel() for p in head.parameters()) == expected


def test_blocks_and_output_shapes():
    head = ImageLaneAuxHead(16).eval()
    assert isinstance(head.refine_block.shortcut, nn.Identity)
    assert isinstance(head.reduce_block.shortcut, nn.Conv2d)
    outputs = head(torch.randn(2, 16, 5, 7))
    assert tuple(outputs['seg'].shape) == (2, 1, 144, 256)
    assert tuple(outputs['embedding'].shape) == (2, 2, 144, 256)
    small = ImageLaneAuxHead(16, output_size=(18, 32), embedding_channels=3).eval()
    outputs = small(torch.randn(1, 16, 5, 7))
    assert tuple(outputs['embedding'].shape) == (1, 3, 18, 32)
    with pytest.raises(ValueError, match='feat'):
        small(torch.randn(1, 4, 5, 7))
    with pytest.raises(ValueError, match='output_size'):
        ImageLaneAuxHead(16, output_size=(0, 32))


def test_loss_weights_and_gradients():
    torch.manual_seed(0)
    head = ImageLaneAuxHead(8, output_size=(12, 16))
    feat = torch.randn(2, 8, 3, 4, requires_grad=True)
    outputs = head(feat)
    seg = torch.zeros(2, 1, 12, 16)
    instance = torch.zeros(2, 1, 12, 16, dtype=torch.long)
    seg[:, :, 6:, 3] = 1
    instance[:, :, 6:, 3] = 1
    seg[1, :, 6:, 12] = 1
    instance[1, :, 6:, 12] = 2
    losses = head.loss(outputs, dict(seg=seg, instance=instance))
    assert set(losses) == {'loss_2d_seg', 'loss_2d_embedding'}
    expected_seg = 3.0 * LaneSegLoss(pos_weight=1.0)(outputs['seg'], seg)
    expected_emb = 0.5 * LanePushPullLoss()(outputs['embedding'], instance)
    assert losses['loss_2d_seg'].item() == pytest.approx(expected_seg.item(), rel=1e-6)
    assert losses['loss_2d_embedding'].item() == pytest.approx(expected_emb.item(), rel=1e-6)
    sum(losses.values()).backward()
    assert torch.isfinite(feat.grad).all() and feat.grad.abs().sum() > 0
    with pytest.raises(ValueError, match='seg'):
        head.loss(outputs, dict(instance=instance))


def test_default_losses_are_the_papers_by_hand():
    """Zero logits and embeddings on a 4 x 6 map with two 4-pixel lanes (8 of 24 pixels):
    every BCE term is log 2, the soft IoU 0.75, the push hinge 10 on both ordered pairs."""
    outputs = dict(seg=torch.zeros(1, 1, 4, 6), embedding=torch.zeros(1, 2, 4, 6))
    seg = torch.zeros(1, 1, 4, 6)
    instance = torch.zeros(1, 1, 4, 6, dtype=torch.long)
    seg[..., 1] = seg[..., 4] = 1
    instance[..., 1], instance[..., 4] = 1, 2
    targets = dict(seg=seg, instance=instance)
    log2 = math.log(2.0)
    paper = ImageLaneAuxHead(8, output_size=(4, 6)).loss(outputs, targets)
    assert paper['loss_2d_seg'].item() == pytest.approx(3.0 * (log2 + 0.75), rel=1e-6)
    assert paper['loss_2d_embedding'].item() == pytest.approx(0.5 * 10.0**2, rel=1e-6)
    official = ImageLaneAuxHead(
        8, output_size=(4, 6),
        loss_seg=dict(type='LaneSegLoss', pos_weight=10.0, loss_weight=3.0),
        loss_embedding=dict(type='LanePushPullLoss', squared=False, reduction='batch',
                            loss_weight=0.5)).loss(outputs, targets)
    assert official['loss_2d_seg'].item() == pytest.approx(
        3.0 * (log2 * (10 * 8 + 16) / 24 + 0.75), rel=1e-6)
    assert official['loss_2d_embedding'].item() == pytest.approx(0.5 * 10.0, rel=1e-6)


def _record_shape(seen: dict, name: str):
    """A forward hook storing the output's spatial size (it returns None: output unchanged)."""

    def hook(module, args, output):
        seen[name] = tuple(output.shape[-2:])

    return hook


def test_upsample_scales_set_the_block_resolutions():
    head = ImageLaneAuxHead(8, output_size=(12, 16), upsample_scales=(2.0, 1.0)).eval()
    seen = {}
    head.reduce_block.register_forward_hook(_record_shape(seen, 'reduce'))
    head.refine_block.register_forward_hook(_record_shape(seen, 'refine'))
    outputs = head(torch.randn(1, 8, 6, 8))
    assert seen == {'reduce': (12, 16), 'refine': (12, 16)}
    assert tuple(outputs['seg'].shape) == (1, 1, 12, 16)
    official = ImageLaneAuxHead(8, output_size=(12, 16)).eval()
    seen.clear()
    official.reduce_block.register_forward_hook(_record_shape(seen, 'reduce'))
    official(torch.randn(1, 8, 6, 8))
    assert seen == {'reduce': (24, 32)}
    with pytest.raises(ValueError, match='upsample_scales'):
        ImageLaneAuxHead(8, upsample_scales=(2.0, 0.5))


def test_channels_scale_the_widths():
    head = ImageLaneAuxHead(16, output_size=(12, 16), channels=(8, 24))
    convs = [m for m in head.modules() if isinstance(m, nn.Conv2d)]
    widths = {tuple(conv.weight.shape[:2]) for conv in convs}
    assert {(8, 16), (24, 8), (8, 24), (32, 8), (24, 32), (32, 24)} <= widths
    assert not any(128 in shape or 64 in shape for shape in widths)
    assert tuple(head(torch.randn(1, 16, 6, 8))['seg'].shape) == (1, 1, 12, 16)
    with pytest.raises(ValueError, match='channels'):
        ImageLaneAuxHead(16, channels=(8, ))
