# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The exact inference path reproduces the official model with released-layout weights.

The official-layout checkpoint of ``tests/data/official_model`` is rebuilt, converted and loaded
into the ``*_official`` config as in ``tests/test_tools/test_official_parity.py``; here the
*inference* path (``HSDFLane.forward_inference``, what ``predict`` runs) is compared with the
official outputs at full size (600 x 800, the paper grid) within the same 1e-4 of each
output's max |value|, and with our training graph within 1e-5.
"""
import importlib.util

import pytest
import torch
from mmengine.config import Config
from mmengine.registry import init_default_scope
from mmengine.runner import load_checkpoint

from projects.HSDF_Lane.hsdf_lane.models.utils.official_checkpoint import OFFICIAL_CONFIGS
from projects.HSDF_Lane.hsdf_lane.models.utils.official_conversion import convert
from projects.HSDF_Lane.hsdf_lane.registry import MODELS
from projects.HSDF_Lane.hsdf_lane.structures.lane_data_sample import LaneDataSample
from projects.HSDF_Lane.hsdf_lane.testing import REPO_ROOT

# official output name -> ours
OUTPUTS = dict(seg='seg', emb='embedding', offset='offset', heightmap='height',
               lane_heatmap='heatmap')


def load_module(relative: str, name: str):
    """A module of the repository by path (the fixture helpers)."""
    spec = importlib.util.spec_from_file_location(name, REPO_ROOT / relative)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
@pytest.mark.parametrize('arch', ['base', 'fpn'])
def test_exact_path_reproduces_the_official_outputs(arch, tmp_path):
    fixtures = load_module('tests/test_tools/official_model_fixture.py', 'official_fixture')
    fixture = fixtures.load_fixture(arch)
    src, dst = tmp_path / 'official.pth', tmp_path / 'converted.pth'
    torch.save(fixtures.official_training_checkpoint(fixtures.rebuild_official_state_dict(arch)),
               src)
    convert(str(src), str(dst))
    import projects.HSDF_Lane.hsdf_lane  # noqa: F401
    cfg = Config.fromfile(str(REPO_ROOT / OFFICIAL_CONFIGS[arch]))
    cfg.model.backbone.init_cfg = None
    init_default_scope('mmdet3d')
    model = MODELS.build(cfg.model)
    load_checkpoint(model, str(dst), map_location='cpu', strict=True)
    model.eval()
    intrinsic, ground2cam = fixtures.fixture_cameras(fixture['inputs'])
    sample = LaneDataSample(metainfo=dict(intrinsic=intrinsic.numpy(),
                                          ground2cam=ground2cam.numpy()))
    with torch.no_grad():
        exact = model.forward_inference(fixtures.fixture_image(), [sample])
        graph = model._forward(fixtures.fixture_image(), [sample])
    report = []
    for official_name, name in OUTPUTS.items():
        reference = fixture['outputs'][official_name]
        value = exact[name][:, 0] if name == 'height' else exact[name]
        assert tuple(value.shape) == tuple(reference.shape), name
        scale = float(reference.abs().max())
        official_diff = float((value.double() - reference.double()).abs().max()) / scale
        graph_diff = float((exact[name] - graph[name]).abs().max() / graph[name].abs().max())
        report.append(f'{arch} {name:9s} vs official {official_diff:.2e}, vs training graph '
                      f'{graph_diff:.2e}')
        assert official_diff <= 1e-4, report[-1]
        assert graph_diff <= 1e-5, report[-1]
    print('\n' + '\n'.join(report))
