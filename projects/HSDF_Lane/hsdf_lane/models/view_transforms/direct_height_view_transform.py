# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Direct height regression from the dense feature volume (the supplement's HSDF ablation).

The "Direct regression" row of the supplement's table on the HSDF formulation replaces the HSDF
by a head that regresses the height map from the same lifted features, trained with the same
height-map supervision. This module is a drop-in replacement of :class:`HSDFViewTransform`
(same inputs, same output keys that the detector reads); see ``docs/paper_experiments.md``.
"""
from typing import Dict, Optional

import torch
from mmengine.model import BaseModule
from torch import Tensor, nn

from ...registry import MODELS


@MODELS.register_module()
class DirectHeightViewTransform(BaseModule):
    """Dense vertical sampling followed by a per-cell height regressor (no signed distance).

    1. The :class:`DenseVerticalSampler` lifts the image feature to the volume
       V (B, C, N, H, W), exactly as for the HSDF.
    2. Every valid slot is compressed by ``Linear(C -> c) + LayerNorm + ReLU`` (the HSDF MLP's
       compression); padding slots are zero.
    3. The N compressed slots of a cell are concatenated in their vertical order (N * c channels,
       so the regressor sees the whole column as slope-anchor methods do) and a per-cell MLP of
       1x1 convolutions ``N*c -> hidden -> hidden -> 1`` (ReLU between) predicts ``r``.
    4. The height is placed in the cell's sampled range:
       ``H~ = (z_min + z_max) / 2 + r * (z_max - z_min) / 2``; ``H = H~ + conv3x3(H~)`` with the
       renderer's zero-initialised residual smoothing.
    5. The BEV feature for the heatmap/LSPE/transformer is the mean of V over the cell's valid
       slots (there are no rendering weights without a field).

    Only the rendered-height loss applies (L_H reduces to L_render without a field; the
    eikonal term needs a field), so the config accepts ``loss_render`` only.

    Args:
        sampler (dict): config of :class:`DenseVerticalSampler`.
        in_channels (int): C of the image features.
        compress_channels (int): c, the per-slot compression width. Defaults to 32.
        hidden_channels (int): width of the per-cell MLP. Defaults to 256.
        loss_render (dict, optional): config of the height loss (``HSDFRenderLoss``).
        init_cfg (dict, optional): mmengine init config.
    """

    def __init__(self,
                 sampler: dict,
                 in_channels: int,
                 compress_channels: int = 32,
                 hidden_channels: int = 256,
                 loss_render: Optional[dict] = None,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if min(in_channels, compress_channels, hidden_channels) <= 0:
            raise ValueError(f'DirectHeightViewTransform: in_channels ({in_channels}), '
                             f'compress_channels ({compress_channels}) and hidden_channels '
                             f'({hidden_channels}) must be positive')
        self.sampler = MODELS.build(sampler)
        self.in_channels = in_channels
        num_max = self.sampler.z_samples.shape[0]
        self.compress = nn.Sequential(
            nn.Linear(in_channels, compress_channels), nn.LayerNorm(compress_channels),
            nn.ReLU(inplace=True))
        self.regressor = nn.Sequential(
            nn.Conv2d(num_max * compress_channels, hidden_channels, 1), nn.ReLU(inplace=True),
            nn.Conv2d(hidden_channels, hidden_channels, 1), nn.ReLU(inplace=True),
            nn.Conv2d(hidden_channels, 1, 1))
        self.height_smooth = nn.Conv2d(1, 1, 3, padding=1, bias=False)
        nn.init.zeros_(self.height_smooth.weight)
        self.loss_render = MODELS.build(loss_render) if loss_render else None
        z_min, z_max = self.sampler.z_min.float(), self.sampler.z_max.float()
        width = self.sampler.grid.shape[1]
        centre = ((z_min + z_max) / 2)[:, None].expand(-1, width)
        half_span = ((z_max - z_min) / 2)[:, None].expand(-1, width)
        self.register_buffer('range_centre', centre.contiguous(), persistent=False)
        self.register_buffer('range_half_span', half_span.contiguous(), persistent=False)

    @property
    def grid(self):
        """The BEV grid (:class:`BEVGrid`) of the sampler."""
        return self.sampler.grid

    def forward(self, img_feat: Tensor, intrinsic: Tensor, ground2cam: Tensor) -> Dict[str, Tensor]:
        """Lift, regress the height map and pool the BEV feature.

        Args:
            img_feat (Tensor): (B, C, H_f, W_f) image features.
            intrinsic (Tensor): (B, 3, 3) K for the network input.
            ground2cam (Tensor): (B, 4, 4) ground -> OpenCV camera.

        Returns:
            dict[str, Tensor]: ``height`` (B, 1, H, W), ``height_raw`` (B, 1, H, W),
            ``features`` (B, C, H, W), ``z`` (N, H, W), ``sample_mask`` (N, H, W) and
            ``in_image`` (B, N, H, W).
        """
        if img_feat.dim() != 4 or img_feat.shape[1] != self.in_channels:
            raise ValueError(f'DirectHeightViewTransform: img_feat must be (B, '
                             f'{self.in_channels}, H_f, W_f), got {tuple(img_feat.shape)}')
        sampled = self.sampler(img_feat, intrinsic, ground2cam)
        volume, mask = sampled['volume'], sampled['sample_mask']
        batch, _, num_max, height, width = volume.shape
        compressed = self.compress(volume.permute(0, 2, 3, 4, 1))  # (B, N, H, W, c)
        compressed = compressed * mask[None, ..., None].to(compressed.dtype)
        column = compressed.permute(0, 1, 4, 2, 3).reshape(batch, -1, height, width)
        offset = self.regressor(column)
        height_raw = self.range_centre + offset * self.range_half_span
        height_map = height_raw + self.height_smooth(height_raw)
        weights = mask.to(volume.dtype) / mask.sum(0, keepdim=True).clamp(min=1).to(volume.dtype)
        features = torch.einsum('nhw,bcnhw->bchw', weights, volume)
        return dict(height=height_map, height_raw=height_raw, features=features,
                    z=sampled['z'], sample_mask=mask, in_image=sampled['in_image'])

    def loss(self, outputs: Dict[str, Tensor], gt_height: Tensor,
             gt_mask: Tensor) -> Dict[str, Tensor]:
        """The height loss on the regressed map.

        Args:
            outputs (dict[str, Tensor]): the output of :meth:`forward`.
            gt_height (Tensor): (B, 1, H, W) ground-truth road height.
            gt_mask (Tensor): (B, 1, H, W) valid ground-truth cells.

        Returns:
            dict[str, Tensor]: ``loss_height_regression`` when ``loss_render`` is configured.
        """
        expected = tuple(outputs['height'].shape)
        for name, value in (('gt_height', gt_height), ('gt_mask', gt_mask)):
            if tuple(value.shape) != expected:
                raise ValueError(f'{name} must have shape {expected}, got {tuple(value.shape)}')
        if self.loss_render is None:
            return {}
        return dict(loss_height_regression=self.loss_render(outputs['height'], gt_height,
                                                            gt_mask))
