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
