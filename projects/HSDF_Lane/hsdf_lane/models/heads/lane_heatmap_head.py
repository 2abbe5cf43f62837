# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Lane existence heatmap predicted from the rendered HSDF feature (paper Sec. LSPE, eq. S13)."""
from typing import Dict, Optional

from mmcv.cnn import ConvModule
from mmengine.model import BaseModule
from torch import Tensor, nn

from ...registry import MODELS
from ..layers._gradient_scale import scale_gradient


@MODELS.register_module()
class LaneHeatmapHead(BaseModule):
    """Lightweight CNN that predicts the lane heatmap ``M`` in [0, 1] from the HSDF feature.

    Architecture (docs/paper_vs_official.md "Heads"): Conv3x3(C -> ``feat_channels``, no bias),
    BN, ReLU, Conv1x1(``feat_channels`` -> 1, bias), Sigmoid. With ``feat_channels=256`` it has
    2,360,065 parameters at C=1024 and 590,593 at C=256.

    The loss is the CenterNet Gaussian focal loss of eq. S13, by default mmdet's
    ``GaussianFocalLoss`` with alpha=2 (the paper's alpha) and gamma=4 (the paper's beta):
    positives are the cells whose target is exactly 1, negatives all others weighted by
    ``(1 - target)^4``, and the sum is divided by ``max(num_pos, 1)``. The prediction is clamped to
    ``[prob_clamp, 1 - prob_clamp]`` before the loss, as the official code does.

    Args:
        in_channels (int): channels C of the input BEV feature.
        feat_channels (int): channels of the hidden 3x3 conv. Defaults to 256.
        grad_scale (float): factor applied to the gradient flowing back into the input feature
            (the forward pass is unchanged). The official code uses 0.2; the paper describes
            none, i.e. 1.0. Defaults to 1.0.
        prob_clamp (float): the probability is clamped to ``[prob_clamp, 1 - prob_clamp]`` inside
            :meth:`loss`. Defaults to 1e-6.
        loss_heatmap (dict): config of the heatmap loss; it must accept
            ``(pred, target, avg_factor=...)``. Defaults to
            ``dict(type='mmdet.GaussianFocalLoss', alpha=2.0, gamma=4.0, loss_weight=5.0)``
            (paper lambda_hm = 5).
        norm_cfg (dict): norm layer after the 3x3 conv. Defaults to ``dict(type='BN')``.
        init_cfg (dict, optional): mmengine init config. Defaults to None (PyTorch init).
    """

    def __init__(self,
                 in_channels: int,
                 feat_channels: int = 256,
                 grad_scale: float = 1.0,
                 prob_clamp: float = 1e-6,
                 loss_heatmap: Optional[dict] = None,
                 norm_cfg: Optional[dict] = None,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if in_channels <= 0 or feat_channels <= 0:
            raise ValueError(f'LaneHeatmapHead: in_channels ({in_channels}) and feat_channels '
                             f'({feat_channels}) must be positive')
        if grad_scale < 0:
            raise ValueError(f'LaneHeatmapHead: grad_scale must be >= 0, got {grad_scale}')
        if not 0 <= prob_clamp < 0.5:
            raise ValueError(f'LaneHeatmapHead: prob_clamp must be in [0, 0.5), got {prob_clamp}')
        if loss_heatmap is None:
            loss_heatmap = dict(type='mmdet.GaussianFocalLoss',
                                alpha=2.0,
                                gamma=4.0,
                                loss_weight=5.0)
        if norm_cfg is None:
            norm_cfg = dict(type='BN')
        self.in_channels = in_channels
        self.grad_scale = float(grad_scale)
        self.prob_clamp = float(prob_clamp)
        self.hidden_conv = ConvModule(in_channels,
                                      feat_channels,
                                      kernel_size=3,
                                      padding=1,
                                      bias=False,
                                      norm_cfg=norm_cfg,
                                      act_cfg=dict(type='ReLU', inplace=True))
        self.heatmap_conv = nn.Conv2d(feat_channels, 1, kernel_size=1, bias=True)
        self.loss_heatmap = MODELS.build(loss_heatmap)

    def forward(self, bev_feat: Tensor) -> Tensor:
        """Predict the lane heatmap.

        Args:
            bev_feat (Tensor): (B, C, H, W) rendered HSDF feature.

        Returns:
            Tensor: (B, 1, H, W) lane existence probabilities (after the sigmoid).
        """
        if bev_feat.dim() != 4 or bev_feat.shape[1] != self.in_channels:
            raise ValueError(f'LaneHeatmapHead.forward: bev_feat must have shape '
                             f'(B, {self.in_channels}, H, W), got {tuple(bev_feat.shape)}')
        bev_feat = scale_gradient(bev_feat, self.grad_scale)
        return self.heatmap_conv(self.hidden_conv(bev_feat)).sigmoid()

    def loss(self, heatmap: Tensor, target: Tensor) -> Dict[str, Tensor]:
        """Gaussian focal loss between the predicted and the target heatmap (eq. S13).

        Args:
            heatmap (Tensor): (B, 1, H, W) predicted probabilities from :meth:`forward`.
            target (Tensor): (B, 1, H, W) Gaussian target in [0, 1], exactly 1 on lane cells.

        Returns:
            dict[str, Tensor]: ``loss_heatmap``, a scalar already multiplied by the loss weight.
        """
        if heatmap.shape != target.shape or heatmap.dim() != 4 or heatmap.shape[1] != 1:
            raise ValueError(f'LaneHeatmapHead.loss: heatmap and target must both have shape '
                             f'(B, 1, H, W), got {tuple(heatmap.shape)} and '
                             f'{tuple(target.shape)}')
        pred = heatmap.float().clamp(self.prob_clamp, 1.0 - self.prob_clamp)
        target = target.to(pred)
        avg_factor = target.eq(1).sum().clamp(min=1).to(pred)
        loss = self.loss_heatmap(pred, target, avg_factor=avg_factor)
        return dict(loss_heatmap=loss)
