# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Building blocks shared by :class:`BEVLaneHead` and :class:`ImageLaneAuxHead`.

Both heads of the BEV-LaneDet lineage (docs/paper_vs_official.md "Heads") are made of

* residual blocks ``ReLU(body(x) + shortcut(x))`` with
  ``body = Conv3x3(in -> mid) - BN - ReLU - Dropout2d - Conv3x3(mid -> out) - BN`` (no conv
  bias, the BN follows) and ``shortcut`` = identity when ``in == out`` else
  ``Conv1x1(in -> out)`` **with** bias, and
* a multi-branch instance-embedding head: a shared neck
  ``Conv3x3(in -> 128) - BN - ReLU - Conv3x3(128 -> in) - BN - ReLU`` and, per output, a branch
  ``Conv3x3(in -> 128) - BN - ReLU - Conv3x3(128 -> 64) - BN - ReLU - Conv3x3(64 -> k)`` whose last
  conv has a bias.

These bias flags are the ones that reproduce the official parameter counts exactly (1,507,908 /
967,236 for the BEV head at C = 1024 / 256, 1,198,659 / 657,987 for the 2D head).

Initialisation follows the official ``naive_init_module``: Kaiming-normal (fan_out, ReLU) for
every conv weight, BN weight 1 and bias 0. It is applied at construction (``ConvModule`` does it
itself; the plain convs are initialised here). The conv biases are set to 0, where the official
code leaves PyTorch's default uniform bias init.
"""
from typing import Dict, Iterable, Mapping, Optional, Sequence

import torch
import torch.nn.functional as F
from mmcv.cnn import ConvModule
from mmengine.model import kaiming_init
from torch import Tensor, nn

DEFAULT_NORM_CFG = dict(type='BN')


def check_keys(where: str, name: str, mapping: Mapping, keys: Iterable[str]) -> None:
    """Raise a ValueError naming the keys of ``keys`` missing from ``mapping``.

    Args:
        where (str): the calling method, for the message.
        name (str): the argument name, for the message.
        mapping (Mapping): the dict to check.
        keys (Iterable[str]): required keys.
    """
    missing = [key for key in keys if key not in mapping]
    if missing:
        raise ValueError(f'{where}: {name} is missing {missing} (has {sorted(mapping)})')


def conv_norm_act(in_channels: int,
                  out_channels: int,
                  norm_cfg: Optional[dict],
                  with_act: bool = True) -> ConvModule:
    """A bias-free 3x3 conv followed by a norm layer and (optionally) ReLU.

    Args:
        in_channels (int): input channels.
        out_channels (int): output channels.
        norm_cfg (dict, optional): norm layer config; None means ``dict(type='BN')``.
        with_act (bool): append a ReLU. Defaults to True.

    Returns:
        ConvModule: maps (B, in_channels, H, W) to (B, out_channels, H, W).
    """
    return ConvModule(in_channels,
                      out_channels,
                      kernel_size=3,
                      padding=1,
                      bias=False,
                      norm_cfg=norm_cfg if norm_cfg is not None else DEFAULT_NORM_CFG,
                      act_cfg=dict(type='ReLU', inplace=True) if with_act else None)


def plain_conv(in_channels: int, out_channels: int, kernel_size: int) -> nn.Conv2d:
    """A conv with bias and 'same' padding, Kaiming-normal (fan_out) weight and zero bias.

    Args:
        in_channels (int): input channels.
        out_channels (int): output channels.
        kernel_size (int): odd kernel size (1 or 3 here).

    Returns:
        nn.Conv2d: maps (B, in_channels, H, W) to (B, out_channels, H, W).
    """
    conv = nn.Conv2d(in_channels, out_channels, kernel_size, padding=kernel_size // 2, bias=True)
    kaiming_init(conv, mode='fan_out', nonlinearity='relu', distribution='normal', bias=0.0)
    return conv


class LaneResidualBlock(nn.Module):
    """``ReLU(body(x) + shortcut(x))``, the residual block of both lane heads.

    Args:
        in_channels (int): input channels.
        mid_channels (int): channels after the first 3x3 conv.
        out_channels (int): output channels.
        dropout (float): ``Dropout2d`` probability between the two convs. Defaults to 0.2.
        norm_cfg (dict, optional): norm layer config; None means BN.
    """

    def __init__(self,
                 in_channels: int,
                 mid_channels: int,
                 out_channels: int,
                 dropout: float = 0.2,
                 norm_cfg: Optional[dict] = None) -> None:
        super().__init__()
        self.body = nn.Sequential(
            conv_norm_act(in_channels, mid_channels, norm_cfg), nn.Dropout2d(dropout),
            conv_norm_act(mid_channels, out_channels, norm_cfg, with_act=False))
        if in_channels == out_channels:
            self.shortcut = nn.Identity()
        else:
            self.shortcut = plain_conv(in_channels, out_channels, kernel_size=1)
        self.relu = nn.ReLU(inplace=True)

    def forward(self, x: Tensor) -> Tensor:
        """Apply the block.

        Args:
            x (Tensor): (B, in_channels, H, W).

        Returns:
            Tensor: (B, out_channels, H, W).
        """
        return self.relu(self.body(x) + self.shortcut(x))


    def forward_upsampled(self, x: Tensor) -> Tensor:
        """``resize(block(upsample2x(x)), (H, W))`` without running on the 2H x 2W map (eval).

        The official BEV head upsamples x2 (nearest), runs this block and resizes back to
        (H, W) (nearest: the cells of even row and column). Written out (docs/deployment.md
        "Exact inference path"):

        * the first 3x3 conv on the upsampled map: every 2H x 2W output is a sum of the 9
          per-tap 1x1 products ``w[:, :, dy, dx] x`` taken at native resolution, so the 9
          products are computed once on the H x W map (9 x mid channels, a quarter of the
          multiply-adds) and summed per output phase;
        * the second 3x3 conv only at the kept (even) cells: a stride-2 conv;
        * the 1x1 shortcut commutes with the nearest upsample: it runs on ``x``.

        Dropout2d is the identity in eval mode. Equal to the upsample / block / resize
        formulation up to float rounding.

        Args:
            x (Tensor): (B, in_channels, H, W).

        Returns:
            Tensor: (B, out_channels, H, W).
        """
        if self.training:
            raise RuntimeError('LaneResidualBlock.forward_upsampled is the eval-mode path; '
                               'call model.eval() first')
        first, second = self.body[0], self.body[2]
        for module in (first, second):
            if tuple(module.order) != ('conv', 'norm', 'act') or module.conv.stride != (1, 1):
                raise ValueError('LaneResidualBlock.forward_upsampled needs conv-norm-act '
                                 'ConvModules with stride 1')
        weight = first.conv.weight  # (mid, in, 3, 3)
        mid = weight.shape[0]
        batch, _, height, width = x.shape
        # (B, H, W, C) rows: free for the channels-last BEV feature of the transformer
        rows = x.permute(0, 2, 3, 1).reshape(batch * height * width, -1)
        taps = torch.mm(rows, weight.permute(1, 2, 3, 0).reshape(-1, 9 * mid))
        taps = F.pad(taps.view(batch, height, width, 9 * mid), (0, 0, 1, 1, 1, 1))
        taps = taps.view(batch, height + 2, width + 2, 3, 3, mid)
        upsampled = x.new_empty(batch, height, 2, width, 2, mid)
        for row_phase in (0, 1):
            for col_phase in (0, 1):
                total = None
                for dy in range(3):
                    # output row 2i + row_phase, tap dy reads input row i + (phase + dy - 1) // 2
                    top = (row_phase + dy - 1) // 2 + 1
                    for dx in range(3):
                        left = (col_phase + dx - 1) // 2 + 1
                        tap = taps[:, top:top + height, left:left + width, dy, dx]
                        total = tap.clone() if total is None else total.add_(tap)
                upsampled[:, :, row_phase, :, col_phase] = total
        # (B, mid, 2H, 2W) as a channels-last view
        upsampled = upsampled.view(batch, 2 * height, 2 * width, mid).permute(0, 3, 1, 2)
        if first.conv.bias is not None:
            upsampled = upsampled + first.conv.bias.view(1, -1, 1, 1)
        if first.with_norm:
            upsampled = first.norm(upsampled)
        if first.with_activation:
            upsampled = first.activate(upsampled)
        body = F.conv2d(upsampled, second.conv.weight, second.conv.bias, stride=2, padding=1)
        if second.with_norm:
            body = second.norm(body)
        if second.with_activation:
            body = second.activate(body)
        if isinstance(self.shortcut, nn.Identity):
            shortcut = x
        else:
            conv = self.shortcut
            shortcut = F.linear(rows, conv.weight.flatten(1), conv.bias)  # the 1x1 conv
            shortcut = shortcut.view(batch, height, width, -1).permute(0, 3, 1, 2)
        return self.relu(body + shortcut).contiguous()


class LaneMultiBranchHead(nn.Module):
    """Shared neck plus one conv branch per named output (the official ``InstanceEmbedding*``).

    Args:
        in_channels (int): input channels (64 in the BEV head, 32 in the 2D head).
        branch_channels (dict[str, int]): output name -> number of output channels, e.g.
            ``dict(seg=1, embedding=2, offset=1)``. The order is kept.
        neck_channels (int): hidden channels of the neck. Defaults to 128.
        hidden_channels (tuple[int, int]): hidden channels of every branch. Defaults to (128, 64).
        norm_cfg (dict, optional): norm layer config; None means BN.
    """

    def __init__(self,
                 in_channels: int,
                 branch_channels: Dict[str, int],
                 neck_channels: int = 128,
                 hidden_channels: Sequence[int] = (128, 64),
                 norm_cfg: Optional[dict] = None) -> None:
        super().__init__()
        if len(hidden_channels) != 2:
            raise ValueError(f'LaneMultiBranchHead: hidden_channels must hold 2 ints, got '
                             f'{hidden_channels}')
        self.neck = nn.Sequential(conv_norm_act(in_channels, neck_channels, norm_cfg),
                                  conv_norm_act(neck_channels, in_channels, norm_cfg))
        first, second = hidden_channels
        self.branches = nn.ModuleDict({
            name:
            nn.Sequential(conv_norm_act(in_channels, first, norm_cfg),
                          conv_norm_act(first, second, norm_cfg),
                          plain_conv(second, out_channels, kernel_size=3))
            for name, out_channels in branch_channels.items()
        })

    def forward(self, x: Tensor) -> Dict[str, Tensor]:
        """Run the neck and every branch.

        Args:
            x (Tensor): (B, in_channels, H, W).

        Returns:
            dict[str, Tensor]: output name -> (B, branch_channels[name], H, W).
        """
        x = self.neck(x)
        return {name: branch(x) for name, branch in self.branches.items()}
