# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import math

import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.models.utils.projection import project_to_feature
from projects.HSDF_Lane.hsdf_lane.models.view_transforms import DenseVerticalSampler

PAPER_GRID = dict(forward_range=(3.0, 103.0), lateral_range=(-12.0, 12.0), resolution=0.5)
TAN5 = math.tan(math.radians(5.0))


def _row_forward(row):
    return 103.0 - (row + 0.5) * 0.5


def _expected_uniform_count(row):
    # eq. 2 by hand: N = max(2, ceil(2 x tan(theta) / 1.5) + 1)
    return max(2, math.ceil(2 * _row_forward(row) * TAN5 / 1.5) + 1)


def test_paper_uniform_sampling_numbers():
    sampler = DenseVerticalSampler(PAPER_GRID, input_size=(600, 800))
    assert sampler.num_max == 13
    assert tuple(sampler.z_samples.shape) == (13, 200, 48)
    # z range at the farthest (102.75 m) and nearest (3.25 m) rows
    assert sampler.z_min[0].item() == pytest.approx(-8.98945, abs=1e-5)
    assert sampler.z_max[0].item() == pytest.approx(8.98945, abs=1e-5)
    assert sampler.z_min[-1].item() == pytest.approx(-0.284339, abs=1e-6)
    assert sampler.z_max[-1].item() == pytest.approx(0.284339, abs=1e-6)
    counts = sampler.sample_mask[:, :, 0].sum(0)
    assert counts[0] == 13 and counts[16] == 13 and counts[17] == 12 and counts[199] == 2
    assert counts.tolist() == [_expected_uniform_count(r) for r in range(200)]
    # every column of a row is identical, the first two slots always valid
    assert bool(sampler.sample_mask[:2].all())
    assert bool((sampler.sample_mask == sampler.sample_mask[:, :, :1]).all())
    # eq. 3: uniform partition between z_min and z_max, both ends included
    row0 = sampler.z_samples[:, 0, 0]
    expected = torch.linspace(-8.98945, 8.98945, 13)
    torch.testing.assert_close(row0, expected, atol=1e-4, rtol=0)
    near = sampler.z_samples[:2, 199, 0]
    torch.testing.assert_close(near, torch.tensor([-0.284339, 0.284339]), atol=1e-6, rtol=0)


def test_official_fixed_spacing_numbers():
    sampler = DenseVerticalSampler(PAPER_GRID, input_size=(600, 800), placement='fixed_spacing')
    assert sampler.num_max == 13
    assert int(sampler.sample_mask.sum()) == 64608
    assert sampler.sample_mask.numel() == 124800
    assert not bool(sampler.sample_mask[12].any())  # slot 12 is padding everywhere
    counts = sampler.sample_mask[:, :, 0].sum(0)
    assert counts[:17].tolist() == [12] * 17  # x >= 94.75 m
    assert counts[172:].tolist() == [2] * 28  # x 3.25 .. 16.75 m
    # near rows: z_min and the clamped z_max; far rows: 1.5 m steps from z_min
    torch.testing.assert_close(sampler.z_samples[:2, 199, 0],
                               torch.tensor([-0.284339, 0.284339]), atol=1e-6, rtol=0)
    torch.testing.assert_close(sampler.z_samples[1, 0, 0] - sampler.z_samples[0, 0, 0],
                               torch.tensor(1.5), atol=1e-5, rtol=0)


def _camera(batch=1, height=2.0):
    """Forward-looking camera at `height` m: x_cam = x, y_cam = -z + h, z_cam = y."""
    ground2cam = torch.tensor([[1.0, 0, 0, 0], [0, 0, -1, height], [0, 1, 0, 0], [0, 0, 0, 1]])
    intrinsic = torch.tensor([[100.0, 0, 40], [0, 100.0, 30], [0, 0, 1]])
    return intrinsic.expand(batch, 3, 3).clone(), ground2cam.expand(batch, 4, 4).clone()


def test_projection_hand_computed_pixel():
    intrinsic, ground2cam = _camera()
    points = torch.tensor([[1.0, 10.0, 0.0], [0.0, -5.0, 0.0]])
    # camera point (1, 2, 10): u = 100 * 0.1 + 40 = 50, v = 100 * 0.2 + 30 = 50
    loc, depth, valid = project_to_feature(points, intrinsic, ground2cam, (60, 80), (15, 20))
    torch.testing.assert_close(loc[0, 0], torch.tensor([50.5 / 80, 50.5 / 60]))
    assert depth[0, 0].item() == pytest.approx(10.0)
    assert valid.tolist() == [[True, False]]  # the second point is behind the camera
    loc, _, _ = project_to_feature(points, intrinsic, ground2cam, (60, 80), (15, 20),
                                   convention='official')
    torch.testing.assert_close(loc[0, 0], torch.tensor([12.5 / 19, 12.5 / 14]))


@pytest.mark.parametrize('convention', ['paper', 'official'])
def test_volume_reads_the_projected_feature_location(convention):
    # Small grid in front of the camera; the feature map encodes its own pixel coordinates,
    # so bilinear sampling returns exactly the continuous feature coordinate.
    grid = dict(forward_range=(8.0, 12.0), lateral_range=(-1.0, 1.0), resolution=1.0)
    sampler = DenseVerticalSampler(grid, input_size=(60, 80), projection_convention=convention)
    cols = torch.arange(20.0).expand(15, 20)
    rows = torch.arange(15.0)[:, None].expand(15, 20)
    feat = torch.stack((cols, rows))[None]
    intrinsic, ground2cam = _camera(height=1.0)
    out = sampler(feat, intrinsic, ground2cam)
    assert tuple(out['volume'].shape) == (1, 2, sampler.num_max, 4, 2)
    # cell (row 1, col 1) is at x = 0.5, y = 10.5; its slot 0 sits at z_min = -10.5 tan(5deg)
    z = -10.5 * TAN5
    u = 100 * 0.5 / 10.5 + 40
    v = 100 * (1.0 - z) / 10.5 + 30
    if convention == 'paper':
        expected = [(u + 0.5) / 4 - 0.5, (v + 0.5) / 4 - 0.5]
    else:
        expected = [u * 20 / 80, v * 15 / 60]
    torch.testing.assert_close(out['volume'][0, :, 0, 1, 1], torch.tensor(expected), atol=1e-4,
                               rtol=0)
    assert bool(out['in_image'][0, :, 1, 1].all())


@pytest.mark.parametrize('kwargs, message', [
    (dict(placement='random'), 'placement'),
    (dict(max_slope_deg=0.0), 'max_slope_deg'),
    (dict(z_resolution=-1.0), 'z_resolution'),
    (dict(projection_convention='x'), 'projection_convention'),
])
def test_bad_config(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DenseVerticalSampler(PAPER_GRID, input_size=(600, 800), **kwargs)


def test_bad_inputs_name_the_argument():
    grid = dict(forward_range=(8.0, 12.0), lateral_range=(-1.0, 1.0), resolution=1.0)
    sampler = DenseVerticalSampler(grid, input_size=(60, 80))
    feat = torch.zeros(1, 2, 15, 20)
    intrinsic, ground2cam = _camera()
    with pytest.raises(ValueError, match='img_feat'):
        sampler(feat[0], intrinsic, ground2cam)
    with pytest.raises(ValueError, match='intrinsic'):
        sampler(feat, intrinsic[0], ground2cam)
    bad_k = intrinsic.clone()
    bad_k[0, 0, 2] = float('nan')
    with pytest.raises(ValueError, match='intrinsic contains NaN'):
        sampler(feat, bad_k, ground2cam)
    singular = ground2cam.clone()
    singular[0, :3, :3] = 0
    with pytest.raises(ValueError, match='ground2cam is not invertible'):
        sampler(feat, intrinsic, singular)
    with pytest.raises(ValueError, match='ground2cam must have shape'):
        sampler(feat, intrinsic, ground2cam.expand(2, 4, 4))
