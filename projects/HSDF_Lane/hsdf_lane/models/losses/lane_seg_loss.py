# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Lane segmentation loss: BCE-with-logits plus a soft IoU loss (paper eq. S, OFFICIAL 2)."""
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ...registry import MODELS


@MODELS.register_module()
class LaneSegLoss(nn.Module):
    """``loss_weight * (BCE(pred, target; pos_weight) + IoU(sigmoid(pred), target))``.

    * BCE: ``-mean(pos_weight * t * log p + (1 - t) * log(1 - p))`` over **all** pixels of the
      batch, computed from the logits (``F.binary_cross_entropy_with_logits``, whose ``pos_weight``
      is exactly the official ``nn.BCEWithLogitsLoss(pos_weight=10)``).
    * IoU: ``1 - sum(p * t) / sum(p + t - p * t)`` with ``p = sigmoid(pred)``, the sums taken over
      the whole batch (not per image), as in the official code.

    The paper's eq. S1 (L_BCE) is plain BCE, i.e. ``pos_weight=1`` (the default); the official
    code uses ``pos_weight=10``. Half-precision logits are computed in fp32 (the IoU sums would
    overflow fp16 on large 2D maps).

    mmdet's ``CrossEntropyLoss(use_sigmoid=True)`` is not used: it has no IoU term, its sigmoid
    path exposes the positive weight only through ``class_weight`` (a per-class weight by name,
    passed on as ``pos_weight``) and it adds ignore-index masking that lane maps do not need.

    Args:
        pos_weight (float): weight of the positive (lane) term of the BCE. Defaults to 1.0
            (the paper's eq. S1); the official code uses 10.0.
        iou_weight (float): factor on the IoU term relative to the BCE. Defaults to 1.0.
        loss_weight (float): factor on the whole loss (lambda_seg = 5 for the BEV map, 3 for the
            2D map). Defaults to 1.0.
    """

    def __init__(self,
                 pos_weight: float = 1.0,
                 iou_weight: float = 1.0,
                 loss_weight: float = 1.0) -> None:
        super().__init__()
        if pos_weight <= 0:
            raise ValueError(f'LaneSegLoss: pos_weight must be > 0, got {pos_weight}')
        self.pos_weight = float(pos_weight)
        self.iou_weight = float(iou_weight)
        self.loss_weight = float(loss_weight)

    def forward(self, pred: Tensor, target: Tensor) -> Tensor:
        """Compute the weighted loss.

        Args:
            pred (Tensor): (B, 1, H, W) segmentation logits (any shape works, sums run over all).
            target (Tensor): binary target of the same shape (0 background, 1 lane).

        Returns:
            Tensor: scalar loss, already multiplied by ``loss_weight``.
        """
        if pred.shape != target.shape:
            raise ValueError(f'LaneSegLoss: pred {tuple(pred.shape)} and target '
                             f'{tuple(target.shape)} must have the same shape')
        pred = pred.float() if pred.dtype in (torch.float16, torch.bfloat16) else pred
        target = target.to(pred.dtype)
        pos_weight = pred.new_tensor(self.pos_weight)
        bce = F.binary_cross_entropy_with_logits(pred, target, pos_weight=pos_weight)
        prob = pred.sigmoid()
        intersection = (prob * target).sum()
        union = (prob + target - prob * target).sum()
        iou = 1.0 - intersection / union.clamp(min=torch.finfo(union.dtype).tiny)
        return self.loss_weight * (bce + self.iou_weight * iou)
