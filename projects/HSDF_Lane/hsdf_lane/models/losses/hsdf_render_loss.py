# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""L_render: Smooth L1 between the rendered height map and the GT over valid cells (eq. S9)."""
from mmdet.models.losses.smooth_l1_loss import smooth_l1_loss
from torch import Tensor, nn

from ...registry import MODELS


@MODELS.register_module()
class HSDFRenderLoss(nn.Module):
    """``sum(M * SmoothL1(H - H_gt)) / max(sum(M), 1)``.

    Args:
        beta (float): Smooth L1 transition point. Defaults to 1.0.
        loss_weight (float): weight of the loss (paper: lambda_geo = 10). Defaults to 1.0.
    """

    def __init__(self, beta: float = 1.0, loss_weight: float = 1.0) -> None:
        super().__init__()
        self.beta = beta
        self.loss_weight = loss_weight

    def forward(self, height: Tensor, gt_height: Tensor, gt_mask: Tensor) -> Tensor:
        """Compute the loss.

        Args:
            height (Tensor): (B, 1, H, W) rendered height map.
            gt_height (Tensor): (B, 1, H, W) ground-truth height.
            gt_mask (Tensor): (B, 1, H, W) valid GT cells.

        Returns:
            Tensor: scalar loss.
        """
        mask = gt_mask.float()
        loss = smooth_l1_loss(height.float(), gt_height.float(), weight=mask, beta=self.beta,
                              reduction='mean', avg_factor=mask.sum().clamp(min=1.0))
        return self.loss_weight * loss
