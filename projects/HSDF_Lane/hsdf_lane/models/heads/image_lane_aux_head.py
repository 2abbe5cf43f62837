# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Auxiliary 2D lane head on the image feature (L_2d, supplement eq. S8), training only."""
from typing import Dict, Optional, Sequence

import torch.nn.functional as F
from mmengine.model import BaseModule
from torch import Tensor

from ...registry import MODELS
from .lane_head_blocks import LaneMultiBranchHead, LaneResidualBlock, check_keys

_OUTPUT_KEYS = ('seg', 'embedding')
_TARGET_KEYS = ('seg', 'instance')


@MODELS.register_module()
class ImageLaneAuxHead(BaseModule):
    """The official ``LaneHeadResidual_Instance`` (docs/paper_vs_official.md "Heads").

    Architecture, for a (B, C, h, w) image feature: nearest x2 upsample, residual block
    C -> 64 -> 128 (1x1 shortcut), nearest x2 upsample, residual block 128 -> 64 -> 32 (1x1
    shortcut), nearest resize to ``output_size``, residual block 32 -> 16 -> 32 (identity
    shortcut); then a neck 32 -> 128 -> 32 and two branches 32 -> 128 -> 64 -> k: ``seg`` (k=1
    logit) and ``embedding`` (k=``embedding_channels``). Every residual body has a Dropout2d.

    With ``embedding_channels=2`` the head has 1,198,659 parameters at C=1024 and 657,987 at
    C=256, as the official model. ``channels=(narrow, wide)`` scales the widths written 64 / 128
    above (official (64, 128)): the first two residual blocks C -> narrow -> wide and
    wide -> narrow -> 32, the neck 32 -> wide -> 32 and the branches 32 -> wide -> narrow -> k.

    Args:
        in_channels (int): channels C of the image feature.
        output_size (tuple[int, int]): (height, width) of the predicted maps; it must equal the
            size of the 2D targets. Defaults to (144, 256), the official OpenLane value.
        embedding_channels (int): embedding dimension. Defaults to 2 (official).
        channels (Sequence[int]): (narrow, wide) widths, see above. Defaults to (64, 128)
            (official). The head runs at the full ``output_size``, so on a CPU it can cost more
            than the rest of a small model; narrower widths make it cheaper (measured for the
            CPU demo in docs/cpu_demo.md).
        upsample_scales (tuple[float, float]): nearest upsampling factors before the first and
            the second residual block. Defaults to (2.0, 2.0), the official head. A scale of 1
            skips that upsampling; a small model whose feature is already near ``output_size``
            uses e.g. (2.0, 1.0) so its second block does not run at 4x the output resolution
            only to be resized down.
        dropout (float): Dropout2d probability in the residual blocks. Defaults to 0.2.
        norm_cfg (dict, optional): norm layer config; None means BN.
        loss_seg (dict, optional): segmentation loss config, called as
            ``loss(seg_logits, seg_target)``. Defaults to the paper's
            ``dict(type='LaneSegLoss', pos_weight=1.0, loss_weight=3.0)`` (plain BCE + IoU,
            supplement eqs. S1-S3 and S8; the official code uses ``pos_weight=10.0``).
        loss_embedding (dict, optional): embedding loss config, called as
            ``loss(embedding, instance)``. Defaults to the paper's
            ``dict(type='LanePushPullLoss', pull_margin=1.0, push_margin=10.0, squared=True,
            reduction='image', loss_weight=0.5)`` (eqs. S5-S7; official: ``squared=False``,
            ``reduction='batch'``).
        init_cfg (dict, optional): mmengine init config. Defaults to None: the official
            initialisation (Kaiming-normal fan_out convs, BN 1 / 0) is applied at construction.
    """

    def __init__(self,
                 in_channels: int,
                 output_size: Sequence[int] = (144, 256),
                 embedding_channels: int = 2,
                 channels: Sequence[int] = (64, 128),
                 upsample_scales: Sequence[float] = (2.0, 2.0),
                 dropout: float = 0.2,
                 norm_cfg: Optional[dict] = None,
                 loss_seg: Optional[dict] = None,
                 loss_embedding: Optional[dict] = None,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if in_channels <= 0 or embedding_channels <= 0:
            raise ValueError(f'ImageLaneAuxHead: in_channels ({in_channels}) and '
                             f'embedding_channels ({embedding_channels}) must be positive')
        if len(output_size) != 2 or min(output_size) <= 0:
            raise ValueError(f'ImageLaneAuxHead: output_size must be a positive (height, width), '
                             f'got {output_size}')
        if loss_seg is None:
            loss_seg = dict(type='LaneSegLoss', pos_weight=1.0, loss_weight=3.0)
        if loss_embedding is None:
            loss_embedding = dict(type='LanePushPullLoss',
                                  pull_margin=1.0,
                                  push_margin=10.0,
                                  squared=True,
                                  reduction='image',
                                  loss_weight=0.5)
        if len(upsample_scales) != 2 or min(upsample_scales) < 1:
            raise ValueError(f'ImageLaneAuxHead: upsample_scales must be two factors >= 1, got '
                             f'{upsample_scales}')
        self.upsample_scales = (float(upsample_scales[0]), float(upsample_scales[1]))
        self.in_channels = in_channels
        self.output_size = (int(output_size[0]), int(output_size[1]))
        if len(channels) != 2 or min(channels) <= 0:
            raise ValueError(f'ImageLaneAuxHead: channels must be two positive ints (narrow, '
                             f'wide), got {channels}')
        narrow, wide = (int(c) for c in channels)
        self.lift_block = LaneResidualBlock(in_channels, narrow, wide, dropout, norm_cfg)
        self.reduce_block = LaneResidualBlock(wide, narrow, 32, dropout, norm_cfg)
        self.refine_block = LaneResidualBlock(32, 16, 32, dropout, norm_cfg)
        self.branches = LaneMultiBranchHead(32,
                                            dict(seg=1, embedding=embedding_channels),
                                            neck_channels=wide,
                                            hidden_channels=(wide, narrow),
                                            norm_cfg=norm_cfg)
        self.loss_seg = MODELS.build(loss_seg)
        self.loss_embedding = MODELS.build(loss_embedding)

    def forward(self, feat: Tensor) -> Dict[str, Tensor]:
        """Predict the 2D lane maps.

        Args:
            feat (Tensor): (B, C, h, w) image feature.

        Returns:
            dict[str, Tensor]: ``seg`` (B, 1, *output_size) logits and ``embedding``
            (B, embedding_channels, *output_size).
        """
        if feat.dim() != 4 or feat.shape[1] != self.in_channels:
            raise ValueError(f'ImageLaneAuxHead.forward: feat must have shape '
                             f'(B, {self.in_channels}, h, w), got {tuple(feat.shape)}')
        x = self.lift_block(_upsample(feat, self.upsample_scales[0]))
        x = self.reduce_block(_upsample(x, self.upsample_scales[1]))
        if tuple(x.shape[-2:]) != self.output_size:
            x = F.interpolate(x, size=self.output_size, mode='nearest')
        x = self.refine_block(x)
        return self.branches(x)

    def loss(self, outputs: Dict[str, Tensor], targets: Dict[str, Tensor]) -> Dict[str, Tensor]:
        """Weighted 2D auxiliary losses.

        Args:
            outputs (dict[str, Tensor]): the output of :meth:`forward`.
            targets (dict[str, Tensor]): ``seg`` (B, 1, *output_size) binary lane mask and
                ``instance`` (B, 1, *output_size) integer lane ids (0 = background).

        Returns:
            dict[str, Tensor]: scalar ``loss_2d_seg`` and ``loss_2d_embedding``, each already
            multiplied by its loss weight.
        """
        check_keys('ImageLaneAuxHead.loss', 'outputs', outputs, _OUTPUT_KEYS)
        check_keys('ImageLaneAuxHead.loss', 'targets', targets, _TARGET_KEYS)
        return dict(loss_2d_seg=self.loss_seg(outputs['seg'], targets['seg']),
                    loss_2d_embedding=self.loss_embedding(outputs['embedding'],
                                                          targets['instance']))


def _upsample(feat: Tensor, scale: float) -> Tensor:
    """Nearest upsampling of a (B, C, h, w) map by ``scale`` (identity for 1)."""
    if scale == 1.0:
        return feat
    return F.interpolate(feat, scale_factor=scale, mode='nearest')
