# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Numerical parity with the official HSDF-Lane model (``tests/data/official_model``).

For each architecture an official-layout training checkpoint is rebuilt from the recipe (every
tensor checked against the fixture's ``key_sums``), converted with
``tools/model_converters/convert_official_hsdf_lane.py``, loaded strictly into the model of the
``*_official`` config with mmengine's loader, and run on the fixture's input (once per session:
the ``official_models`` fixture of ``tests/conftest.py``). Every output must
agree with the official one within 1e-4 of that output's max |value|, and every stage probe
within 1e-4 of its sampled max |value| (the probes say where a port diverges).

Layouts, official -> ours (the same BEV raster: row 0 is the farthest row at 102.75 m, column 0
the leftmost at -11.75 m; our ground frame is the official road frame, x right, y forward,
z up, origin on the ground below the camera):

* camera: official ``extrinsic`` = road2cam (road -> Waymo camera); ours ground2cam =
  (Waymo camera -> OpenCV camera) @ road2cam; K is the same;
* ``seg`` / ``emb`` / ``offset`` -> ``seg`` / ``embedding`` / ``offset``, same layout;
  ``lane_heatmap`` -> ``heatmap``; ``seg2d`` / ``emb2d`` -> ``seg_2d`` / ``embedding_2d``;
* ``heightmap`` (B, H, W) -> ``height`` (B, 1, H, W);
* ``z_all`` (B, K, H, W) -> ``view_transform.z`` (K, H, W); ``sdf_all`` (B, K, H, W) with 100
  at padding -> ``view_transform.hsdf`` (B, K, H, W), compared on the valid slots (our
  ``sample_mask``, which must equal the official non-padding slots);
* probe ``hsdf_mlp_valid_slots`` is in (row, column, slot) order; ours is (slot, row, column);
* probe ``geo_pos_encoding`` (1, C, H, W) -> LSPE p_geo (1, H * W, C) transposed;
* probes ``encoder_layer_j_output`` (1, H * W, C) -> the outputs of ``transformer.layers[j]``.
"""
import numpy as np
import pytest
import torch
from mmcv.ops.multi_scale_deform_attn import multi_scale_deformable_attn_pytorch
from official_model_fixture import load_fixture

# one pytest-xdist worker runs every test of the session's official models (built once there)
pytestmark = pytest.mark.xdist_group('official_models')

TOLERANCE = 1e-4
OUTPUTS = ('seg', 'emb', 'offset', 'heightmap', 'seg2d', 'emb2d', 'lane_heatmap', 'sdf_all',
           'z_all')


@pytest.fixture(scope='module', params=['base', 'fpn'])
def parity(request, official_models):
    arch = request.param
    fixture = load_fixture(arch)
    state = official_models.state_dict(arch)
    # exact up to float64 summation order (it depends on the thread count)
    mismatched = [key for key, total in fixture['key_sums'].items()
                  if abs(state[key].double().sum().item() - total) > 1e-12 * max(
                      1.0, state[key].double().abs().sum().item())]
    assert not mismatched, f'recipe rebuild differs at {mismatched[:5]}'
    assert set(fixture['geometry_buffer_keys']) <= set(state)
    _, result = official_models.converted(arch)
    run = official_models.run(arch)
    return dict(arch=arch, fixture=fixture, ours=run['ours'], probes=run['probes'],
                result=result)


def test_conversion_report(parity):
    result = parity['result']
    stats = result['stats']
    assert result['meta']['arch'] == parity['arch']
    assert stats['geometry_buffers'] == 18 and not stats['geometry_missing']
    assert result['converted_keys'] == result['official_keys'] - 18
    assert stats['same_name'] + stats['renamed'] == result['converted_keys']
    assert "model_state['bce.pos_weight'] (loss buffer)" in result['dropped']
    assert "checkpoint['optimizer_state']" in result['dropped']


def test_outputs_match_official(parity):
    official, ours = parity['fixture']['outputs'], parity['ours']
    valid = ours['sample_mask'][None].expand_as(official['sdf_all'])
    assert torch.equal(valid, official['sdf_all'] != 100.0)
    report, failures = [], []
    for name in OUTPUTS:
        reference, value = official[name], ours[name]
        assert tuple(value.shape) == tuple(reference.shape), name
        if name == 'sdf_all':
            reference, value = reference[valid], value[valid]
        diff = float((value.double() - reference.double()).abs().max())
        scale = float(reference.abs().max())
        report.append(f'{parity["arch"]:4s} {name:12s} max|diff| {diff:.3e}  max|value| '
                      f'{scale:.3e}  ratio {diff / scale:.2e}')
        if diff > TOLERANCE * scale:
            failures.append(name)
    print('\n' + '\n'.join(report))
    assert not failures, f'outputs beyond {TOLERANCE} of their max: {failures}'


def test_stage_probes_match_official(parity):
    failures = []
    for name, probe in parity['fixture']['stage_probes'].items():
        value = parity['probes'][name]
        assert list(value.shape) == list(probe['shape']), name
        flat = value.reshape(-1).double()
        sampled = flat[probe['index'].long()]
        scale = float(probe['values'].abs().max())
        diff = float((sampled - probe['values'].double()).abs().max())
        sum_diff = abs(float(flat.sum()) - probe['sum'])
        if diff > TOLERANCE * scale or sum_diff > TOLERANCE * probe['abs_sum']:
            failures.append(f'{name}: sampled diff {diff:.3g} (max {scale:.3g}), sum diff '
                            f'{sum_diff:.3g}')
    assert not failures, failures


def _bilinear_zero_padded(image: np.ndarray, loc_x: float, loc_y: float) -> float:
    """Reference of the official kernel's sampling: pixel = loc * size - 0.5, zeros outside."""
    height, width = image.shape
    px, py = loc_x * width - 0.5, loc_y * height - 0.5
    x0, y0 = int(np.floor(px)), int(np.floor(py))
    total = 0.0
    for yy, wy in ((y0, 1 - (py - y0)), (y0 + 1, py - y0)):
        for xx, wx in ((x0, 1 - (px - x0)), (x0 + 1, px - x0)):
            if 0 <= yy < height and 0 <= xx < width:
                total += wy * wx * image[yy, xx]
    return total


LOCATIONS = [(0.5, 0.5), (0.0, 0.0), (1.0, 1.0), (0.1, 0.9), (-0.05, 0.4), (1.1, 0.2),
             (0.37, -0.2), (0.999, 0.001), (0.126, 0.334)]


def _sample(locations, device='cpu'):
    image = np.arange(12, dtype=np.float64).reshape(3, 4) * 1.5 + 1.0
    value = torch.tensor(image, dtype=torch.float32).reshape(1, 12, 1, 1).to(device)
    shapes = torch.tensor([[3, 4]], device=device)
    loc = torch.tensor(locations, dtype=torch.float32).view(1, -1, 1, 1, 1, 2).to(device)
    weights = torch.ones(1, len(locations), 1, 1, 1, device=device)
    return image, value, shapes, loc, weights


def test_cpu_deformable_sampling_follows_official_kernel_rule():
    image, value, shapes, loc, weights = _sample(LOCATIONS)
    out = multi_scale_deformable_attn_pytorch(value, shapes, loc, weights)
    expected = [_bilinear_zero_padded(image, x, y) for x, y in LOCATIONS]
    assert torch.allclose(out.view(-1).double(), torch.tensor(expected), atol=1e-5)
    # at (0, 0) only a quarter of the corner pixel contributes (zeros outside, not clamped)
    assert expected[1] == pytest.approx(0.25 * image[0, 0])


@pytest.mark.skipif(not torch.cuda.is_available(), reason='requires CUDA')
def test_cuda_deformable_sampling_follows_official_kernel_rule():
    from mmcv.ops.multi_scale_deform_attn import MultiScaleDeformableAttnFunction
    image, value, shapes, loc, weights = _sample(LOCATIONS, device='cuda')
    out = MultiScaleDeformableAttnFunction.apply(value, shapes, torch.zeros(1, device='cuda',
                                                                            dtype=torch.long),
                                                 loc, weights, 64)
    expected = [_bilinear_zero_padded(image, x, y) for x, y in LOCATIONS]
    assert torch.allclose(out.view(-1).double().cpu(), torch.tensor(expected), atol=1e-5)
