# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The exact inference path reproduces the official model with released-layout weights.

The official-layout checkpoint of ``tests/data/official_model`` is rebuilt, converted and loaded
into the ``*_official`` config as in ``tests/test_tools/test_official_parity.py`` (the same
session-wide model and training-graph outputs: the ``official_models`` fixture of
``tests/conftest.py``); here the *inference* path (``HSDFLane.forward_inference``, what
``predict`` runs) is compared with the official outputs at full size (600 x 800, the paper
grid) within the same 1e-4 of each output's max |value|, and with our training graph
(``HSDFLane._forward``) within 1e-5.
"""
import pytest
import torch
from official_model_fixture import fixture_cameras, fixture_image, load_fixture

from projects.HSDF_Lane.hsdf_lane.structures.lane_data_sample import LaneDataSample

# one pytest-xdist worker runs every test of the session's official models (built once there)
pytestmark = pytest.mark.xdist_group('official_models')

# official output name -> ours
OUTPUTS = dict(seg='seg', emb='embedding', offset='offset', heightmap='height',
               lane_heatmap='heatmap')


@pytest.mark.slow
@pytest.mark.parametrize('arch', ['base', 'fpn'])
def test_exact_path_reproduces_the_official_outputs(arch, official_models):
    fixture = load_fixture(arch)
    run = official_models.run(arch)
    model, graph = run['model'], run['ours']  # graph: the training graph, official names
    intrinsic, ground2cam = fixture_cameras(fixture['inputs'])
    sample = LaneDataSample(metainfo=dict(intrinsic=intrinsic.numpy(),
                                          ground2cam=ground2cam.numpy()))
    with torch.no_grad():
        exact = model.forward_inference(fixture_image(), [sample])
    report = []
    for official_name, name in OUTPUTS.items():
        reference = fixture['outputs'][official_name]
        value = exact[name][:, 0] if name == 'height' else exact[name]
        assert tuple(value.shape) == tuple(reference.shape), name
        scale = float(reference.abs().max())
        official_diff = float((value.double() - reference.double()).abs().max()) / scale
        trained = graph[official_name]
        assert tuple(trained.shape) == tuple(value.shape), name
        graph_diff = float((value - trained).abs().max() / trained.abs().max())
        report.append(f'{arch} {name:9s} vs official {official_diff:.2e}, vs training graph '
                      f'{graph_diff:.2e}')
        assert official_diff <= 1e-4, report[-1]
        assert graph_diff <= 1e-5, report[-1]
    print('\n' + '\n'.join(report))
