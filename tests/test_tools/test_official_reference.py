# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``hsdf_lane/utils/official_reference.py``: the official model built from a checkout.

No official code is stored here: a stand-in checkout written by the test uses the two imports
the official model needs (``MultiScaleDeformableAttention``, ``torchvision``) the way it does.
The torchvision stand-in's layout is checked against the official state-dict listing of
``tests/data/official_model`` (its ``bb.*`` keys are ``torchvision.models.resnet50()`` children
0-6), and the deformable-attention stand-in against a hand-computed sample.
"""
import json
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from torch import nn

from projects.HSDF_Lane.hsdf_lane.utils import official_reference

REPO_ROOT = Path(__file__).resolve().parents[2]

FAKE_MODEL = '''
import torch
import torchvision as tv
from torch import nn
import MultiScaleDeformableAttention as MSDA


class HSDFLane(nn.Module):
    def __init__(self, bev_shape, image_shape, output_2d_shape, train=True, min_spacing=1.5,
                 base_tau=0.3, min_angle=-5.0, max_angle=5.0, num_att=2, num_points=4):
        super().__init__()
        self.bb = nn.Sequential(*list(tv.models.resnet50(pretrained=True).children())[:-3])
        self.args = dict(bev_shape=bev_shape, train=train, min_spacing=min_spacing)
        self.head = nn.Conv2d(1024, 1, 1)
        if train:
            self.lane_head_2d = nn.Conv2d(1024, 1, 1)

    def forward(self, img, intrinsic, extrinsic):
        feat = self.bb(img)
        value = feat.flatten(2).transpose(1, 2).reshape(1, -1, 8, 128)
        shapes = torch.tensor([feat.shape[2:]])
        loc = torch.full((1, 4, 8, 1, 2, 2), 0.5)
        weights = torch.full((1, 4, 8, 1, 2), 0.5)
        attended = MSDA.ms_deform_attn_forward(value, shapes, shapes.new_zeros(1), loc,
                                               weights, 64)
        return self.head(feat), attended
'''


@pytest.fixture
def isolated_imports(monkeypatch):
    """Restore sys.modules and sys.path after the official imports of a test."""
    saved = {name: module for name, module in sys.modules.items()
             if name.split('.')[0] in ('torchvision', 'MultiScaleDeformableAttention', 'models')}
    path = list(sys.path)
    yield
    for name in [name for name in sys.modules
                 if name.split('.')[0] in ('torchvision', 'MultiScaleDeformableAttention',
                                           'models')]:
        del sys.modules[name]
    sys.modules.update(saved)
    sys.path[:] = path


@pytest.fixture
def fake_checkout(tmp_path):
    package = tmp_path / 'models' / 'model'
    package.mkdir(parents=True)
    (tmp_path / 'models' / '__init__.py').write_text('')
    (package / '__init__.py').write_text('')
    (package / 'hsdflane.py').write_text(textwrap.dedent(FAKE_MODEL))
    return tmp_path


def test_torchvision_stand_in_has_the_official_backbone_layout():
    """children 0-6 of the stand-in resnet50 = the official ``bb`` keys, shapes included."""
    listing = json.loads((REPO_ROOT / 'tests' / 'data' / 'official_model' /
                          'base_state_dict_keys.json').read_text())
    expected = {entry['key']: tuple(entry['shape']) for entry in listing['keys']
                if entry['key'].startswith('bb.')}
    resnet = official_reference._mmdet_resnet50(pretrained=True)
    names = [name for name, _ in resnet.named_children()]
    assert names == ['conv1', 'bn1', 'relu', 'maxpool', 'layer1', 'layer2', 'layer3', 'layer4',
                     'avgpool', 'fc']
    backbone = nn.Sequential(*list(resnet.children())[:-3])
    got = {f'bb.{key}': tuple(value.shape) for key, value in backbone.state_dict().items()}
    # stem conv + BN (1 + 5 with num_batches_tracked); a bottleneck 3 convs + 3 BNs = 18,
    # 24 with its downsample; layer1-3 have 3 / 4 / 6 blocks: 6 + 60 + 78 + 114
    assert len(expected) == 258
    assert got == expected


def test_deformable_attention_stand_in_samples_like_the_cuda_op():
    """One level 2 x 3, one head of 1 channel: a location at a pixel centre, (x + 0.5) / W,
    returns that pixel; the half-way point of two pixels their mean; outside is zero."""
    stand_in = official_reference._deformable_attention_stand_in()
    grid = torch.tensor([[1., 2., 3.], [4., 5., 6.]])
    value = grid.reshape(1, 6, 1, 1)
    shapes = torch.tensor([[2, 3]])
    locations = torch.tensor([[(2.5 / 3, 1.5 / 2)], [(1.0 / 3, 0.5 / 2)], [(1.5, 0.5)]])
    loc = locations.reshape(1, 3, 1, 1, 1, 2)
    weights = torch.ones(1, 3, 1, 1, 1)
    out = stand_in.ms_deform_attn_forward(value, shapes, shapes.new_zeros(1), loc, weights, 64)
    assert out.shape == (1, 3, 1)
    assert out[0, :, 0].tolist() == pytest.approx([6.0, 1.5, 0.0])
    with pytest.raises(RuntimeError, match='forward-only'):
        stand_in.ms_deform_attn_backward()


def test_builds_and_runs_the_official_model_of_a_checkout(fake_checkout, isolated_imports,
                                                          monkeypatch):
    monkeypatch.setitem(sys.modules, 'torchvision', None)  # "not installed"
    monkeypatch.delitem(sys.modules, 'MultiScaleDeformableAttention', raising=False)
    model, notes = official_reference.build_official_model(str(fake_checkout), 'base')
    assert not model.training
    assert model.args == dict(bev_shape=(200, 48), train=False, min_spacing=1.5)
    assert 'pure-PyTorch stand-in' in notes['deformable attention']
    assert notes['backbone'].startswith('mmdet ResNet-50 in torchvision layout')
    assert notes['weights'] == 'random'
    with torch.no_grad():
        seg, attended = model(torch.randn(1, 3, 64, 96), torch.eye(3)[None], torch.eye(4)[None])
    assert seg.shape == (1, 1, 4, 6) and attended.shape == (1, 4, 1024)
    # a second build finds its own stand-ins
    _, again = official_reference.build_official_model(str(fake_checkout), 'base')
    assert again['deformable attention'] == notes['deformable attention']
    assert again['backbone'] == notes['backbone']


def test_checkpoint_loading(fake_checkout, isolated_imports, monkeypatch, tmp_path):
    """A training checkpoint (DDP prefix, 2D head, wrapped in 'model') loads; anything else
    unknown is an error."""
    monkeypatch.setitem(sys.modules, 'torchvision', None)
    monkeypatch.delitem(sys.modules, 'MultiScaleDeformableAttention', raising=False)
    model, _ = official_reference.build_official_model(str(fake_checkout), 'base')
    state = {f'module.{key}': torch.full_like(value, 0.25) if value.is_floating_point()
             else value for key, value in model.state_dict().items()}
    state['module.lane_head_2d.weight'] = torch.zeros(1, 1024, 1, 1)
    path = tmp_path / 'official.pth'
    torch.save(dict(model=state, epoch=3), path)
    loaded, notes = official_reference.build_official_model(str(fake_checkout), 'base',
                                                            str(path))
    assert notes['weights'] == str(path)
    assert torch.equal(loaded.head.weight, torch.full((1, 1024, 1, 1), 0.25))
    state['module.unknown.weight'] = torch.zeros(1)
    torch.save(state, path)
    with pytest.raises(RuntimeError, match='unknown.weight'):
        official_reference.build_official_model(str(fake_checkout), 'base', str(path))


def test_missing_checkout_names_the_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match='no models/model/hsdflane.py'):
        official_reference.build_official_model(str(tmp_path), 'base')


def test_official_camera_inverts_the_waymo_to_opencv_matrix():
    """Our ground2cam = W @ road2cam with W the Waymo -> OpenCV axes: a camera 2 m above the
    road looking forward (ground y forward -> OpenCV z) has road2cam = [0 1 0 0; -1 0 0 0;
    0 0 1 -2; 0 0 0 1] (Waymo: x forward, y left, z up)."""
    ground2cam = torch.tensor([[1., 0., 0., 0.], [0., 0., -1., 2.], [0., 1., 0., 0.],
                               [0., 0., 0., 1.]], dtype=torch.float64)
    intrinsic, road2cam = official_reference.official_camera(torch.eye(3), ground2cam)
    expected = torch.tensor([[0., 1., 0., 0.], [-1., 0., 0., 0.], [0., 0., 1., -2.],
                             [0., 0., 0., 1.]])
    assert intrinsic.shape == (1, 3, 3) and road2cam.dtype == torch.float32
    assert torch.allclose(road2cam[0], expected)
