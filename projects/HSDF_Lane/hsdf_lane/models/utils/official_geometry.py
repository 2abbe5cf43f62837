# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Our geometry in the layout of the official model's 18 precomputed buffers.

The official model stores its BEV geometry in persistent buffers (so they are in every official
checkpoint). We compute the same quantities from the configured modules instead (sampler,
field, renderer, transformer), and a converter compares the checkpoint's buffers with
:func:`official_geometry_buffers` of the target model: a difference beyond float rounding means
the config's geometry is not the checkpoint's. Official layouts (see
``docs/official_checkpoints.md``):

* ``xv_`` / ``yv_`` (H, W): row / column indices; ``z_min_anchor`` / ``z_max_anchor`` (H, W);
  ``base_coords`` (H, W, 3) = (x right, y forward, 1); ``base_coords_tiled`` (K * H, W, 3);
* ``x_norm`` (forward) / ``y_norm`` (lateral) (H, W): the field's normalised coordinates;
  ``coord_norm_all`` (H, W, K, 3) with the relative height; ``coord_valid`` (M, 3);
* ``z_all`` (K, H, W); ``k_pad_mask`` (1, K, H, W) True at padding; ``_sdf_valid_mask`` its
  float complement; ``valid_indices`` (M,) flat indices in (H, W, K) order;
* ``adaptive_tau`` (1, 1, H, W); ``_ref_2d`` (1, H * W, 1, 2) BEV self-attention reference
  points; ``matrix_cameraw2camera`` (4, 4) Waymo camera -> OpenCV camera;
  ``implicit_mlp.pos_encoder.freq_bands`` (L,) = 2^l.
"""
from typing import Dict, Mapping

import torch
from torch import Tensor, nn

#: Waymo camera (x forward, y left, z up) -> OpenCV camera (x right, y down, z forward).
WAYMO_CAM_TO_OPENCV = torch.tensor([[0., -1., 0., 0.], [0., 0., -1., 0.], [1., 0., 0., 0.],
                                    [0., 0., 0., 1.]])
#: Relative tolerance of the float comparison (float32 rounding of values up to ~100).
GEOMETRY_RTOL = 1e-5


def official_geometry_buffers(model: nn.Module) -> Dict[str, Tensor]:
    """The 18 official geometry buffers computed from an :class:`HSDFLane` model's modules.

    Args:
        model (nn.Module): an :class:`HSDFLane` with an :class:`HSDFViewTransform`.

    Returns:
        dict[str, Tensor]: official buffer name -> tensor on the CPU, official shape.
    """
    view_transform = model.view_transform
    sampler, field = view_transform.sampler, view_transform.field
    num_max, height, width = sampler.z_samples.shape
    z_all = sampler.z_samples.detach().cpu().float()
    mask = sampler.sample_mask.detach().cpu()
    points = sampler.points.detach().cpu().float()  # (K, H, W, 3) x right, y forward, z up
    coords = field.normalized_coords(points.reshape(-1, 3),
                                     sampler.relative_z.detach().cpu().reshape(-1).float())
    coords = coords.view(num_max, height, width, 3)  # (forward, lateral, relative z)
    coord_norm_all = coords.permute(1, 2, 0, 3).contiguous()  # (H, W, K, 3)
    valid_indices = mask.permute(1, 2, 0).reshape(-1).nonzero().squeeze(1)
    base_coords = torch.stack((points[0, ..., 0], points[0, ..., 1], torch.ones(height, width)),
                              dim=-1)
    rows, cols = torch.meshgrid(torch.arange(height, dtype=torch.float32),
                                torch.arange(width, dtype=torch.float32), indexing='ij')
    temperature = view_transform.renderer.temperature(sampler.relative_span).detach().cpu()
    z_min = sampler.z_min.detach().cpu().float()[:, None].expand(height, width)
    z_max = sampler.z_max.detach().cpu().float()[:, None].expand(height, width)
    return {
        'matrix_cameraw2camera': WAYMO_CAM_TO_OPENCV.clone(),
        'xv_': rows,
        'yv_': cols,
        'z_min_anchor': z_min.contiguous(),
        'z_max_anchor': z_max.contiguous(),
        'base_coords': base_coords,
        'x_norm': coords[0, ..., 0].contiguous(),
        'y_norm': coords[0, ..., 1].contiguous(),
        'z_all': z_all,
        'k_pad_mask': (~mask)[None],
        '_sdf_valid_mask': mask.float()[None],
        'valid_indices': valid_indices,
        'adaptive_tau': temperature.float()[None, None],
        'base_coords_tiled': base_coords[None].expand(num_max, -1, -1, -1).reshape(
            num_max * height, width, 3),
        'coord_norm_all': coord_norm_all,
        'coord_valid': coord_norm_all.reshape(-1, 3)[valid_indices],
        '_ref_2d': model.transformer.bev_reference_points.detach().cpu().float(),
        'implicit_mlp.pos_encoder.freq_bands': 2.0**torch.arange(field.num_frequencies,
                                                                 dtype=torch.float32),
    }


def compare_geometry_buffers(official: Mapping[str, Tensor], ours: Mapping[str, Tensor],
                             source: str = 'checkpoint') -> Dict[str, float]:
    """Compare the checkpoint's geometry buffers with ours.

    Integer and boolean buffers must be equal; float buffers may differ by
    ``GEOMETRY_RTOL * max(1, max |ours|)`` (float32 rounding: the official code computes them in
    float32, we in float64).

    Args:
        official (Mapping[str, Tensor]): buffers found in the checkpoint (a subset of ours).
        ours (Mapping[str, Tensor]): :func:`official_geometry_buffers` of the target model.
        source (str): file name for error messages.

    Returns:
        dict[str, float]: the max absolute difference per compared buffer.

    Raises:
        ValueError: naming the first buffer that disagrees (shape or values).
    """
    differences = {}
    for name, value in official.items():
        if name not in ours:
            raise ValueError(f'{source}: unknown geometry buffer {name!r}')
        expected = ours[name]
        value = value.detach().cpu()
        if tuple(value.shape) != tuple(expected.shape):
            raise ValueError(
                f'{source}: geometry buffer {name!r} has shape {tuple(value.shape)}, the config '
                f'gives {tuple(expected.shape)}: the config\'s BEV geometry is not the '
                f'checkpoint\'s')
        if value.is_floating_point() or expected.is_floating_point():
            diff = float((value.double() - expected.double()).abs().max()) if value.numel() else 0.
            bound = GEOMETRY_RTOL * max(1.0, float(expected.double().abs().max()))
        else:
            diff = float((value.long() != expected.long()).sum())
            bound = 0.0
        if diff > bound:
            raise ValueError(
                f'{source}: geometry buffer {name!r} differs from the config\'s geometry (max '
                f'difference {diff:.3g}, allowed {bound:.3g}): the config\'s BEV grid, input size,'
                f' sampling or temperature is not the checkpoint\'s')
        differences[name] = diff
    return differences
