# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""TorchDefaultInit: the official FPN's PyTorch initialisation for mmdet's FPN.

nn.Conv2d.reset_parameters draws the weight from kaiming_uniform(a=sqrt(5)), i.e. uniform in
+-1/sqrt(fan_in), and the bias uniform in +-1/sqrt(fan_in). mmdet's FPN default (Xavier uniform,
bias 0) has the bound sqrt(6 / (fan_in + fan_out)): 0.088 against 0.044 for the 512 -> 256 1 x 1
lateral conv, 0.036 against 0.021 for the 256 -> 256 3 x 3 output conv.
"""
import copy
import math
from pathlib import Path

import pytest
import torch
from mmengine.config import Config
from mmengine.registry import init_default_scope
from torch import nn

from projects.HSDF_Lane.hsdf_lane.models.utils import TorchDefaultInit
from projects.HSDF_Lane.hsdf_lane.registry import MODELS

CFG = Path(__file__).resolve().parents[3] / 'configs' / 'hsdf_lane'
FPN = 'hsdf-lane_r50-fpn_8xb4-24e_openlane-1000'


def _neck(config: str) -> nn.Module:
    init_default_scope('mmdet3d')
    return MODELS.build(Config.fromfile(str(CFG / config)).model.neck)


def _convs(module: nn.Module):
    return [m for m in module.modules() if isinstance(m, nn.Conv2d)]


def _fans(conv: nn.Conv2d):
    receptive = conv.kernel_size[0] * conv.kernel_size[1]
    return conv.in_channels * receptive, conv.out_channels * receptive


def test_official_fpn_gets_exactly_pytorchs_conv_init():
    neck = _neck(f'{FPN}_official.py')
    reference = copy.deepcopy(neck)
    torch.manual_seed(0)
    neck.init_weights()
    torch.manual_seed(0)
    for conv in _convs(reference):  # the convs draw in module order in both
        conv.reset_parameters()
    assert len(_convs(neck)) == 6  # 3 lateral 1 x 1, 3 output 3 x 3
    for ours, theirs in zip(_convs(neck), _convs(reference)):
        assert torch.equal(ours.weight, theirs.weight) and torch.equal(ours.bias, theirs.bias)
    for conv in _convs(neck):
        fan_in, _ = _fans(conv)
        bound = 1.0 / math.sqrt(fan_in)  # kaiming_uniform(a=sqrt(5)): sqrt(3 / (3 fan_in))
        weight = conv.weight.detach()
        assert weight.abs().max() <= bound and weight.abs().max() > 0.99 * bound
        assert weight.std().item() == pytest.approx(bound / math.sqrt(3), rel=0.02)
        bias = conv.bias.detach()
        assert bias.abs().max() <= bound and bias.abs().max() > 0.5 * bound


def test_default_fpn_config_keeps_mmdets_xavier_init():
    neck = _neck(f'{FPN}.py')
    assert neck.init_cfg['type'] == 'Xavier'
    torch.manual_seed(0)
    neck.init_weights()
    for conv in _convs(neck):
        fan_in, fan_out = _fans(conv)
        bound = math.sqrt(6.0 / (fan_in + fan_out))
        weight = conv.weight.detach()
        assert weight.abs().max() <= bound and weight.abs().max() > 1.5 / math.sqrt(fan_in)
        assert weight.std().item() == pytest.approx(bound / math.sqrt(3), rel=0.02)
        assert torch.count_nonzero(conv.bias) == 0


def test_layer_selection_and_bad_options():
    torch.manual_seed(0)
    module = nn.Sequential(nn.Conv2d(4, 4, 1), nn.Linear(4, 4))
    for param in module.parameters():
        nn.init.constant_(param, 7.0)
    TorchDefaultInit(layer='Conv2d')(module)
    assert (module[0].weight != 7.0).all() and (module[1].weight == 7.0).all()
    TorchDefaultInit()(module)  # no layer: every layer with reset_parameters
    assert (module[1].weight != 7.0).all()
    with pytest.raises(ValueError, match='bias'):
        TorchDefaultInit(layer='Conv2d', bias=0.0)
