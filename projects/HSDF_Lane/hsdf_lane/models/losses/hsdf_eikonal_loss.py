# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""L_eik: the height-directional eikonal regularisation (paper eq. 10 / supplement eq. S12).

For adjacent valid samples ``k, k+1`` of a valid GT cell,
``g_k = (s_{k+1} - s_k) / (z_{k+1} - z_k)`` and the penalty is ``|g_k - 1|``: only
``ds/dz = 1`` is constrained, not a 3-D gradient norm.

Normalisation (``reduction``):

* ``'cell_mean'`` (supplement eq. S12): the sum over pairs divided by the number of valid GT cells.
* ``'pair_mean'`` (official code, docs/paper_vs_official.md): the mean over valid pairs.

Pairs closer than ``min_dz`` (official 0.01 m) are ignored, which only removes clamped padding
pairs of the fixed-spacing placement.
"""
from torch import Tensor, nn

from ...registry import MODELS

REDUCTIONS = ('cell_mean', 'pair_mean')


@MODELS.register_module()
class HSDFEikonalLoss(nn.Module):
    """Finite-difference eikonal loss along the vertical samples.

    Args:
        reduction (str): ``'cell_mean'`` (paper) or ``'pair_mean'`` (official).
            Defaults to ``'cell_mean'``.
        min_dz (float): minimum spacing of a counted pair in metres. Defaults to 0.01.
        loss_weight (float): weight (paper: lambda_geo * lambda_eik = 10 * 0.1).
            Defaults to 1.0.
    """

    def __init__(self, reduction: str = 'cell_mean', min_dz: float = 0.01,
                 loss_weight: float = 1.0) -> None:
        super().__init__()
        if reduction not in REDUCTIONS:
            raise ValueError(f'reduction must be one of {REDUCTIONS}, got {reduction!r}')
        self.reduction = reduction
        self.min_dz = min_dz
        self.loss_weight = loss_weight

    def forward(self, hsdf: Tensor, z: Tensor, sample_mask: Tensor, gt_mask: Tensor) -> Tensor:
        """Compute the loss.

        Args:
            hsdf (Tensor): (B, N, H, W) predicted s.
            z (Tensor): (N, H, W) sample heights (increasing along N).
            sample_mask (Tensor): (N, H, W) bool valid slots.
            gt_mask (Tensor): (B, 1, H, W) valid GT cells.

        Returns:
            Tensor: scalar loss.
        """
        hsdf = hsdf.float()
        dz = (z[1:] - z[:-1]).float()  # (N - 1, H, W)
        pair_ok = sample_mask[1:] & sample_mask[:-1] & (dz > self.min_dz)
        mask = pair_ok[None].float() * gt_mask.float()  # (B, N - 1, H, W)
        gradient = (hsdf[:, 1:] - hsdf[:, :-1]) / dz.clamp(min=1e-4)
        total = ((gradient - 1).abs() * mask).sum()
        if self.reduction == 'pair_mean':
            count = mask.sum()
        else:
            count = gt_mask.float().sum()
        return self.loss_weight * total / count.clamp(min=1.0)
