# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The implicit HSDF network (paper eq. 5, supplement S1 "Implicit HSDF Network").

``s = MLP(cat[compress(V(x, y, z)), gamma(x, y, z)])`` predicts the height-aligned signed
distance ``s = z - H(x, y)`` (metres, positive above the road) for every valid sample.

* ``compress``: Linear(C -> 256) + LayerNorm + ReLU (base model); ``compress_channels=None``
  feeds the raw features (the FPN variant, docs/paper_vs_official.md "Transformer and LSPE").
* ``gamma``: NeRF Fourier encoding of the normalised coordinates with the raw coordinates kept:
  ``[c, sin(pi 2^0 c), cos(pi 2^0 c), ..., sin(pi 2^(L-1) c), cos(pi 2^(L-1) c)]`` where each
  ``sin``/``cos`` block covers the 3 coordinates: ``3 + 6 L`` dims (39 for L = 6).
* MLP: ``layer1`` = [Linear, (LN), ReLU, Linear, (LN), ReLU]; a skip concatenates the fused input
  again; ``layer2`` = [Linear, ReLU, Linear, ReLU, Linear -> 1].

Normalised coordinates: forward and lateral map the grid window to [-1, 1]; the vertical
coordinate is the *relative* position inside the cell's [z_min, z_max] range (as the official
code), given by the sampler.
"""
from typing import Optional

import torch
from torch import Tensor, nn

from ...registry import MODELS
from ...structures.bev_grid import BEVGrid
from ..utils.fourier_encoding import fourier_encode


@MODELS.register_module()
class HSDFField(nn.Module):
    """MLP with positional encoding and one skip connection predicting the HSDF value.

    Args:
        bev_grid (dict | BEVGrid): the BEV grid, used to normalise x and y.
        in_channels (int): C of the sampled image features.
        compress_channels (int, optional): width of the Linear+LN+ReLU feature compression;
            ``None`` disables it (FPN variant). Defaults to 256.
        hidden_channels (int): width of the MLP layers. Defaults to 256.
        last_hidden_channels (int): width of the layer before the output. Defaults to 128.
        num_frequencies (int): L of the Fourier encoding. Defaults to 6.
        layer1_norm (bool): LayerNorm after each Linear of the first block (FPN variant).
            Defaults to False.
    """

    def __init__(self,
                 bev_grid: dict,
                 in_channels: int,
                 compress_channels: Optional[int] = 256,
                 hidden_channels: int = 256,
                 last_hidden_channels: int = 128,
                 num_frequencies: int = 6,
                 layer1_norm: bool = False) -> None:
        super().__init__()
        self.grid = BEVGrid.from_cfg(bev_grid)
        self.in_channels = in_channels
        self.num_frequencies = num_frequencies
        if compress_channels is None:
            self.feature_proj = nn.Identity()
            feat_dims = in_channels
        else:
            self.feature_proj = nn.Sequential(
                nn.Linear(in_channels, compress_channels), nn.LayerNorm(compress_channels),
                nn.ReLU(inplace=True))
            feat_dims = compress_channels
        fused_dims = feat_dims + 3 * (1 + 2 * num_frequencies)
        self.fused_channels = fused_dims

        def block(in_dims: int, out_dims: int) -> list:
            layers = [nn.Linear(in_dims, out_dims)]
            if layer1_norm:
                layers.append(nn.LayerNorm(out_dims))
            return layers + [nn.ReLU(inplace=True)]

        self.layer1 = nn.Sequential(*block(fused_dims, hidden_channels),
                                    *block(hidden_channels, hidden_channels))
        self.layer2 = nn.Sequential(
            nn.Linear(hidden_channels + fused_dims, hidden_channels), nn.ReLU(inplace=True),
            nn.Linear(hidden_channels, last_hidden_channels), nn.ReLU(inplace=True),
            nn.Linear(last_hidden_channels, 1))
        lo, hi = self.grid.forward_range
        self.forward_center, self.forward_half = (lo + hi) / 2, (hi - lo) / 2
        lo, hi = self.grid.lateral_range
        self.lateral_center, self.lateral_half = (lo + hi) / 2, (hi - lo) / 2

    def normalized_coords(self, points: Tensor, relative_z: Tensor) -> Tensor:
        """(x, y) ground coordinates and relative z -> the encoder's (forward, lateral, z) input.

        Args:
            points (Tensor): (M, 3) ground-frame sample points (x right, y forward, z up).
            relative_z (Tensor): (M,) sample heights relative to the cell's range, in [-1, 1].

        Returns:
            Tensor: (M, 3) normalised (forward, lateral, vertical) coordinates.
        """
        forward = (points[:, 1] - self.forward_center) / self.forward_half
        lateral = (points[:, 0] - self.lateral_center) / self.lateral_half
        return torch.stack((forward, lateral, relative_z), dim=-1)

    def forward(self, features: Tensor, coords: Tensor) -> Tensor:
        """Predict s for a set of samples.

        Args:
            features (Tensor): (..., C) sampled image features.
            coords (Tensor): (..., 3) normalised coordinates from :meth:`normalized_coords`.

        Returns:
            Tensor: (...) signed height distance s in metres.
        """
        if features.shape[-1] != self.in_channels:
            raise ValueError(f'features must have {self.in_channels} channels in the last '
                             f'dimension, got shape {tuple(features.shape)}')
        if coords.shape[-1] != 3 or coords.shape[:-1] != features.shape[:-1]:
            raise ValueError(f'coords must have shape {tuple(features.shape[:-1]) + (3,)}, '
                             f'got {tuple(coords.shape)}')
        return self._mlp(self.feature_proj(features), coords, features.dtype)

    @property
    def compress_linear(self) -> Optional[nn.Linear]:
        """The Linear of the feature compression (None without compression)."""
        return None if isinstance(self.feature_proj, nn.Identity) else self.feature_proj[0]

    def forward_projected(self, projected: Tensor, coords: Tensor) -> Tensor:
        """Predict s from features already passed through the compression Linear.

        The inference path (docs/deployment.md) applies the compression Linear to the image
        feature map before the bilinear sampling (both are linear, so they commute), which
        leaves the LayerNorm and ReLU of the compression to this method.

        Args:
            projected (Tensor): (..., compress_channels) ``Linear(features)`` before the
                LayerNorm, or (..., C) raw features without compression.
            coords (Tensor): (..., 3) normalised coordinates.

        Returns:
            Tensor: (...) signed height distance s in metres.
        """
        expected = self.in_channels if self.compress_linear is None else \
            self.compress_linear.out_features
        if projected.shape[-1] != expected or coords.shape != projected.shape[:-1] + (3, ):
            raise ValueError(f'HSDFField.forward_projected: projected must be (..., {expected})'
                             f' and coords (..., 3) with the same leading shape, got '
                             f'{tuple(projected.shape)} and {tuple(coords.shape)}')
        feat = projected
        if self.compress_linear is not None:
            feat = self.feature_proj[2](self.feature_proj[1](projected))
        return self._mlp(feat, coords, projected.dtype)

    def _mlp(self, feat: Tensor, coords: Tensor, dtype: torch.dtype) -> Tensor:
        """Fourier encoding, fusion, the two MLP blocks and the skip: (..., C') -> (...)."""
        encoding = fourier_encode(coords, self.num_frequencies).to(dtype)
        fused = torch.cat((feat, encoding), dim=-1)
        hidden = self.layer1(fused)
        return self.layer2(torch.cat((hidden, fused), dim=-1)).squeeze(-1)
