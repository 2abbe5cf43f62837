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


def test_official_batch_form_averages_all_items_and_ids_are_per_image():
    emb_b, inst_b = _maps([[50, 50], [50, 50.5], [0, 0], [0, 0], [0, 0]], [1, 1, 0, 0, 0])
    loss = LanePushPullLoss(squared=False, reduction='batch')(torch.cat([EMB, emb_b]),
                                                             torch.cat([INST, inst_b]))
    # pull items 1, 2, 0 (the id 1 of image 1 is its own lane) -> 1; push pairs of image 0 only
    assert loss.item() == pytest.approx(1.0 + 6.0, rel=1e-12)


# a second image with three lanes: lane 1 (0,0), (0,2) -> centre (0,1), distances 1, 1; lane 2
# (20,0) alone; lane 3 (0,6), (0,10) -> centre (0,8), distances 2, 2. Centre distances:
# |c1 - c3| = 7, |c1 - c2| = sqrt(401) and |c2 - c3| = sqrt(464), both > 10.
EMB_3, INST_3 = _maps([[0, 0], [0, 2], [20, 0], [0, 6], [0, 10]], [1, 1, 2, 3, 3])
TWO_IMAGES = (torch.cat([EMB, EMB_3]), torch.cat([INST, INST_3]))


def test_paper_form_averages_per_image_then_over_the_batch():
    """Eq. S7 per image, by hand (squared hinges, margins 1 and 10)."""
    # image 0 (2 lanes): pull (1^2 + 2^2) / 2 = 2.5; push (10 - 4)^2 = 36 on both ordered pairs
    image_0 = (1.0 + 4.0) / 2 + (36.0 + 36.0) / 2
    # image 1 (3 lanes): pull (0 + 0 + (2 - 1)^2) / 3; push (10 - 7)^2 = 9 on 2 of 6 pairs
    image_1 = (0.0 + 0.0 + 1.0) / 3 + (9.0 + 9.0) / 6
    loss = LanePushPullLoss()(*TWO_IMAGES)
    assert LanePushPullLoss().reduction == 'image'
    assert loss.item() == pytest.approx((image_0 + image_1) / 2, rel=1e-6)  # float32 math
    # an image without lanes contributes 0 and counts in the batch
    empty = torch.zeros_like(INST_3)
    with_empty = LanePushPullLoss()(torch.cat([TWO_IMAGES[0], EMB_3]),
                                    torch.cat([TWO_IMAGES[1], empty]))
    assert with_empty.item() == pytest.approx((image_0 + image_1) / 3, rel=1e-6)
    # the batch-wide form of the same items: 5 pull items, 8 ordered pairs
    batch = LanePushPullLoss(reduction='batch')(*TWO_IMAGES)
    assert batch.item() == pytest.approx((1 + 4 + 0 + 0 + 1) / 5 + (36 * 2 + 9 * 2) / 8,
                                         rel=1e-6)


def test_official_form_on_two_images_by_hand():
    loss = MODELS.build(dict(type='LanePushPullLoss', squared=False, reduction='batch'))
    # unsquared items: pull 1, 2 | 0, 0, 1 over 5 lanes; push 6, 6 | 3, 3 (and 4 zeros) over 8
    assert loss(*TWO_IMAGES).item() == pytest.approx(4 / 5 + 18 / 8, rel=1e-6)
    with pytest.raises(ValueError, match='reduction'):
        LanePushPullLoss(reduction='mean')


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
