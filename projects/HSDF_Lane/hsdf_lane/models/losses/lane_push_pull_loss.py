# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Discriminative push-pull loss on lane instance embeddings (supplement eqs. S5-S7)."""
from typing import Optional

import torch
from torch import Tensor, nn

from ...registry import MODELS

REDUCTIONS = ('image', 'batch')


@MODELS.register_module()
class LanePushPullLoss(nn.Module):
    """Pull pixel embeddings to their lane centre, push the centres of different lanes apart.

    For every image, every instance id ``c > 0`` present in the image (``ignore_index`` excluded)
    gets a centre ``mu_c`` = mean embedding of its pixels. With ``h(d) = d ** 2``
    (``squared=True``, the paper's eqs. S5-S6, default) or ``h(d) = d`` (official):

    * pull item of instance ``c``: ``mean_{i in c} h(max(||e_i - mu_c|| - pull_margin, 0))``;
    * push item of an ordered pair ``(a, b)``, ``a != b``, of instances **of the same image**:
      ``h(max(push_margin - ||mu_a - mu_b||, 0))``.

    The items are averaged in one of two ways (``reduction``):

    * ``'image'`` (the paper's eq. S7, default): per image, the pull items are averaged over the
      N lanes of the image and the push items over its N (N - 1) ordered pairs,
      ``L_img = mean(pull items) + mean(push items)``; the loss is the mean of ``L_img`` over the
      B images of the batch. An empty mean is 0: an image with one lane has no push term, an
      image without lanes contributes 0 (and still counts in B).
    * ``'batch'`` (official): both means over all items of the batch, so an image with more
      lanes weighs more. Identical to ``'image'`` for one image.

    The loss is ``loss_weight * (pull_weight * pull + push_weight * push)``. No lane pixel in the
    batch -> an exact zero that keeps the graph.

    Official vs paper: the official ``NDPushPullLoss(margin_var=1, margin_dist=5)`` is **not
    squared**, averages over the batch and hinges the centre distance at
    ``2 * margin_dist = 10``, so the official loss is ``squared=False, reduction='batch',
    pull_margin=1, push_margin=10``. The paper (eqs. S5-S7) writes
    ``max(0, ||e - mu|| - delta_v)^2`` and ``max(0, delta_d - ||mu_a - mu_b||)^2`` averaged per
    image, i.e. ``squared=True, reduction='image', pull_margin=delta_v, push_margin=delta_d``
    (the defaults). The paper gives no delta values; the defaults keep the official hinge
    distances 1 and 10 (the post-processing clusters with margin 6.5, which needs centres more
    than 6.5 apart).

    The computation is vectorised over the whole batch (``torch.unique`` + ``index_add_``), with
    no Python loop over pixels, instances or images.

    Args:
        pull_margin (float): ``delta_v``, the hinge of the pull term. Defaults to 1.0.
        push_margin (float): the centre distance below which centres are pushed. Defaults to
            10.0 (official ``2 * delta_d``).
        squared (bool): square the hinges (the paper's eqs. S5-S6). Defaults to True; the
            official code uses False.
        reduction (str): ``'image'`` (the paper's eq. S7) or ``'batch'`` (official), see above.
            Defaults to ``'image'``.
        pull_weight (float): factor on the pull term. Defaults to 1.0.
        push_weight (float): factor on the push term. Defaults to 1.0.
        ignore_index (int, optional): instance id excluded from the loss. Defaults to None.
        loss_weight (float): factor on the whole loss (lambda_emb = 1 in BEV, 0.5 in 2D).
            Defaults to 1.0.
    """

    def __init__(self,
                 pull_margin: float = 1.0,
                 push_margin: float = 10.0,
                 squared: bool = True,
                 reduction: str = 'image',
                 pull_weight: float = 1.0,
                 push_weight: float = 1.0,
                 ignore_index: Optional[int] = None,
                 loss_weight: float = 1.0) -> None:
        super().__init__()
        if pull_margin < 0 or push_margin < 0:
            raise ValueError(f'LanePushPullLoss: pull_margin ({pull_margin}) and push_margin '
                             f'({push_margin}) must be >= 0')
        if reduction not in REDUCTIONS:
            raise ValueError(f'LanePushPullLoss: reduction must be one of {REDUCTIONS}, got '
                             f'{reduction!r}')
        self.pull_margin = float(pull_margin)
        self.push_margin = float(push_margin)
        self.squared = bool(squared)
        self.reduction = reduction
        self.pull_weight = float(pull_weight)
        self.push_weight = float(push_weight)
        self.ignore_index = ignore_index
        self.loss_weight = float(loss_weight)

    def _hinge(self, value: Tensor) -> Tensor:
        value = value.clamp(min=0)
        return value * value if self.squared else value

    def _mean(self, items: Tensor, image: Tensor, batch: int) -> Tensor:
        """Mean of the (M,) ``items`` over the batch (``'batch'``) or per image, then over the
        ``batch`` images (``'image'``); ``image`` (M,) is the image index of every item."""
        if items.numel() == 0:
            return items.new_zeros(())
        if self.reduction == 'batch':
            return items.mean()
        per_image = items.new_zeros(batch).index_add_(0, image, items)
        count = items.new_zeros(batch).index_add_(0, image, torch.ones_like(items))
        return (per_image / count.clamp(min=1.0)).mean()

    def forward(self, embedding: Tensor, instance: Tensor) -> Tensor:
        """Compute the weighted loss.

        Args:
            embedding (Tensor): (B, D, H, W) pixel embeddings.
            instance (Tensor): (B, 1, H, W) or (B, H, W) integer instance ids, 0 = background.

        Returns:
            Tensor: scalar loss, already multiplied by ``loss_weight``.
        """
        if embedding.dim() != 4:
            raise ValueError(f'LanePushPullLoss: embedding must be (B, D, H, W), got '
                             f'{tuple(embedding.shape)}')
        batch, dim = embedding.shape[:2]
        if instance.numel() != batch * embedding.shape[2] * embedding.shape[3]:
            raise ValueError(f'LanePushPullLoss: instance {tuple(instance.shape)} does not match '
                             f'embedding {tuple(embedding.shape)} (expected (B, 1, H, W))')
        ids = instance.reshape(batch, -1).long()
        valid = ids > 0
        if self.ignore_index is not None:
            valid &= ids != self.ignore_index
        if not bool(valid.any()):
            return embedding.sum() * 0.0
        emb = embedding.float().flatten(2).transpose(1, 2)
        batch_idx, pixel_idx = valid.nonzero(as_tuple=True)
        pixel_emb = emb[batch_idx, pixel_idx]
        lane_ids = ids[batch_idx, pixel_idx]
        id_stride = int(lane_ids.max()) + 1
        keys = batch_idx * id_stride + lane_ids
        instance_keys, inverse = torch.unique(keys, return_inverse=True)
        num_instances = instance_keys.numel()
        counts = pixel_emb.new_zeros(num_instances).index_add_(0, inverse,
                                                               pixel_emb.new_ones(inverse.numel()))
        centres = pixel_emb.new_zeros(num_instances, dim).index_add_(0, inverse, pixel_emb)
        centres = centres / counts[:, None]
        instance_image = instance_keys // id_stride

        pull_dist = torch.linalg.vector_norm(pixel_emb - centres[inverse], dim=1)
        pull_sum = counts.new_zeros(num_instances).index_add_(
            0, inverse, self._hinge(pull_dist - self.pull_margin))
        pull = self._mean(pull_sum / counts, instance_image, batch)

        same_image = instance_image[:, None] == instance_image[None, :]
        same_image.fill_diagonal_(False)
        first, second = same_image.nonzero(as_tuple=True)
        push_dist = torch.linalg.vector_norm(centres[first] - centres[second], dim=1)
        push = self._mean(self._hinge(self.push_margin - push_dist), instance_image[first], batch)
        return self.loss_weight * (self.pull_weight * pull + self.push_weight * push)
