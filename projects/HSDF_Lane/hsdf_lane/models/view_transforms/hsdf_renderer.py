# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""HSDF-based differentiable rendering of the height map and the surface feature (Sec. 3.3).

* weights ``w_k = softmax_k(-|s_k| / tau(x))`` over the valid samples (eq. 6), padding slots get
  exactly zero weight;
* ``tau(x) = tau0 * clip((z_max - z_min) / delta_z, 0.3, 3.0)`` (eq. 7), ``tau0`` learnable
  (paper, init 0.3) or a fixed buffer (``learnable_tau=False``, the official code);
* ``H~ = sum_k w_k (z_k - s_k)`` (eq. 8), ``H = H~ + conv3x3(H~)`` with a zero-initialised,
  bias-free 3x3 convolution;
* ``F~ = sum_k w_k V_k`` (eq. 9), ``F_hsdf = F~ + ReLU(BN(pointwise(depthwise(F~))))`` with the
  pointwise convolution zero-initialised, so both refinements are identities at init.

The weights and both sums run in fp32 with autocast disabled (fp32 islands under AMP).
"""
from typing import Dict, Tuple

import torch
from torch import Tensor, nn

from ...registry import MODELS


@MODELS.register_module()
class HSDFRenderer(nn.Module):
    """Soft-argmin rendering of the HSDF along each BEV cell's vertical samples.

    Args:
        feat_channels (int): C of the feature volume.
        tau0 (float): base temperature. Defaults to 0.3.
        learnable_tau (bool): learn ``tau0`` (paper) or keep it fixed (official).
            Defaults to True.
        tau_clip (tuple[float, float]): clip range of the relative span in eq. 7.
            Defaults to (0.3, 3.0).
        min_tau (float): lower bound applied to a learned ``tau0`` for numerical safety.
            Defaults to 1e-3.
    """

    def __init__(self,
                 feat_channels: int,
                 tau0: float = 0.3,
                 learnable_tau: bool = True,
                 tau_clip: Tuple[float, float] = (0.3, 3.0),
                 min_tau: float = 1e-3) -> None:
        super().__init__()
        if not tau0 > 0:
            raise ValueError(f'tau0 must be > 0, got {tau0}')
        if not 0 < tau_clip[0] <= tau_clip[1]:
            raise ValueError(f'tau_clip must satisfy 0 < lo <= hi, got {tau_clip}')
        tau_tensor = torch.tensor(float(tau0))
        if learnable_tau:
            self.tau0 = nn.Parameter(tau_tensor)
        else:
            self.register_buffer('tau0', tau_tensor, persistent=False)
        self.learnable_tau = learnable_tau
        self.tau_clip = tuple(float(v) for v in tau_clip)
        self.min_tau = float(min_tau)
        self.height_smooth = nn.Conv2d(1, 1, 3, padding=1, bias=False)
        self.feature_smooth = nn.Sequential(
            nn.Conv2d(feat_channels, feat_channels, 3, padding=1, groups=feat_channels,
                      bias=False),
            nn.Conv2d(feat_channels, feat_channels, 1, bias=False),
            nn.BatchNorm2d(feat_channels), nn.ReLU(inplace=True))
        self.init_weights()

    def init_weights(self) -> None:
        """Zero-initialise both residual refinements (identity at init)."""
        nn.init.zeros_(self.height_smooth.weight)
        nn.init.zeros_(self.feature_smooth[1].weight)

    def temperature(self, relative_span: Tensor) -> Tensor:
        """tau(x) of eq. 7.

        Args:
            relative_span (Tensor): (H, W) (z_max - z_min) / delta_z per cell.

        Returns:
            Tensor: (H, W) float32 temperatures.
        """
        tau0 = self.tau0.float().clamp(min=self.min_tau)
        return tau0 * relative_span.float().clamp(*self.tau_clip)

    def render_height(self, hsdf: Tensor, z: Tensor, sample_mask: Tensor,
                      relative_span: Tensor) -> Tuple[Tensor, Tensor, Tensor]:
        """Weights (eq. 6) and the height map (eq. 8 + the residual 3x3 refinement).

        Args:
            hsdf (Tensor): (B, N, H, W) predicted s.
            z (Tensor): (N, H, W) sample heights.
            sample_mask (Tensor): (N, H, W) bool valid slots.
            relative_span (Tensor): (H, W) (z_max - z_min) / delta_z.

        Returns:
            tuple[Tensor, Tensor, Tensor]: ``height`` (B, 1, H, W), ``height_raw``
            (B, 1, H, W) and ``weights`` (B, N, H, W), all float32.
        """
        with torch.autocast(device_type=hsdf.device.type, enabled=False):
            hsdf32 = hsdf.float()
            logits = -hsdf32.abs() / self.temperature(relative_span)
            weights = torch.softmax(logits.masked_fill(~sample_mask, float('-inf')), dim=1)
            height_raw = (weights * (z.float() - hsdf32)).sum(dim=1, keepdim=True)
            height = height_raw + self.height_smooth(height_raw)
        return height, height_raw, weights

    def refine_features(self, features_raw: Tensor, dtype: torch.dtype) -> Tensor:
        """``F_hsdf = F~ + ReLU(BN(pointwise(depthwise(F~))))`` (the refinement after eq. 9).

        Args:
            features_raw (Tensor): (B, C, H, W) float32 F~.
            dtype (torch.dtype): dtype of the image features (F~ is cast to it first).

        Returns:
            Tensor: (B, C, H, W) F_hsdf.
        """
        features = features_raw.to(dtype)
        return features + self.feature_smooth(features)

    def forward(self, hsdf: Tensor, z: Tensor, sample_mask: Tensor, volume: Tensor,
                relative_span: Tensor) -> Dict[str, Tensor]:
        """Render the height map and the HSDF feature.

        Args:
            hsdf (Tensor): (B, N, H, W) predicted s (values at padding slots are ignored).
            z (Tensor): (N, H, W) sample heights.
            sample_mask (Tensor): (N, H, W) bool, valid (non-padding) slots; at least one
                valid slot per cell.
            volume (Tensor): (B, C, N, H, W) feature volume V.
            relative_span (Tensor): (H, W) (z_max - z_min) / delta_z.

        Returns:
            dict[str, Tensor]: ``height`` (B, 1, H, W) final H, ``height_raw`` (B, 1, H, W) H~,
            ``features`` (B, C, H, W) F_hsdf, ``features_raw`` (B, C, H, W) F~, ``weights``
            (B, N, H, W) w_k.
        """
        if hsdf.dim() != 4 or tuple(hsdf.shape[1:]) != tuple(z.shape):
            raise ValueError(f'hsdf must have shape (B, {", ".join(map(str, z.shape))}), '
                             f'got {tuple(hsdf.shape)}')
        if tuple(sample_mask.shape) != tuple(z.shape):
            raise ValueError(f'sample_mask must have shape {tuple(z.shape)}, '
                             f'got {tuple(sample_mask.shape)}')
        if (volume.dim() != 5 or volume.shape[0] != hsdf.shape[0]
                or tuple(volume.shape[2:]) != tuple(z.shape)):
            raise ValueError(f'volume must have shape (B, C, {", ".join(map(str, z.shape))}) '
                             f'with B = {hsdf.shape[0]}, got {tuple(volume.shape)}')
        height, height_raw, weights = self.render_height(hsdf, z, sample_mask, relative_span)
        with torch.autocast(device_type=hsdf.device.type, enabled=False):
            # .contiguous(): for B > 1 einsum returns a channels-last tensor, which would run
            # every BEV convolution after it channels-last and give their 1 x 1 and depthwise
            # weights gradients with other strides than the weights (DDP then warns "Grad
            # strides do not match bucket view strides" and copies them every step). For B = 1
            # the einsum is already contiguous and this is a no-op.
            features_raw = torch.einsum('bnhw,bcnhw->bchw', weights, volume.float()).contiguous()
        features = self.refine_features(features_raw, volume.dtype)
        return dict(height=height, height_raw=height_raw, features=features,
                    features_raw=features_raw, weights=weights)
