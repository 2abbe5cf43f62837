# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.models.layers import scale_gradient


def test_forward_is_identity_and_backward_is_scaled():
    inputs = torch.tensor([1.5, -2.0, 3.0], requires_grad=True)
    out = scale_gradient(inputs, 0.2)
    assert torch.equal(out, inputs.detach())
    # d/dx sum(w * x) = w, scaled by 0.2.
    (out * torch.tensor([1.0, 2.0, -4.0])).sum().backward()
    assert torch.allclose(inputs.grad, torch.tensor([0.2, 0.4, -0.8]))


def test_factor_zero_blocks_and_factor_one_passes_gradient():
    inputs = torch.ones(4, requires_grad=True)
    scale_gradient(inputs, 0.0).sum().backward()
    assert torch.equal(inputs.grad, torch.zeros(4))
    inputs.grad = None
    scale_gradient(inputs, 1.0).mul(3.0).sum().backward()
    assert torch.equal(inputs.grad, torch.full((4, ), 3.0))


def test_negative_factor_raises():
    with pytest.raises(ValueError, match='factor'):
        scale_gradient(torch.ones(2), -0.5)
