# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import math

import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.models.view_transforms import (DenseVerticalSampler,
                                                                 HSDFRenderer)
from projects.HSDF_Lane.hsdf_lane.models.view_transforms.hsdf_view_transform import \
    oracle_hsdf

PAPER_GRID = dict(forward_range=(3.0, 103.0), lateral_range=(-12.0, 12.0), resolution=0.5)


def _smooth_surface(sampler, seed):
    """A smooth random road (grade, camber, waves) strictly inside the +-5 deg slope wedge."""
    gen = torch.Generator().manual_seed(seed)
    a, b, c, d = (torch.rand(4, generator=gen) * 2 - 1).tolist()
    x = sampler.points[0, :, :, 0].double()  # lateral
    y = sampler.points[0, :, :, 1].double()  # forward
    surface = (0.04 * a * y + 0.02 * b * x + 0.5 * c * torch.sin(y / 15 + 3 * d) *
               (y / 103.0))
    assert bool((surface.abs() < y * math.tan(math.radians(5.0))).all())
    return surface.float()[None, None]


@pytest.mark.parametrize('placement', ['uniform', 'fixed_spacing'])
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_oracle_field_recovers_the_surface(placement, seed):
    sampler = DenseVerticalSampler(PAPER_GRID, input_size=(600, 800), placement=placement)
    renderer = HSDFRenderer(feat_channels=4)
    surface = _smooth_surface(sampler, seed)
    hsdf = oracle_hsdf(sampler.z_samples, surface)
    hsdf = hsdf.masked_fill(~sampler.sample_mask, 0.0)
    volume = torch.randn(1, 4, *sampler.z_samples.shape)
    out = renderer(hsdf, sampler.z_samples, sampler.sample_mask, volume, sampler.relative_span)
    error = (out['height'] - surface).abs().max().item()
    assert error < 1e-3
    # padding slots carry exactly zero weight; weights sum to one
    assert bool((out['weights'][:, ~sampler.sample_mask] == 0).all())
    torch.testing.assert_close(out['weights'].sum(1), torch.ones(1, 200, 48))


def test_residual_refinements_are_identities_at_init():
    sampler = DenseVerticalSampler(
        dict(forward_range=(3.0, 13.0), lateral_range=(-2.0, 2.0), resolution=0.5),
        input_size=(60, 80))
    renderer = HSDFRenderer(feat_channels=3).train()
    hsdf = torch.randn(2, *sampler.z_samples.shape)
    volume = torch.randn(2, 3, *sampler.z_samples.shape)
    out = renderer(hsdf, sampler.z_samples, sampler.sample_mask, volume, sampler.relative_span)
    assert torch.equal(out['height'], out['height_raw'])
    assert torch.equal(out['features'], out['features_raw'])


def test_temperature_eq7_and_learnable_tau_gradient():
    renderer = HSDFRenderer(feat_channels=2)
    span = torch.tensor([[0.1, 0.379, 1.0, 5.0]])
    torch.testing.assert_close(renderer.temperature(span),
                               torch.tensor([[0.09, 0.1137, 0.3, 0.9]]))
    assert isinstance(renderer.tau0, torch.nn.Parameter)
    fixed = HSDFRenderer(feat_channels=2, learnable_tau=False)
    assert 'tau0' not in dict(fixed.named_parameters())

    z = torch.tensor([-1.0, 0.0, 1.0])[:, None, None].expand(3, 1, 1)
    mask = torch.ones(3, 1, 1, dtype=torch.bool)
    hsdf = torch.tensor([[-0.7, 0.2, 1.4]])[..., None, None]
    renderer.eval()  # BatchNorm of the feature branch cannot train on a single value
    out = renderer(hsdf, z, mask, torch.zeros(1, 2, 3, 1, 1), torch.ones(1, 1))
    out['height'].sum().backward()
    assert renderer.tau0.grad is not None and renderer.tau0.grad.abs() > 0


def test_soft_argmin_by_hand():
    renderer = HSDFRenderer(feat_channels=1, tau0=0.5, learnable_tau=False)
    z = torch.tensor([-1.0, 0.0, 1.0, 1.0])[:, None, None]
    mask = torch.tensor([True, True, True, False])[:, None, None]
    hsdf = torch.tensor([[-0.5, 0.5, 1.5, 0.0]])[..., None, None]
    volume = torch.tensor([1.0, 2.0, 3.0, 100.0]).view(1, 1, 4, 1, 1)
    renderer.eval()
    out = renderer(hsdf, z, mask, volume, torch.ones(1, 1))
    logits = torch.tensor([-1.0, -1.0, -3.0])  # -|s| / 0.5
    w = torch.softmax(logits, 0)
    torch.testing.assert_close(out['weights'][0, :, 0, 0], torch.cat((w, torch.zeros(1))))
    torch.testing.assert_close(out['height_raw'].flatten(), (w * -0.5).sum().view(1))
    torch.testing.assert_close(out['features_raw'].flatten(),
                               (w * torch.tensor([1.0, 2.0, 3.0])).sum().view(1))


def test_bad_shapes():
    renderer = HSDFRenderer(feat_channels=1)
    z = torch.zeros(3, 2, 2)
    mask = torch.ones(3, 2, 2, dtype=torch.bool)
    with pytest.raises(ValueError, match='hsdf'):
        renderer(torch.zeros(1, 2, 2, 2), z, mask, torch.zeros(1, 1, 3, 2, 2), torch.ones(2, 2))
    with pytest.raises(ValueError, match='volume'):
        renderer(torch.zeros(1, 3, 2, 2), z, mask, torch.zeros(2, 1, 3, 2, 2), torch.ones(2, 2))
    with pytest.raises(ValueError, match='sample_mask'):
        renderer(torch.zeros(1, 3, 2, 2), z, mask[:2], torch.zeros(1, 1, 3, 2, 2),
                 torch.ones(2, 2))
