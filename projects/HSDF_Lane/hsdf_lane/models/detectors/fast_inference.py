# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The ``fast`` inference option of :class:`HSDFLane` (``test_cfg.fast=True``, docs/deployment.md).

Changes that move the outputs slightly (float rounding of a lower precision), applied around
the exact inference path:

* CUDA: ``torch.autocast(float16)`` (the renderer's weights and sums and the projections stay
  float32, as they do under AMP training) and channels-last images.
* CPU with native bfloat16 (AVX512-BF16 / AMX): ``torch.autocast(bfloat16)``.
* CPU without it: the images in channels-last memory format, which runs the backbone's oneDNN
  convolutions without layout conversions; float32 arithmetic otherwise.
"""
import contextlib
from typing import Iterator

import torch
from torch import Tensor, nn


def cpu_has_native_bf16() -> bool:
    """Whether oneDNN reports native bfloat16 support on this CPU."""
    check = getattr(torch.ops.mkldnn, '_is_mkldnn_bf16_supported', None)
    try:
        return bool(check()) if check is not None else False
    except RuntimeError:
        return False


def fast_mode_description(device: torch.device) -> str:
    """A one-line description of what ``fast`` does on ``device``."""
    if device.type == 'cuda':
        return 'float16 autocast, channels-last images'
    if cpu_has_native_bf16():
        return 'bfloat16 autocast (native bf16 CPU), channels-last images'
    return 'channels-last images (float32; this CPU has no native bfloat16)'


@contextlib.contextmanager
def fast_inference_context(model: nn.Module, inputs: Tensor,
                           enabled: bool = True) -> Iterator[Tensor]:
    """Yield the images to feed the network, inside the fast-mode autocast when enabled.

    Args:
        model (nn.Module): the detector (unused today; kept so that a per-model option can be
            read without changing the call sites).
        inputs (Tensor): (B, 3, H, W) images.
        enabled (bool): False yields ``inputs`` unchanged with no autocast.

    Yields:
        Tensor: the images (channels-last when enabled).
    """
    del model
    if not enabled:
        yield inputs
        return
    device = inputs.device
    images = inputs.contiguous(memory_format=torch.channels_last)
    if device.type == 'cuda':
        autocast = torch.autocast(device_type='cuda', dtype=torch.float16)
    elif cpu_has_native_bf16():
        autocast = torch.autocast(device_type='cpu', dtype=torch.bfloat16)
    else:
        autocast = contextlib.nullcontext()
    with autocast:
        yield images
