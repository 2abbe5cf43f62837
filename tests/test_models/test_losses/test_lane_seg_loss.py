# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import math

import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.models.losses import LaneSegLoss
from projects.HSDF_Lane.hsdf_lane.registry import MODELS

# probabilities 0.5, 0.75, 0.25, 0.5 on a 1x1x2x2 map, lane = top row
LOGITS = torch.tensor([[[[0.0, math.log(3.0)], [-math.log(3.0), 0.0]]]], dtype=torch.float64)
TARGET = torch.tensor([[[[1.0, 1.0], [0.0, 0.0]]]], dtype=torch.float64)
# BCE terms: w*ln2, w*ln(4/3), ln(4/3), ln2 -> mean (w + 1) * ln(8/3) / 4
# IoU: sum(p t) = 1.25, sum(p + t - p t) = 2.75 -> 1 - 5/11
IOU_LOSS = 6.0 / 11.0


def test_official_pos_weight_value():
    loss = LaneSegLoss(pos_weight=10.0)(LOGITS, TARGET)
    assert loss.item() == pytest.approx(11.0 * math.log(8.0 / 3.0) / 4.0 + IOU_LOSS, rel=1e-12)


def test_paper_plain_bce_and_loss_weight():
    loss = MODELS.build(dict(type='LaneSegLoss', pos_weight=1.0, loss_weight=5.0))(LOGITS, TARGET)
    expected = 5.0 * (2.0 * math.log(8.0 / 3.0) / 4.0 + IOU_LOSS)
    assert loss.item() == pytest.approx(expected, rel=1e-12)


def test_iou_term_is_over_the_whole_batch():
    # image 0 perfect-ish (p = 0.75 on its single lane pixel), image 1 has no lane
    logits = torch.tensor([[[[math.log(3.0)]]], [[[-math.log(3.0)]]]], dtype=torch.float64)
    target = torch.tensor([[[[1.0]]], [[[0.0]]]], dtype=torch.float64)
    loss = LaneSegLoss(pos_weight=1.0, iou_weight=1.0)(logits, target)
    bce = math.log(4.0 / 3.0)
    # batch IoU: 0.75 / (1 + 0.25); a per-image mean would be (0.25 + 1) / 2 instead
    assert loss.item() == pytest.approx(bce + 1.0 - 0.75 / 1.25, rel=1e-12)


def test_gradient_flows_and_shape_check():
    logits = LOGITS.clone().requires_grad_(True)
    LaneSegLoss()(logits, TARGET).backward()
    assert torch.isfinite(logits.grad).all() and logits.grad.abs().sum() > 0
    # lane pixels are pushed up, background pixels down
    assert logits.grad[0, 0, 0].lt(0).all() and logits.grad[0, 0, 1].gt(0).all()
    with pytest.raises(ValueError, match='same shape'):
        LaneSegLoss()(LOGITS, TARGET[..., :1])
    with pytest.raises(ValueError, match='pos_weight'):
        LaneSegLoss(pos_weight=0.0)


def test_half_precision_sums_do_not_overflow():
    # 70,000 lane pixels with p = 0.5: the IoU sums exceed the fp16 range (65,504)
    logits = torch.zeros(1, 1, 250, 280, dtype=torch.float16)
    target = torch.ones_like(logits)
    loss = LaneSegLoss(pos_weight=1.0)(logits, target)
    assert loss.dtype == torch.float32
    assert loss.item() == pytest.approx(math.log(2.0) + 0.5, rel=1e-6)
