# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The HSDF geometry core of a config checked on analytic road surfaces (what
``tools/check_geometry.py`` prints; its docstring says what is checked)."""
import math
import time

import torch

from ..models.view_transforms.hsdf_view_transform import oracle_hsdf
from ..registry import MODELS
from ..testing import forward_camera


def view_transform_cfg(cfg) -> dict:
    """The view-transform config, with the model's grid pushed down for detector configs."""
    if 'view_transform' in cfg:
        return cfg.view_transform
    model = cfg.model
    vt_cfg = model.view_transform
    vt_cfg.sampler.setdefault('bev_grid', model.bev_grid)
    vt_cfg.sampler.setdefault('input_size', model.input_size)
    return vt_cfg


def analytic_surfaces(lateral, forward) -> dict:
    """Road surfaces inside the +-5 deg wedge: grade, crest, dip with camber, S-profile, as
    tensors shaped like ``lateral`` / ``forward`` (the sampler's cell coordinates, m)."""
    return {
        'flat': 0.0 * forward,
        'grade +4%': 0.04 * forward,
        'crest': 1.6 * (-((forward - 60.0) / 18.0)**2).exp() - 0.2,
        'dip + camber': -1.2 * (-((forward - 45.0) / 15.0)**2).exp() + 0.02 * lateral.abs(),
        'S-profile': 0.9 * (forward / 16.0).sin() * (forward / 103.0) + 0.01 * lateral,
    }


def check_geometry(cfg) -> float:
    """Build the view transform of ``cfg``, print the rendering errors on the analytic surfaces
    and one forward pass; return the worst rendering error (m)."""
    view_transform = MODELS.build(view_transform_cfg(cfg)).eval()
    sampler, renderer = view_transform.sampler, view_transform.renderer
    mask = sampler.sample_mask
    print(f'sampler: {sampler.extra_repr()}')
    print(f'grid {sampler.grid.shape}, slots {mask.numel()}, valid {int(mask.sum())} '
          f'({100.0 * mask.float().mean():.1f}%)')

    lateral, forward = sampler.points[0, ..., 0], sampler.points[0, ..., 1]
    worst = 0.0
    print(f'{"surface":<14} {"rendered max|err| m":>20} {"mean":>10} '
          f'{"nearest-sample max|err| m":>26}')
    with torch.no_grad():
        for name, surface in analytic_surfaces(lateral, forward).items():
            surface = surface[None, None]
            hsdf = oracle_hsdf(sampler.z_samples, surface).masked_fill(~mask, 0.0)
            height, _, _ = renderer.render_height(hsdf, sampler.z_samples, mask,
                                                  sampler.relative_span)
            error = (height - surface).abs()
            nearest = hsdf.abs().masked_fill(~mask, float('inf')).argmin(1, keepdim=True)
            hard = sampler.z_samples[None].expand_as(hsdf).gather(1, nearest)
            hard_error = (hard - surface).abs().max().item()
            worst = max(worst, error.max().item())
            print(f'{name:<14} {error.max().item():>20.2e} {error.mean().item():>10.2e} '
                  f'{hard_error:>26.3f}')

        in_h, in_w = sampler.input_size
        feat = torch.randn(1, view_transform.field.in_channels, math.ceil(in_h / 16),
                           math.ceil(in_w / 16))
        intrinsic, ground2cam = (torch.as_tensor(m, dtype=torch.float32)[None]
                                 for m in forward_camera(sampler.input_size))
        start = time.perf_counter()
        outputs = view_transform(feat, intrinsic, ground2cam)
        seconds = time.perf_counter() - start
    print(f'view transform on a {tuple(feat.shape)} feature map: height '
          f'{tuple(outputs["height"].shape)}, features {tuple(outputs["features"].shape)}, '
          f'hsdf {tuple(outputs["hsdf"].shape)}, in-image samples '
          f'{100.0 * outputs["in_image"].float().mean():.1f}%, {seconds:.2f} s')
    return worst
