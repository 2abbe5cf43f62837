# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import math

import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.models.losses import LaneOffsetLoss
from projects.HSDF_Lane.hsdf_lane.registry import MODELS

PRED = torch.tensor([[[[0.0, math.log(3.0)], [5.0, -2.0]]]], dtype=torch.float64)
TARGET = torch.tensor([[[[0.5, 0.75], [0.2, 0.9]]]], dtype=torch.float64)
MASK = torch.tensor([[[[1.0, 1.0], [0.0, 0.0]]]], dtype=torch.float64)
# lane pixels: p = t = 0.5 -> ln 2; p = t = 0.75 -> binary entropy of 0.75
LANE_SUM = math.log(2.0) - (0.75 * math.log(0.75) + 0.25 * math.log(0.25))


def test_all_pixels_normalisation_official():
    loss = LaneOffsetLoss(normalize='all_pixels')(PRED, TARGET, MASK)
    assert loss.item() == pytest.approx(LANE_SUM / 4.0, rel=1e-12)


def test_lane_pixels_normalisation_paper_and_weight():
    loss_fn = MODELS.build(dict(type='LaneOffsetLoss', normalize='lane_pixels', loss_weight=60.0))
    assert loss_fn(PRED, TARGET, MASK).item() == pytest.approx(60.0 * LANE_SUM / 2.0, rel=1e-12)


def test_no_lane_gives_zero_with_graph():
    pred = PRED.clone().requires_grad_(True)
    for mode in ('all_pixels', 'lane_pixels'):
        loss = LaneOffsetLoss(normalize=mode)(pred, TARGET, torch.zeros_like(MASK))
        assert loss.item() == 0.0 and loss.requires_grad


def test_gradient_only_on_lane_pixels():
    pred = PRED.clone().requires_grad_(True)
    LaneOffsetLoss()(pred, TARGET, MASK).backward()
    grad = pred.grad[0, 0]
    # d/dx BCE(sigmoid(x), t) = (sigmoid(x) - t) / N: zero at p = t, zero off the mask
    assert torch.allclose(grad, torch.zeros_like(grad), atol=1e-15)
    # sigmoid(0) - 0 = 0.5 at pixel (0, 0), divided by N: 2 lane pixels (paper default) or
    # all 4 pixels (official)
    for mode, num in (('lane_pixels', 2.0), ('all_pixels', 4.0)):
        pred.grad = None
        LaneOffsetLoss(normalize=mode)(pred, torch.zeros_like(TARGET), MASK).backward()
        assert pred.grad[0, 0, 0, 0].item() == pytest.approx(0.5 / num, rel=1e-12)
        assert pred.grad[0, 0, 1].abs().sum().item() == 0.0


def test_bad_arguments():
    with pytest.raises(ValueError, match='normalize'):
        LaneOffsetLoss(normalize='lanes')
    with pytest.raises(ValueError, match='same shape'):
        LaneOffsetLoss()(PRED, TARGET, MASK[..., :1])
