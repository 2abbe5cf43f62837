# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""L_hsdf: Smooth L1 of the predicted HSDF against ``z_k - H_gt`` over valid samples (eq. S10)."""
from mmdet.models.losses.smooth_l1_loss import smooth_l1_loss
from torch import Tensor, nn

from ...registry import MODELS


@MODELS.register_module()
class HSDFFieldLoss(nn.Module):
    """Per-sample supervision of the distance field.

    The mask ``M_s`` is the GT height mask of the cell times the sample's validity
    (non-padding slot); the loss is ``sum(M_s * SmoothL1(s - (z - H_gt))) / max(sum(M_s), 1)``.

    Args:
        beta (float): Smooth L1 transition point. Defaults to 1.0.
        loss_weight (float): weight of the loss (paper: lambda_geo = 10). Defaults to 1.0.
    """

    def __init__(self, beta: float = 1.0, loss_weight: float = 1.0) -> None:
        super().__init__()
        self.beta = beta
        self.loss_weight = loss_weight

    def forward(self, hsdf: Tensor, z: Tensor, sample_mask: Tensor, gt_height: Tensor,
                gt_mask: Tensor) -> Tensor:
        """Compute the loss.

        Args:
            hsdf (Tensor): (B, N, H, W) predicted s.
            z (Tensor): (N, H, W) sample heights.
            sample_mask (Tensor): (N, H, W) bool valid slots.
            gt_height (Tensor): (B, 1, H, W) ground-truth height.
            gt_mask (Tensor): (B, 1, H, W) valid GT cells.

        Returns:
            Tensor: scalar loss.
        """
        target = z[None].float() - gt_height.float()  # (B, N, H, W) by broadcasting
        mask = gt_mask.float() * sample_mask[None].float()
        loss = smooth_l1_loss(hsdf.float(), target, weight=mask, beta=self.beta,
                              reduction='mean', avg_factor=mask.sum().clamp(min=1.0))
        return self.loss_weight * loss
