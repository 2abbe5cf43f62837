# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""NeRF positional encoding, shared by the HSDF MLP and the height-based LSPE."""
import math

import torch
from torch import Tensor


def fourier_encode(coords: Tensor, num_frequencies: int) -> Tensor:
    """NeRF positional encoding gamma with the raw coordinates kept.

    Args:
        coords (Tensor): (..., D) coordinates, roughly in [-1, 1].
        num_frequencies (int): L, the number of octaves.

    Returns:
        Tensor: (..., D + 2 L D) float32 ``[coords, sin(pi 2^0 coords), cos(pi 2^0 coords),
        ...]``, computed in fp32.
    """
    coords = coords.float()
    freqs = math.pi * (2.0**torch.arange(num_frequencies, device=coords.device,
                                          dtype=torch.float32))
    scaled = coords[..., None, :] * freqs[:, None]  # (..., L, D)
    parts = torch.stack((torch.sin(scaled), torch.cos(scaled)), dim=-2)  # (..., L, 2, D)
    return torch.cat((coords, parts.flatten(-3)), dim=-1)
