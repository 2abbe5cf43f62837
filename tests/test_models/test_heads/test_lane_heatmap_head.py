# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.models.heads.lane_heatmap_head import LaneHeatmapHead
from projects.HSDF_Lane.hsdf_lane.registry import MODELS


def _num_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


@pytest.mark.parametrize('in_channels, expected', [(1024, 2_360_065), (256, 590_593)])
def test_parameter_count_matches_official(in_channels, expected):
    # The official head's counts: 3x3 conv C -> 256 without bias, BN (256 weights + 256 biases),
    # 1x1 conv 256 -> 1 with bias (257).
    assert _num_params(LaneHeatmapHead(in_channels)) == expected


def test_build_from_registry_and_forward_shape():
    head = MODELS.build(dict(type='LaneHeatmapHead', in_channels=8, feat_channels=16))
    heatmap = head(torch.randn(2, 8, 20, 8))
    assert heatmap.shape == (2, 1, 20, 8)
    assert bool(((heatmap > 0) & (heatmap < 1)).all())


def test_focal_loss_hand_computed():
    head = LaneHeatmapHead(4, feat_channels=4)
    # One positive cell (target 1, p = 0.8) and one negative cell (target 0.5, p = 0.3):
    # positive (1 - 0.8)^2 * -ln 0.8 = 0.0089257, negative (1 - 0.5)^4 * 0.3^2 * -ln 0.7
    # = 0.0020063; loss weight 5, one positive: 5 * 0.0109320 = 0.0546602.
    heatmap = torch.tensor([0.8, 0.3]).view(1, 1, 1, 2)
    target = torch.tensor([1.0, 0.5]).view(1, 1, 1, 2)
    loss = head.loss(heatmap, target)['loss_heatmap']
    assert loss.item() == pytest.approx(0.0546602, rel=1e-5)


def test_focal_loss_normalised_by_number_of_positives():
    head = LaneHeatmapHead(4, feat_channels=4)
    # 5 * (0.2^2 * -ln 0.8 + 0.4^2 * -ln 0.6 + 0.3^2 * -ln 0.7) / 2 positives
    # = 5 * (0.0089257 + 0.0817321 + 0.0321007) / 2 = 0.3068965.
    heatmap = torch.tensor([0.8, 0.6, 0.3]).view(1, 1, 1, 3)
    target = torch.tensor([1.0, 1.0, 0.0]).view(1, 1, 1, 3)
    assert head.loss(heatmap, target)['loss_heatmap'].item() == pytest.approx(0.3068965, rel=1e-5)


def test_focal_loss_clamps_probabilities_and_divides_by_at_least_one():
    head = LaneHeatmapHead(4, feat_channels=4)
    # p = 1 on a negative cell: log(1 - p) is -inf without the clamp to 1 - 1e-6. In float32
    # 1 - 1e-6 is 0.99999899 (spacing 6e-8 near 1), so 1 - p = 1.0133e-6 and the loss is
    # 5 * 0.99999899^2 * -ln(1.0133e-6) = 69.0115 (no positives: divided by 1).
    heatmap = torch.tensor([1.0, 0.0]).view(1, 1, 1, 2)
    target = torch.zeros(1, 1, 1, 2)
    loss = head.loss(heatmap, target)['loss_heatmap']
    assert torch.isfinite(loss)
    assert loss.item() == pytest.approx(69.0115, rel=1e-5)


def test_grad_scale_scales_only_the_input_gradient():
    torch.manual_seed(0)
    plain = LaneHeatmapHead(8, feat_channels=16, grad_scale=1.0)
    scaled = LaneHeatmapHead(8, feat_channels=16, grad_scale=0.2)
    scaled.load_state_dict(plain.state_dict())
    feat = torch.randn(2, 8, 6, 5)
    grads, outputs = [], []
    for head in (plain, scaled):
        inputs = feat.clone().requires_grad_(True)
        out = head(inputs)
        out.square().sum().backward()
        outputs.append(out.detach())
        grads.append(inputs.grad)
    assert torch.equal(outputs[0], outputs[1])
    assert torch.allclose(grads[1], 0.2 * grads[0], rtol=1e-5, atol=1e-8)
    assert grads[0].abs().sum() > 0
    assert torch.equal(plain.heatmap_conv.weight.grad, scaled.heatmap_conv.weight.grad)


def test_bad_inputs_raise_value_error():
    head = LaneHeatmapHead(8, feat_channels=4)
    with pytest.raises(ValueError, match='bev_feat'):
        head(torch.randn(1, 4, 6, 5))
    with pytest.raises(ValueError, match='heatmap and target'):
        head.loss(torch.rand(1, 1, 6, 5), torch.rand(1, 1, 5, 6))
    with pytest.raises(ValueError, match='grad_scale'):
        LaneHeatmapHead(8, grad_scale=-1.0)
