# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The real-data configs' ImageNet initialisation, run through mmengine's ``Pretrained`` init
with a local file standing in for the download: the file in the torch hub cache
(``$TORCH_HOME/hub/checkpoints/``), and a local path given by override. No network is used (a
download attempt fails the test) and torchvision is not needed."""
import os.path as osp
from pathlib import Path

import pytest
import torch
import torch.hub
from mmengine.config import Config

from projects.HSDF_Lane.hsdf_lane.registry import MODELS

CFG = Path(__file__).resolve().parents[2] / 'configs' / 'hsdf_lane'
CONFIGS = ('hsdf-lane_r50_8xb4-24e_openlane-1000.py', 'hsdf-lane_r50-fpn_8xb4-24e_openlane-1000.py',
           'hsdf-lane_r50_8xb4-100e_apollo-standard.py')


@pytest.fixture(scope='module')
def imagenet_stand_in(tmp_path_factory):
    """A random ResNet-50 state dict in torchvision's layout (with the classifier), saved."""
    torch.manual_seed(0)
    resnet = MODELS.build(dict(type='mmdet.ResNet', depth=50))
    state = {key: torch.randn_like(value) if value.is_floating_point() else value
             for key, value in resnet.state_dict().items()}
    state.update({'fc.weight': torch.randn(1000, 2048), 'fc.bias': torch.randn(1000)})
    path = tmp_path_factory.mktemp('weights') / 'resnet50-0676ba61.pth'
    torch.save(state, path)
    return path, state


@pytest.fixture(autouse=True)
def no_download(monkeypatch):
    def refuse(url, *args, **kwargs):
        raise AssertionError(f'tried to download {url}')

    monkeypatch.setattr(torch.hub, 'download_url_to_file', refuse)


def _init_backbone(config, options=None):
    cfg = Config.fromfile(str(CFG / config))
    if options:
        cfg.merge_from_dict(options)
    backbone = MODELS.build(cfg.model.backbone)
    backbone.init_weights()
    return backbone


def _check_loaded(backbone, state):
    loaded = backbone.state_dict()
    for key in ('conv1.weight', 'bn1.running_mean', 'layer1.0.conv1.weight', 'layer3.5.bn3.bias'):
        torch.testing.assert_close(loaded[key], state[key], rtol=0, atol=0)


@pytest.mark.parametrize('config', CONFIGS)
def test_the_file_in_the_torch_hub_cache_is_used(config, imagenet_stand_in, tmp_path,
                                                 monkeypatch):
    path, state = imagenet_stand_in
    cache = tmp_path / 'torch_home' / 'hub' / 'checkpoints'
    cache.mkdir(parents=True)
    (cache / path.name).symlink_to(path)
    monkeypatch.setenv('TORCH_HOME', str(tmp_path / 'torch_home'))
    backbone = _init_backbone(config)
    _check_loaded(backbone, state)
    if 'fpn' in config:  # the FPN backbone runs layer4 too
        torch.testing.assert_close(backbone.state_dict()['layer4.2.conv3.weight'],
                                   state['layer4.2.conv3.weight'], rtol=0, atol=0)


def test_a_local_copy_by_override(imagenet_stand_in, tmp_path, monkeypatch):
    path, state = imagenet_stand_in
    monkeypatch.setenv('TORCH_HOME', str(tmp_path / 'empty_torch_home'))
    backbone = _init_backbone(CONFIGS[0],
                              {'model.backbone.init_cfg.checkpoint': str(path)})
    _check_loaded(backbone, state)
    assert not osp.exists(tmp_path / 'empty_torch_home' / 'hub')


def test_without_the_file_the_download_is_attempted(tmp_path, monkeypatch):
    monkeypatch.setenv('TORCH_HOME', str(tmp_path / 'empty_torch_home'))
    with pytest.raises(AssertionError, match='tried to download https://download.pytorch.org/'
                       'models/resnet50-0676ba61.pth'):
        _init_backbone(CONFIGS[0])
