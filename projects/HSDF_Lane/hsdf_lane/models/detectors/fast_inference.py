# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The ``fast`` inference option of :class:`HSDFLane` (``test_cfg.fast=True``, docs/deployment.md).

Applied around the exact inference path:

* CUDA: ``torch.autocast(float16)`` (the renderer's weights and sums and the projections stay
  float32, as they do under AMP training) and channels-last images; the outputs move by float16
  rounding.
* CPU: channels-last images only, which runs the backbone's oneDNN convolutions without layout
  conversions; the arithmetic stays float32 whatever the CPU, so the outputs equal the exact
  path's up to float32 rounding. bfloat16 autocast is not used on the CPU: its rounding moved the
  rendered heights by more than the fast option's bound (1e-2 of their range) on CPUs with
  native bfloat16.
"""
import contextlib
from typing import ContextManager, Iterator

import torch
from torch import Tensor


def fast_autocast(device: torch.device) -> ContextManager:
    """The autocast the fast option uses on ``device``: float16 on CUDA, none elsewhere."""
    if device.type == 'cuda':
        return torch.autocast(device_type='cuda', dtype=torch.float16)
    return contextlib.nullcontext()


def fast_mode_description(device: torch.device) -> str:
    """A one-line description of what ``fast`` does on ``device``."""
    if device.type == 'cuda':
        return 'float16 autocast, channels-last images'
    return 'channels-last images, float32 arithmetic'


@contextlib.contextmanager
def fast_inference_context(inputs: Tensor, enabled: bool = True) -> Iterator[Tensor]:
    """Yield the images to feed the network, inside the fast-mode autocast when enabled.

    Args:
        inputs (Tensor): (B, 3, H, W) images.
        enabled (bool): False yields ``inputs`` unchanged with no autocast.

    Yields:
        Tensor: the images (channels-last when enabled).
    """
    if not enabled:
        yield inputs
        return
    images = inputs.contiguous(memory_format=torch.channels_last)
    with fast_autocast(inputs.device):
        yield images
