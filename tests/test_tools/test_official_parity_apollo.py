# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Numerical parity with the official Apollo-Sim model (``tests/data/official_model``).

The official Apollo config builds the OpenLane base network with the same constructor
arguments, so its state dict is the base listing (checked by the fixture's digest) and the
recipe weights are the base ones. An official-layout training checkpoint named like the
released ``hsdflane_apollo_standard.pth`` is rebuilt from the recipe, converted (the converter
picks the Apollo ``*_official`` config from the name), loaded strictly into that config's model
and run on the fixture image with an Apollo-Sim camera, made by this project's Apollo code (the
fixed K of the 1920 x 1080 frames scaled to 800 x 600, ``apollo_ground2cam(cam_height,
cam_pitch)``). The official numbers came from the authors' Apollo loader and model code.

The five BEV outputs that depend on the camera are stored whole; ``seg2d``, ``emb2d``,
``z_all`` and ``sdf_all`` (valid slots) and the stage probes are stored as a fixed sample of
values plus their sums, to keep the fixture small. Layouts official -> ours as in
``test_official_parity.py``.
"""
import hashlib
import json

import numpy as np
import pytest
import torch
from mmengine.runner import load_checkpoint
from official_model_fixture import (CAMERAW2CAMERA, FIXTURE_DIR, build_config_model,
                                    fixture_image, load_fixture, run_ours)

from projects.HSDF_Lane.hsdf_lane.datasets.lane_parsing import APOLLO_INTRINSIC
from projects.HSDF_Lane.hsdf_lane.models.utils.official_checkpoint import RELEASED_FILES
from projects.HSDF_Lane.hsdf_lane.models.utils.official_conversion import convert
from projects.HSDF_Lane.hsdf_lane_core.camera_frames import apollo_ground2cam, scale_intrinsic

# one pytest-xdist worker runs every test of the session's official models (built once there)
pytestmark = pytest.mark.xdist_group('official_models')

TOLERANCE = 1e-4
RELEASED_NAME = 'hsdflane_apollo_standard.pth'
FULL = ('seg', 'emb', 'offset', 'heightmap', 'lane_heatmap')
SAMPLED = ('seg2d', 'emb2d', 'sdf_all', 'z_all')


def apollo_camera(camera: dict):
    """(K of the 800 x 600 input, ground2cam) from our Apollo-Sim camera code (float32)."""
    width, height = camera['image_size']
    intrinsic = scale_intrinsic(APOLLO_INTRINSIC, 800 / width, 600 / height)
    ground2cam = apollo_ground2cam(camera['cam_height'], camera['cam_pitch'])
    return (torch.from_numpy(intrinsic).float(), torch.from_numpy(ground2cam).float())


def sampled_agreement(value: torch.Tensor, probe: dict, among=None):
    """(max |diff| at the sampled indices, |sum difference|) of a summarised tensor."""
    assert list(value.shape) == list(probe['shape'])
    flat = value.reshape(-1).double()
    sampled = flat[probe['index'].long()]
    total = (flat if among is None else flat[among]).sum()
    return (float((sampled - probe['values'].double()).abs().max()),
            abs(float(total) - probe['sum']))


@pytest.fixture(scope='module')
def parity(official_models):
    fixture = load_fixture('apollo')
    listing = json.loads((FIXTURE_DIR / 'base_state_dict_keys.json').read_text())
    digest = hashlib.sha256(json.dumps([[row['key'], row['shape']]
                                        for row in listing['keys']]).encode()).hexdigest()
    assert digest == fixture['official']['key_listing_sha256']
    # the session's base checkpoint under the released Apollo name (which picks the config)
    src = official_models.checkpoint('base', RELEASED_NAME)
    dst = src.parent / 'converted.pth'
    result = convert(str(src), str(dst))
    config = RELEASED_FILES[RELEASED_NAME][1]
    assert result['meta']['config'] == config
    model = build_config_model(config)
    load_checkpoint(model, str(dst), map_location='cpu', strict=True)
    model.eval()
    intrinsic, ground2cam = apollo_camera(fixture['camera'])
    ours, probes = run_ours(model, fixture_image(), intrinsic, ground2cam)
    return dict(fixture=fixture, model=model, ours=ours, probes=probes, result=result,
                camera=(intrinsic, ground2cam))


def test_camera_is_the_official_loaders(parity):
    """Our Apollo K and ground2cam are what the authors' loader gave the official model."""
    inputs = parity['fixture']['inputs']
    intrinsic, ground2cam = parity['camera']
    assert torch.allclose(intrinsic, inputs['intrinsic'][0], rtol=0, atol=1e-4)
    official = (CAMERAW2CAMERA.double() @ inputs['road2cam'][0].double()).float()
    assert torch.allclose(ground2cam, official, rtol=0, atol=1e-6)
    assert float(fixture_image().double().sum()) == pytest.approx(inputs['image_sum'], abs=1e-6)


def test_parameter_count_is_the_official_models(parity):
    ours = sum(p.numel() for p in parity['model'].parameters())
    assert ours == parity['fixture']['official']['n_parameter_elements'] == 38_306_482
    assert parity['result']['converted_keys'] == parity['fixture']['official']['n_keys'] - 18


def test_outputs_match_official(parity):
    fixture, ours = parity['fixture'], parity['ours']
    valid = torch.from_numpy(np.unpackbits(fixture['sdf_valid_packed'].numpy())[
        :ours['sdf_all'].numel()].astype(bool)).view_as(ours['sdf_all'])
    assert torch.equal(valid, ours['sample_mask'][None].expand_as(valid))
    report, failures = [], []
    for name in FULL:
        reference, value = fixture['outputs'][name], ours[name]
        assert tuple(value.shape) == tuple(reference.shape), name
        diff = float((value.double() - reference.double()).abs().max())
        scale = float(reference.abs().max())
        report.append((name, diff, scale, ''))
        failures += [name] if diff > TOLERANCE * scale else []
    for name in SAMPLED:
        probe = fixture['sampled_outputs'][name]
        among = valid.reshape(-1) if name == 'sdf_all' else None
        diff, sum_diff = sampled_agreement(ours[name], probe, among)
        scale = probe['max_abs']
        report.append((name, diff, scale, f'  (sampled {probe["index"].numel()}; sum diff '
                                          f'{sum_diff:.2e} of {probe["abs_sum"]:.3e})'))
        failures += [name] if (diff > TOLERANCE * scale
                               or sum_diff > TOLERANCE * probe['abs_sum']) else []
    print('\n' + '\n'.join(f'apollo {name:12s} max|diff| {diff:.3e}  max|value| {scale:.3e}  '
                           f'ratio {diff / scale:.2e}{note}'
                           for name, diff, scale, note in report))
    assert not failures, f'outputs beyond {TOLERANCE} of their max: {failures}'


def test_stage_probes_match_official(parity):
    failures = []
    for name, probe in parity['fixture']['stage_probes'].items():
        diff, sum_diff = sampled_agreement(parity['probes'][name], probe)
        if diff > TOLERANCE * probe['max_abs'] or sum_diff > TOLERANCE * probe['abs_sum']:
            failures.append(f'{name}: sampled diff {diff:.3g} (max {probe["max_abs"]:.3g}), '
                            f'sum diff {sum_diff:.3g}')
    assert not failures, failures
