# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The official HSDF-Lane model, built from a user's checkout, for timing beside ours.

``tools/benchmarks/benchmark_model.py --official-source DIR`` (through
:func:`.model_profiling.profile_model`) times the official research model
(github.com/JiyongBoo/HSDF-Lane) in the same process as our inference paths. Nothing of
the official code is part of this repository: the user clones it and passes the folder; this
module imports ``models.model.hsdflane`` / ``models.model.hsdflane_fpn`` from there unmodified
and supplies, only where the import would fail on a CPU machine:

* ``MultiScaleDeformableAttention``, the official CUDA extension: a stand-in module whose
  ``ms_deform_attn_forward`` is mmcv's pure-PyTorch ``multi_scale_deformable_attn_pytorch``
  (the same bilinear sampling, zeros outside the map, pixel = location x size - 0.5);
* ``torchvision`` (the official backbone is ``torchvision.models.resnet50``), when it cannot be
  imported (the PyPI torchvision wheels need CUDA libraries next to a CPU torch): a stand-in
  ``models.resnet50`` that returns mmdet's ResNet-50 (``style='pytorch'``: the same layers,
  strides and state-dict keys as torchvision's) with torchvision's child order. With a real
  torchvision the ``pretrained`` download is switched off (random weights; timing does not
  depend on them).

The model is built with the arguments of the official ``model()`` of ``tools/hsdflane_config.py``
and ``tools/hsdflane_fpn_config.py`` (600 x 800 input, 200 x 48 BEV at 0.5 m, 1.5 m z spacing,
tau 0.3, +-5 deg wedge; FPN: 4 encoder layers, 4 points) with ``train=False`` (the 2D head is not
run), and called as the official evaluation does: ``model(image, intrinsic, road2cam)``.
"""
import importlib
import os.path as osp
import sys
import types
from typing import Dict, Optional, Tuple

import torch
from torch import nn

#: Keyword arguments of the official configs' ``model()`` (besides the shapes).
OFFICIAL_MODEL_ARGS = dict(
    base=('models.model.hsdflane', 'HSDFLane', dict()),
    fpn=('models.model.hsdflane_fpn', 'HSDFLane_FPN', dict(num_att=4, num_points=4)))
COMMON_ARGS = dict(bev_shape=(200, 48), image_shape=(600, 800), output_2d_shape=(144, 256),
                   train=False, min_spacing=1.5, base_tau=0.3, min_angle=-5.0, max_angle=5.0)
#: Children of the official models, by stage (the rest of the forward is the view transform,
#: the height-map smoothing and LSPE).
OFFICIAL_STAGES = dict(bb='backbone', stem='backbone', layer1='backbone', layer2='backbone',
                       layer3='backbone', layer4='backbone', fpn='backbone',
                       heatmap_head='heatmap + LSPE', el='transformer', lane_head='lane head')
#: Waymo camera (x forward, y left, z up) -> OpenCV camera, as the official model applies it.
CAMERAW2CAMERA = ((0., -1., 0., 0.), (0., 0., -1., 0.), (1., 0., 0., 0.), (0., 0., 0., 1.))


def _deformable_attention_stand_in() -> types.ModuleType:
    """A ``MultiScaleDeformableAttention`` module computing the CUDA op's forward in PyTorch."""
    from mmcv.ops.multi_scale_deform_attn import \
        multi_scale_deformable_attn_pytorch  # only where the official extension is missing

    def ms_deform_attn_forward(value, spatial_shapes, level_start_index, sampling_locations,
                               attention_weights, im2col_step):
        return multi_scale_deformable_attn_pytorch(value, spatial_shapes, sampling_locations,
                                                   attention_weights)

    def ms_deform_attn_backward(*args):
        raise RuntimeError('the pure-PyTorch MultiScaleDeformableAttention stand-in of the '
                           'benchmark is forward-only')

    module = types.ModuleType('MultiScaleDeformableAttention')
    module.ms_deform_attn_forward = ms_deform_attn_forward
    module.ms_deform_attn_backward = ms_deform_attn_backward
    module.__hsdf_lane_stand_in__ = True
    return module


def _mmdet_resnet50(pretrained: bool = False, **kwargs) -> nn.Module:
    """mmdet's ResNet-50 arranged like ``torchvision.models.resnet50()`` (children in order)."""
    from mmdet.models.backbones import ResNet  # only where torchvision cannot be imported
    resnet = ResNet(depth=50, num_stages=4, out_indices=(3,), style='pytorch',
                    norm_cfg=dict(type='BN', requires_grad=True), norm_eval=False)
    model = nn.Module()
    model.conv1, model.bn1 = resnet.conv1, resnet.norm1
    model.relu, model.maxpool = resnet.relu, resnet.maxpool
    for index, name in enumerate(resnet.res_layers, start=1):
        setattr(model, f'layer{index}', getattr(resnet, name))
    model.avgpool, model.fc = nn.AdaptiveAvgPool2d(1), nn.Linear(2048, 1000)
    return model


def _torchvision_stand_in(error: Exception) -> types.ModuleType:
    module = types.ModuleType('torchvision')
    module.unusable_because = type(error).__name__
    module.models = types.ModuleType('torchvision.models')
    module.models.resnet50 = _mmdet_resnet50
    module.__hsdf_lane_stand_in__ = True
    return module


def _install_dependencies() -> Dict[str, str]:
    """Make the official imports work without its CUDA op and torchvision; returns what was
    substituted.

    Idempotent: a second call finds its own stand-ins (marked ``__hsdf_lane_stand_in__``)."""
    notes = {}
    attention = sys.modules.get('MultiScaleDeformableAttention')
    if attention is None:
        try:
            attention = importlib.import_module('MultiScaleDeformableAttention')
        except ImportError:
            attention = sys.modules['MultiScaleDeformableAttention'] = \
                _deformable_attention_stand_in()
    notes['deformable attention'] = (
        "pure-PyTorch stand-in (mmcv's multi_scale_deformable_attn_pytorch)"
        if getattr(attention, '__hsdf_lane_stand_in__', False)
        else 'the official CUDA extension')
    torchvision = sys.modules.get('torchvision')
    if torchvision is None:
        try:
            torchvision = importlib.import_module('torchvision')
            original = torchvision.models.resnet50

            def resnet50_offline(pretrained: bool = False, **kwargs):
                return original(weights=None)

            torchvision.models.resnet50 = resnet50_offline
        except Exception as error:  # an installed torchvision that cannot load its extension
            for name in [name for name in sys.modules if name.split('.')[0] == 'torchvision']:
                del sys.modules[name]
            torchvision = sys.modules['torchvision'] = _torchvision_stand_in(error)
            sys.modules['torchvision.models'] = torchvision.models
    if getattr(torchvision, '__hsdf_lane_stand_in__', False):
        notes['backbone'] = ('mmdet ResNet-50 in torchvision layout (torchvision not usable: '
                             f'{torchvision.unusable_because})')
    else:
        notes['backbone'] = f'torchvision {torchvision.__version__} ResNet-50 (no download)'
    return notes


def build_official_model(source_dir: str, arch: str,
                         checkpoint: Optional[str] = None) -> Tuple[nn.Module, Dict[str, str]]:
    """Build the official model of one architecture from a checkout, in eval mode.

    Args:
        source_dir: the root of a clone of the official HSDF-Lane repository (the folder that
            holds ``models/model/hsdflane.py``).
        arch: ``'base'`` or ``'fpn'``.
        checkpoint: optional official checkpoint (a state dict, or a dict with ``'model'`` /
            ``'state_dict'``) loaded strictly, except the 2D head's keys (``train=False``
            builds no 2D head); random weights otherwise.

    Returns:
        tuple: the model and a dict saying what was substituted for the CUDA-only imports.
    """
    model_file = osp.join(source_dir, 'models', 'model', 'hsdflane.py')
    if not osp.isfile(model_file):
        raise FileNotFoundError(f'--official-source {source_dir!r}: no models/model/hsdflane.py '
                                'there (pass the root of a clone of the official HSDF-Lane code)')
    notes = _install_dependencies()
    if source_dir not in sys.path:
        sys.path.insert(0, osp.abspath(source_dir))
    module_name, class_name, extra = OFFICIAL_MODEL_ARGS[arch]
    model_class = getattr(importlib.import_module(module_name), class_name)
    torch.manual_seed(0)
    model = model_class(**COMMON_ARGS, **extra)
    if checkpoint is not None:
        state = torch.load(checkpoint, map_location='cpu', weights_only=False)
        for key in ('model', 'state_dict'):
            if isinstance(state, dict) and key in state:
                state = state[key]
        state = {key[len('module.'):] if key.startswith('module.') else key: value
                 for key, value in state.items()}
        own = model.state_dict()
        # train=False builds no 2D head; a training checkpoint has one: drop only those keys.
        state = {key: value for key, value in state.items()
                 if key in own or not key.startswith('lane_head_2d.')}
        model.load_state_dict(state, strict=True)
        notes['weights'] = checkpoint
    else:
        notes['weights'] = 'random'
    return model.eval(), notes


def official_camera(intrinsic: torch.Tensor, ground2cam: torch.Tensor
                    ) -> Tuple[torch.Tensor, torch.Tensor]:
    """Our camera (K, ground -> OpenCV camera) as the official inputs (K, road -> Waymo camera).

    Our ground frame is the official road frame; the official model left-multiplies
    :data:`CAMERAW2CAMERA`, so ``road2cam = CAMERAW2CAMERA^-1 @ ground2cam``.

    Args:
        intrinsic: (3, 3) K of the 800 x 600 input.
        ground2cam: (4, 4).

    Returns:
        tuple[Tensor, Tensor]: (1, 3, 3) intrinsic and (1, 4, 4) road2cam, float32.
    """
    waymo2opencv = torch.tensor(CAMERAW2CAMERA, dtype=torch.float64)
    road2cam = torch.linalg.solve(waymo2opencv, torch.as_tensor(ground2cam, dtype=torch.float64))
    return (torch.as_tensor(intrinsic, dtype=torch.float32)[None],
            road2cam.float()[None])
