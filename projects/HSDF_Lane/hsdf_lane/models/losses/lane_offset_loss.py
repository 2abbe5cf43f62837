# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Lateral sub-cell offset loss: BCE on the lane cells (paper eq. S L_off, OFFICIAL 2)."""
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ...registry import MODELS

_NORMALIZE_MODES = ('all_pixels', 'lane_pixels')


@MODELS.register_module()
class LaneOffsetLoss(nn.Module):
    """``loss_weight * sum(m * BCE(sigmoid(pred), t)) / N`` with a lane mask ``m``.

    ``t`` in [0, 1] is the lane's lateral position inside its cell (0 = left edge, 1 = right
    edge), ``m`` the binary lane segmentation target. ``N`` depends on ``normalize``:

    * ``'all_pixels'`` (official): ``N = B * H * W``, i.e.
      ``F.binary_cross_entropy_with_logits(pred, t, weight=m)`` with mean reduction. The lane
      cells are a small fraction of the map, which is why the official weight is as large as 60.
    * ``'lane_pixels'`` (the paper's eq. S4, the default): ``N = sum(m)`` (at least 1, so a map
      without lanes gives 0).

    Args:
        normalize (str): ``'lane_pixels'`` (paper) or ``'all_pixels'`` (official). Defaults to
            ``'lane_pixels'``.
        loss_weight (float): factor on the loss (lambda_off = 60). Defaults to 1.0.
    """

    def __init__(self, normalize: str = 'lane_pixels', loss_weight: float = 1.0) -> None:
        super().__init__()
        if normalize not in _NORMALIZE_MODES:
            raise ValueError(f'LaneOffsetLoss: normalize must be one of {_NORMALIZE_MODES}, '
                             f'got {normalize!r}')
        self.normalize = normalize
        self.loss_weight = float(loss_weight)

    def forward(self, pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
        """Compute the weighted loss.

        Args:
            pred (Tensor): (B, 1, H, W) offset logits.
            target (Tensor): (B, 1, H, W) offset target in [0, 1].
            mask (Tensor): (B, 1, H, W) lane mask (the segmentation target), 0 or 1.

        Returns:
            Tensor: scalar loss, already multiplied by ``loss_weight``.
        """
        if pred.shape != target.shape or pred.shape != mask.shape:
            raise ValueError(f'LaneOffsetLoss: pred {tuple(pred.shape)}, target '
                             f'{tuple(target.shape)} and mask {tuple(mask.shape)} must have the '
                             'same shape')
        if pred.dtype in (torch.float16, torch.bfloat16):
            pred = pred.float()
        target = target.to(pred.dtype)
        mask = mask.to(pred.dtype)
        per_pixel = F.binary_cross_entropy_with_logits(pred, target, reduction='none') * mask
        if self.normalize == 'all_pixels':
            denominator = per_pixel.new_tensor(float(per_pixel.numel()))
        else:
            denominator = mask.sum().clamp(min=1.0)
        return self.loss_weight * per_pixel.sum() / denominator
