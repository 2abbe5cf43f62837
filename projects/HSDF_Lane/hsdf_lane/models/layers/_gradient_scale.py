# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Gradient scaling: identity in the forward pass, gradient times a factor in the backward pass.

The official HSDF-Lane code feeds the rendered HSDF feature into the lane heatmap head through
such a scale of 0.2 (docs/paper_vs_official.md "Heads"), so the heatmap loss reaches the HSDF MLP
and the backbone at one fifth of its strength. The paper does not mention it (factor 1.0).
"""
from typing import Any, Optional, Tuple

import torch
from torch import Tensor


class _ScaleGradient(torch.autograd.Function):
    """Autograd function behind :func:`scale_gradient`."""

    @staticmethod
    def forward(ctx: Any, inputs: Tensor, factor: float) -> Tensor:
        ctx.factor = factor
        return inputs.view_as(inputs)

    @staticmethod
    def backward(ctx: Any, grad_output: Tensor) -> Tuple[Tensor, Optional[Tensor]]:
        return grad_output * ctx.factor, None


def scale_gradient(inputs: Tensor, factor: float) -> Tensor:
    """Return ``inputs`` unchanged, but scale the gradient flowing back through it.

    Args:
        inputs (Tensor): any tensor, shape (*).
        factor (float): multiplier applied to the incoming gradient. ``1.0`` is a no-op, ``0.0``
            blocks the gradient like ``detach``.

    Returns:
        Tensor: a tensor equal to ``inputs`` (shape (*)) whose gradient is
        ``factor * grad_output``.
    """
    factor = float(factor)
    if factor < 0:
        raise ValueError(f'scale_gradient: factor must be >= 0, got {factor}')
    if factor == 1.0:
        return inputs
    return _ScaleGradient.apply(inputs, factor)
