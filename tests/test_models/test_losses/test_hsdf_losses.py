# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.models.losses import (HSDFEikonalLoss, HSDFFieldLoss,
                                                        HSDFRenderLoss)


def _column(values):
    """(N,) -> (N, 1, 1) sample heights for a single cell."""
    return torch.tensor(values)[:, None, None]


def test_render_loss_smooth_l1_by_hand_and_masking():
    height = torch.tensor([[[[0.5, 3.0], [9.0, -9.0]]]])
    gt = torch.zeros(1, 1, 2, 2)
    mask = torch.tensor([[[[1.0, 1.0], [0.0, 0.0]]]])
    loss = HSDFRenderLoss(loss_weight=2.0)(height, gt, mask)
    # SmoothL1: 0.5 * 0.5^2 = 0.125 and 3 - 0.5 = 2.5 -> mean 1.3125, weight 2
    assert loss.item() == pytest.approx(2 * 1.3125)
    changed = height.clone()
    changed[0, 0, 1] = 100.0  # masked-out cells do not matter
    assert HSDFRenderLoss(loss_weight=2.0)(changed, gt, mask).item() == pytest.approx(2.625)
    assert HSDFRenderLoss()(height, gt, torch.zeros_like(mask)).item() == 0.0


def test_field_loss_target_is_z_minus_gt_height():
    z = _column([-1.0, 0.0, 1.0, 1.0])
    sample_mask = torch.tensor([True, True, True, False])[:, None, None]
    gt_height = torch.full((1, 1, 1, 1), 0.25)
    exact = (z[None] - gt_height).clone()
    exact[0, 3] = 50.0  # padding slot: ignored
    loss = HSDFFieldLoss()
    assert loss(exact, z, sample_mask, gt_height, torch.ones(1, 1, 1, 1)).item() == 0.0
    shifted = exact + 0.2
    # three valid samples, each 0.5 * 0.2^2 = 0.02
    assert loss(shifted, z, sample_mask, gt_height, torch.ones(1, 1, 1, 1)).item() == \
        pytest.approx(0.02)
    assert loss(shifted, z, sample_mask, gt_height, torch.zeros(1, 1, 1, 1)).item() == 0.0


def test_eikonal_zero_for_exact_field_and_known_value_otherwise():
    z = torch.stack([_column([-1.0, 0.0, 1.0, 1.0]), _column([-0.5, 0.5, 0.5, 0.5])], 0)
    z = z[:, :, 0, 0].T[:, None, :]  # (N=4, H=1, W=2)
    sample_mask = torch.tensor([[True, True], [True, True], [True, False], [False, False]])
    sample_mask = sample_mask[:, None, :]
    gt_height = torch.tensor([0.3, -0.2]).view(1, 1, 1, 2)
    gt_mask = torch.ones(1, 1, 1, 2)
    exact = z[None] - gt_height
    for reduction in ('cell_mean', 'pair_mean'):
        loss = HSDFEikonalLoss(reduction=reduction)(exact, z, sample_mask, gt_mask)
        assert loss.item() == pytest.approx(0.0, abs=1e-6)
    doubled = 2 * exact  # ds/dz = 2 -> |g - 1| = 1 on each of the 3 valid pairs
    assert HSDFEikonalLoss(reduction='pair_mean')(doubled, z, sample_mask, gt_mask).item() == \
        pytest.approx(1.0)
    assert HSDFEikonalLoss(reduction='cell_mean')(doubled, z, sample_mask, gt_mask).item() == \
        pytest.approx(3 / 2)
    # masking the first cell leaves its single neighbour cell with one pair
    one_cell = torch.tensor([0.0, 1.0]).view(1, 1, 1, 2)
    assert HSDFEikonalLoss(reduction='cell_mean')(doubled, z, sample_mask, one_cell).item() == \
        pytest.approx(1.0)


def test_eikonal_bad_reduction():
    with pytest.raises(ValueError, match='reduction'):
        HSDFEikonalLoss(reduction='sum')
