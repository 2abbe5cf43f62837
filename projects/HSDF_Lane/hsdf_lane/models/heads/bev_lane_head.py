# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""BEV lane head: lane segmentation, instance embedding and lateral offset on the BEV grid."""
from typing import Dict, Optional, Sequence

import torch.nn.functional as F
from mmengine.model import BaseModule
from torch import Tensor

from ...registry import MODELS
from .lane_head_blocks import LaneMultiBranchHead, LaneResidualBlock, check_keys

_OUTPUT_KEYS = ('seg', 'embedding', 'offset')
_TARGET_KEYS = ('seg', 'instance', 'offset')


@MODELS.register_module()
class BEVLaneHead(BaseModule):
    """The official ``LaneHeadResidual_Instance_with_offset_z`` (docs/paper_vs_official.md "Heads").

    Architecture, for a (B, C, H, W) BEV feature:

    1. (``upsample_first``) nearest x2 upsample to (2H, 2W);
    2. residual block C -> 64 -> 128 (1x1 shortcut with bias), Dropout2d in the body;
    3. (``upsample_first``) nearest resize back to (H, W);
    4. residual block 128 -> 64 -> 64 (1x1 shortcut with bias);
    5. shared neck 64 -> 128 -> 64 and three branches 64 -> 128 -> 64 -> k: ``seg`` (k=1 logit),
       ``embedding`` (k=``embedding_channels``) and ``offset`` (k=1 logit of the lateral position
       inside the cell). There is no z branch: lane heights come from the predicted height map.

    With ``embedding_channels=2`` the head has 1,507,908 parameters at C=1024 and 967,236 at
    C=256, as the official model.

    ``upsample_first=True`` reproduces the official head. The x2 upsample followed by the resize
    back to (H, W) is wasted compute inherited from BEV-LaneDet (whose BEV feature was smaller):
    the C-channel 3x3 conv runs on 4x the cells and the nearest resize then keeps only the cells of
    even row and column. It is not a no-op (a 3x3 conv on the nearest-upsampled map sees a smaller
    neighbourhood than at the native size), so ``upsample_first=False`` (same parameters, about 4x
    cheaper first block) is a different model and cannot reuse official weights as they are.

    Args:
        in_channels (int): channels C of the BEV feature.
        upsample_first (bool): apply the official x2 upsample / resize back. Defaults to True.
        embedding_channels (int): embedding dimension. Defaults to 2 (official).
        channels (Sequence[int]): (narrow, wide) widths of the blocks, official (64, 128): the
            residual blocks C -> narrow -> wide and wide -> narrow -> narrow, the neck
            narrow -> wide -> narrow and the branches narrow -> wide -> narrow -> k.
        dropout (float): Dropout2d probability in the residual blocks. Defaults to 0.2.
        norm_cfg (dict, optional): norm layer config; None means BN.
        loss_seg (dict, optional): segmentation loss config, called as
            ``loss(seg_logits, seg_target)``. Defaults to the paper's
            ``dict(type='LaneSegLoss', pos_weight=1.0, loss_weight=5.0)`` (plain BCE + IoU,
            supplement eqs. S1-S3; the official code uses ``pos_weight=10.0``).
        loss_embedding (dict, optional): embedding loss config, called as
            ``loss(embedding, instance)``. Defaults to the paper's
            ``dict(type='LanePushPullLoss', pull_margin=1.0, push_margin=10.0, squared=True,
            reduction='image', loss_weight=1.0)`` (eqs. S5-S7; official: ``squared=False``,
            ``reduction='batch'``).
        loss_offset (dict, optional): offset loss config, called as
            ``loss(offset_logits, offset_target, seg_target)``. Defaults to the paper's
            ``dict(type='LaneOffsetLoss', normalize='lane_pixels', loss_weight=60.0)``
            (averaged over the lane cells, eq. S4; official: ``'all_pixels'``).
        init_cfg (dict, optional): mmengine init config. Defaults to None: the official
            initialisation (Kaiming-normal fan_out convs, BN 1 / 0) is applied at construction.
    """

    def __init__(self,
                 in_channels: int,
                 upsample_first: bool = True,
                 embedding_channels: int = 2,
                 channels: Sequence[int] = (64, 128),
                 dropout: float = 0.2,
                 norm_cfg: Optional[dict] = None,
                 loss_seg: Optional[dict] = None,
                 loss_embedding: Optional[dict] = None,
                 loss_offset: Optional[dict] = None,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if in_channels <= 0 or embedding_channels <= 0:
            raise ValueError(f'BEVLaneHead: in_channels ({in_channels}) and embedding_channels '
                             f'({embedding_channels}) must be positive')
        if loss_seg is None:
            loss_seg = dict(type='LaneSegLoss', pos_weight=1.0, loss_weight=5.0)
        if loss_embedding is None:
            loss_embedding = dict(type='LanePushPullLoss',
                                  pull_margin=1.0,
                                  push_margin=10.0,
                                  squared=True,
                                  reduction='image',
                                  loss_weight=1.0)
        if loss_offset is None:
            loss_offset = dict(type='LaneOffsetLoss', normalize='lane_pixels', loss_weight=60.0)
        self.in_channels = in_channels
        self.upsample_first = bool(upsample_first)
        if len(channels) != 2 or min(channels) <= 0:
            raise ValueError(f'BEVLaneHead: channels must be two positive ints (narrow, wide), '
                             f'got {channels}')
        narrow, wide = (int(c) for c in channels)
        self.lift_block = LaneResidualBlock(in_channels, narrow, wide, dropout, norm_cfg)
        self.reduce_block = LaneResidualBlock(wide, narrow, narrow, dropout, norm_cfg)
        self.branches = LaneMultiBranchHead(narrow,
                                            dict(seg=1, embedding=embedding_channels, offset=1),
                                            neck_channels=wide,
                                            hidden_channels=(wide, narrow),
                                            norm_cfg=norm_cfg)
        self.loss_seg = MODELS.build(loss_seg)
        self.loss_embedding = MODELS.build(loss_embedding)
        self.loss_offset = MODELS.build(loss_offset)

    def forward(self, bev_feat: Tensor, inference: bool = False) -> Dict[str, Tensor]:
        """Predict the BEV lane maps.

        Args:
            bev_feat (Tensor): (B, C, H, W) BEV feature.
            inference (bool): eval-mode path: with ``upsample_first`` the first block runs
                as :meth:`LaneResidualBlock.forward_upsampled` (no 2H x 2W convolution,
                equal up to float rounding). Defaults to False.

        Returns:
            dict[str, Tensor]: ``seg`` (B, 1, H, W) logits, ``embedding``
            (B, embedding_channels, H, W), ``offset`` (B, 1, H, W) logits.
        """
        if bev_feat.dim() != 4 or bev_feat.shape[1] != self.in_channels:
            raise ValueError(f'BEVLaneHead.forward: bev_feat must have shape '
                             f'(B, {self.in_channels}, H, W), got {tuple(bev_feat.shape)}')
        if inference and self.upsample_first:
            return self.branches(self.reduce_block(self.lift_block.forward_upsampled(bev_feat)))
        size = bev_feat.shape[-2:]
        x = bev_feat
        if self.upsample_first:
            x = F.interpolate(x, scale_factor=2.0, mode='nearest')
        x = self.lift_block(x)
        if self.upsample_first:
            x = F.interpolate(x, size=size, mode='nearest')
        return self.branches(self.reduce_block(x))

    def loss(self, outputs: Dict[str, Tensor], targets: Dict[str, Tensor]) -> Dict[str, Tensor]:
        """Weighted BEV lane losses.

        Args:
            outputs (dict[str, Tensor]): the output of :meth:`forward`.
            targets (dict[str, Tensor]): ``seg`` (B, 1, H, W) binary lane mask, ``instance``
                (B, 1, H, W) integer lane ids (0 = background), ``offset`` (B, 1, H, W) lateral
                position in [0, 1] inside the cell.

        Returns:
            dict[str, Tensor]: scalar ``loss_bev_seg``, ``loss_bev_embedding`` and
            ``loss_bev_offset``, each already multiplied by its loss weight.
        """
        check_keys('BEVLaneHead.loss', 'outputs', outputs, _OUTPUT_KEYS)
        check_keys('BEVLaneHead.loss', 'targets', targets, _TARGET_KEYS)
        seg_target = targets['seg']
        return dict(loss_bev_seg=self.loss_seg(outputs['seg'], seg_target),
                    loss_bev_embedding=self.loss_embedding(outputs['embedding'],
                                                           targets['instance']),
                    loss_bev_offset=self.loss_offset(outputs['offset'], targets['offset'],
                                                     seg_target))
