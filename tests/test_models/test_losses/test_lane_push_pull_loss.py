# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.models.losses import LanePushPullLoss
from projects.HSDF_Lane.hsdf_lane.registry import MODELS


def _maps(points, ids):
    """(W, 2) embeddings and (W,) ids -> (1, 2, 1, W) and (1, 1, 1, W)."""
    embedding = torch.tensor(points, dtype=torch.float64).T.reshape(1, 2, 1, -1)
    instance = torch.tensor(ids).reshape(1, 1, 1, -1)
    return embedding, instance


# lane 1: (0,0), (4,0) -> centre (2,0), distances 2, 2; lane 2: (6,3), (6,-3) -> centre (6,0),
# distances 3, 3; the centres are 4 apart; the background pixel (100,100) is ignored
EMB, INST = _maps([[0, 0], [4, 0], [100, 100], [6, 3], [6, -3]], [1, 1, 0, 2, 2])


def test_official_unsquared_values():
    loss = LanePushPullLoss(squared=False)(EMB, INST)
    # pull items max(2-1, 0) = 1 and max(3-1, 0) = 2 -> 1.5; push max(10 - 4, 0) = 6
    assert loss.item() == pytest.approx(1.5 + 6.0, rel=1e-12)


def test_paper_squared_values_and_weights():
    loss_fn = MODELS.build(
        dict(type='LanePushPullLoss',
             pull_margin=1.0,
             push_margin=5.0,
             squared=True,
             loss_weight=0.5))
    # pull items 1^2, 2^2 -> 2.5; push (5 - 4)^2 = 1
    assert loss_fn(EMB, INST).item() == pytest.approx(0.5 * (2.5 + 1.0), rel=1e-12)
    weighted = LanePushPullLoss(pull_weight=2.0, push_weight=0.0, squared=False)(EMB, INST)
    assert weighted.item() == pytest.approx(3.0, rel=1e-12)


def test_batch_items_are_averaged_and_ids_are_per_image():
    emb_b, inst_b = _maps([[50, 50], [50, 50.5], [0, 0], [0, 0], [0, 0]], [1, 1, 0, 0, 0])
    loss = LanePushPullLoss(squared=False)(torch.cat([EMB, emb_b]), torch.cat([INST, inst_b]))
    # pull items 1, 2, 0 (the id 1 of image 1 is its own lane) -> 1; push pairs of image 0 only
    assert loss.item() == pytest.approx(1.0 + 6.0, rel=1e-12)


def test_push_mean_over_ordered_pairs():
    emb, inst = _maps([[0, 0], [4, 0], [0, 12]], [3, 1, 7])
    # single-pixel lanes: no pull; distances 4, 12, sqrt(160) -> hinges 6, 0, 0 over 3 pairs
    assert LanePushPullLoss(squared=False)(emb, inst).item() == pytest.approx(2.0, rel=1e-12)
    ignored = LanePushPullLoss(ignore_index=7, squared=False)(emb, inst)
    assert ignored.item() == pytest.approx(6.0, rel=1e-12)


def test_no_lane_zero_with_graph_and_single_lane():
    emb = EMB.clone().requires_grad_(True)
    loss = LanePushPullLoss(squared=False)(emb, torch.zeros_like(INST))
    assert loss.item() == 0.0 and loss.requires_grad
    loss.backward()
    assert emb.grad.abs().sum().item() == 0.0
    single = LanePushPullLoss(squared=False)(EMB, (INST == 2).long())
    assert single.item() == pytest.approx(2.0, rel=1e-12)


def test_gradients_are_finite_at_zero_distances():
    # a single-pixel lane (pull distance 0) and two lanes with identical centres (push distance 0)
    emb, inst = _maps([[1, 1], [1, 1], [1, 1], [2, 2], [0, 0]], [1, 2, 2, 3, 3])
    emb.requires_grad_(True)
    loss = LanePushPullLoss(squared=True)(emb, inst)
    loss.backward()
    assert torch.isfinite(emb.grad).all()
    assert emb.grad.abs().sum() > 0


def test_gradient_direction_and_shapes():
    emb = EMB.clone().requires_grad_(True)
    LanePushPullLoss(push_weight=0.0, squared=False)(emb, INST).backward()
    # pull: mean over lane 1's 2 pixels and over 2 lanes -> d/de = (e - mu)/|e - mu| / 2 / 2
    assert emb.grad[0, :, 0, 0].tolist() == pytest.approx([-0.25, 0.0])
    assert emb.grad[0, :, 0, 2].abs().sum().item() == 0.0
    with pytest.raises(ValueError, match='instance'):
        LanePushPullLoss(squared=False)(EMB, INST[..., :2])
    with pytest.raises(ValueError, match='embedding'):
        LanePushPullLoss(squared=False)(EMB[0], INST)
