# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Height-gradient loss: the rendered map's change from cell to cell against the GT's.

Not part of the paper (which supervises the height values only, eq. S9). It is an option for
the study of the flattened heights in ``docs/cpu_demo.md``: a model that predicts a quarter of
the true rise of the road is penalised by :class:`HSDFRenderLoss` only in proportion to its
height error, which is small close to the camera; this term compares the slopes directly.
"""
from mmdet.models.losses.smooth_l1_loss import smooth_l1_loss
from torch import Tensor, nn

from ...registry import MODELS


@MODELS.register_module()
class HeightGradientLoss(nn.Module):
    """Smooth L1 between forward differences of the predicted and the GT height map.

    For both BEV axes, the difference of every pair of neighbouring cells that are both valid
    in the GT: ``sum(SmoothL1(dH - dH_gt)) / max(number of pairs, 1)`` over the pairs of both
    axes together.

    Args:
        beta (float): Smooth L1 transition point (> 0) in metres per cell (neighbouring heights
            differ by a few centimetres, so a small beta makes it nearly L1). Defaults to 0.01.
        loss_weight (float): weight of the loss. Defaults to 1.0.
    """

    def __init__(self, beta: float = 0.01, loss_weight: float = 1.0) -> None:
        super().__init__()
        if beta <= 0:
            raise ValueError(f'beta must be > 0, got {beta}')
        self.beta = beta
        self.loss_weight = loss_weight

    def forward(self, height: Tensor, gt_height: Tensor, gt_mask: Tensor) -> Tensor:
        """Compute the loss.

        Args:
            height (Tensor): (B, 1, H, W) predicted height map.
            gt_height (Tensor): (B, 1, H, W) its ground truth.
            gt_mask (Tensor): (B, 1, H, W) valid GT cells (0/1 or bool); a pair counts when
                both of its cells are valid.

        Returns:
            Tensor: scalar loss, the mean over the valid pairs of both axes.
        """
        height, gt_height, mask = height.float(), gt_height.float(), gt_mask.float()
        total = height.new_zeros(())
        pairs = height.new_zeros(())
        for dim in (2, 3):  # an axis of one cell gives empty slices: no pairs
            upper = tuple(slice(1, None) if axis == dim else slice(None) for axis in range(4))
            lower = tuple(slice(None, -1) if axis == dim else slice(None) for axis in range(4))
            pair_mask = mask[upper] * mask[lower]
            total = total + smooth_l1_loss(height[upper] - height[lower],
                                           gt_height[upper] - gt_height[lower],
                                           weight=pair_mask, beta=self.beta, reduction='sum')
            pairs = pairs + pair_mask.sum()
        return self.loss_weight * total / pairs.clamp(min=1.0)
