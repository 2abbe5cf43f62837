# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import math

import pytest
import torch
from torch import nn

from projects.HSDF_Lane.hsdf_lane.models.heads import BEVLaneHead
from projects.HSDF_Lane.hsdf_lane.models.losses import (LaneOffsetLoss, LanePushPullLoss,
                                                        LaneSegLoss)
from projects.HSDF_Lane.hsdf_lane.registry import MODELS


def _num_params(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


@pytest.mark.parametrize('in_channels, expected', [(1024, 1_507_908), (256, 967_236)])
def test_official_parameter_counts(in_channels, expected):
    head = MODELS.build(dict(type='BEVLaneHead', in_channels=in_channels))
    assert _num_params(head) == expected
    assert _num_params(BEVLaneHead(in_channels, upsample_first=False)) == expected


def test_official_initialisation():
    head = BEVLaneHead(256)
    first_conv = head.lift_block.body[0].conv.weight
    # Kaiming normal, fan_out = 64 * 3 * 3
    assert first_conv.std().item() == pytest.approx(math.sqrt(2.0 / (64 * 9)), rel=0.02)
    assert head.lift_block.shortcut.bias.abs().sum().item() == 0.0
    for module in head.modules():
        if isinstance(module, nn.BatchNorm2d):
            assert torch.all(module.weight == 1) and torch.all(module.bias == 0)
    assert head.reduce_block.body[0].conv.bias is None


@pytest.mark.parametrize('upsample_first', [True, False])
def test_output_shapes(upsample_first):
    torch.manual_seed(0)
    head = BEVLaneHead(16, upsample_first=upsample_first).eval()
    outputs = head(torch.randn(2, 16, 10, 6))
    assert {
        k: tuple(v.shape)
        for k, v in outputs.items()
    } == {
        'seg': (2, 1, 10, 6),
        'embedding': (2, 2, 10, 6),
        'offset': (2, 1, 10, 6)
    }
    with pytest.raises(ValueError, match='bev_feat'):
        head(torch.randn(2, 8, 10, 6))


def test_upsample_first_is_not_a_no_op():
    torch.manual_seed(0)
    official = BEVLaneHead(8, upsample_first=True).eval()
    cheap = BEVLaneHead(8, upsample_first=False).eval()
    cheap.load_state_dict(official.state_dict())
    feat = torch.randn(1, 8, 6, 4)
    assert not torch.allclose(official(feat)['seg'], cheap(feat)['seg'])


def _targets(batch, height, width):
    seg = torch.zeros(batch, 1, height, width)
    instance = torch.zeros(batch, 1, height, width, dtype=torch.long)
    seg[:, :, :, 1] = 1
    instance[:, :, :, 1] = 1
    seg[0, :, :, 4] = 1
    instance[0, :, :, 4] = 2
    offset = torch.rand(batch, 1, height, width) * seg
    return dict(seg=seg, instance=instance, offset=offset)


def test_loss_weights_and_gradients():
    torch.manual_seed(0)
    head = BEVLaneHead(16)
    feat = torch.randn(2, 16, 8, 6, requires_grad=True)
    outputs = head(feat)
    targets = _targets(2, 8, 6)
    losses = head.loss(outputs, targets)
    assert set(losses) == {'loss_bev_seg', 'loss_bev_embedding', 'loss_bev_offset'}
    seg = 5.0 * LaneSegLoss(pos_weight=1.0)(outputs['seg'], targets['seg'])
    emb = LanePushPullLoss(pull_margin=1.0, push_margin=10.0)(outputs['embedding'],
                                                              targets['instance'])
    off = 60.0 * LaneOffsetLoss('lane_pixels')(outputs['offset'], targets['offset'],
                                               targets['seg'])
    assert losses['loss_bev_seg'].item() == pytest.approx(seg.item(), rel=1e-6)
    assert losses['loss_bev_embedding'].item() == pytest.approx(emb.item(), rel=1e-6)
    assert losses['loss_bev_offset'].item() == pytest.approx(off.item(), rel=1e-6)
    sum(losses.values()).backward()
    assert torch.isfinite(feat.grad).all() and feat.grad.abs().sum() > 0
    for name, param in head.named_parameters():
        assert param.grad is not None and torch.isfinite(param.grad).all(), name


#: the official loss forms, as configs/_base_/models/hsdf-lane_official-switches.py sets them
OFFICIAL_LOSSES = dict(
    loss_seg=dict(type='LaneSegLoss', pos_weight=10.0, loss_weight=5.0),
    loss_embedding=dict(type='LanePushPullLoss', squared=False, reduction='batch'),
    loss_offset=dict(type='LaneOffsetLoss', normalize='all_pixels', loss_weight=60.0))


def test_default_losses_are_the_papers_by_hand():
    """Zero logits and embeddings on a 4 x 6 map with two 4-cell lanes (8 of 24 cells).

    Every BCE term is log 2 (p = 0.5); the soft IoU is 1 - 0.5 * 8 / (0.5 * 24 + 0.5 * 8) = 0.75;
    the two lane centres coincide, so the push hinge is 10 on both ordered pairs, the pull 0.
    """
    outputs = dict(seg=torch.zeros(1, 1, 4, 6), embedding=torch.zeros(1, 2, 4, 6),
                   offset=torch.zeros(1, 1, 4, 6))
    targets = _targets(1, 4, 6)
    log2 = math.log(2.0)
    paper = BEVLaneHead(8).loss(outputs, targets)
    # eq. S1 plain BCE; eq. S4 averaged over the 8 lane cells; eqs. S5-S7 squared hinge
    assert paper['loss_bev_seg'].item() == pytest.approx(5.0 * (log2 + 0.75), rel=1e-6)
    assert paper['loss_bev_offset'].item() == pytest.approx(60.0 * log2, rel=1e-6)
    assert paper['loss_bev_embedding'].item() == pytest.approx(10.0**2, rel=1e-6)
    official = BEVLaneHead(8, **OFFICIAL_LOSSES).loss(outputs, targets)
    # pos_weight 10 on the 8 lane cells; offset over all 24 cells; unsquared hinge
    assert official['loss_bev_seg'].item() == pytest.approx(
        5.0 * (log2 * (10 * 8 + 16) / 24 + 0.75), rel=1e-6)
    assert official['loss_bev_offset'].item() == pytest.approx(60.0 * log2 * 8 / 24, rel=1e-6)
    assert official['loss_bev_embedding'].item() == pytest.approx(10.0, rel=1e-6)


def test_loss_configs_and_missing_keys():
    head = BEVLaneHead(8,
                       loss_seg=dict(type='LaneSegLoss', pos_weight=1.0, loss_weight=2.0),
                       loss_embedding=dict(type='LanePushPullLoss', squared=True, push_margin=5.0),
                       loss_offset=dict(type='LaneOffsetLoss',
                                        normalize='lane_pixels',
                                        loss_weight=1.0))
    assert head.loss_seg.pos_weight == 1.0 and head.loss_seg.loss_weight == 2.0
    assert head.loss_embedding.squared and head.loss_offset.normalize == 'lane_pixels'
    outputs = head(torch.randn(1, 8, 4, 6))
    with pytest.raises(ValueError, match='instance'):
        head.loss(outputs, dict(seg=torch.zeros(1, 1, 4, 6), offset=torch.zeros(1, 1, 4, 6)))
