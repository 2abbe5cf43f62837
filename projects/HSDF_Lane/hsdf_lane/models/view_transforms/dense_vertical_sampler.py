# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Dense vertical sampling of the BEV grid (paper Sec. 3.2, eq. 1-3, supplement S1).

For every BEV cell at forward distance ``x`` the vertical search range is
``[z_min, z_max] = x * tan(-theta), x * tan(+theta)`` (eq. 1). The cell needs
``N(x) = max(2, ceil((z_max - z_min) / delta_z) + 1)`` samples (eq. 2) and all cells share one
``(N_max, H, W)`` volume with a padding mask in which the first two samples are always valid.

Two placements of the samples (``placement``):

* ``'uniform'`` (paper eq. 3): ``z_k = z_min + k / (N - 1) * (z_max - z_min)``, ``k < N(x)``.
* ``'fixed_spacing'`` (official code, docs/paper_vs_official.md, needed by released
  checkpoints): ``z_k = min(z_min + k * delta_z, z_max)``; a slot is padding when
  ``z_min + k * delta_z > z_max + 1e-4``, except slots 0 and 1. With the paper's grid this leaves
  64,608 of 124,800 slots valid and slot 12 padding everywhere.

Every sample is projected into the stride-``s`` image feature map with one ``grid_sample``.
"""
import math
from typing import Dict, Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ...registry import MODELS
from ...structures.bev_grid import BEVGrid
from ..utils.projection import CONVENTIONS, project_to_feature

PLACEMENTS = ('uniform', 'fixed_spacing')


@MODELS.register_module()
class DenseVerticalSampler(nn.Module):
    """Builds the dense 3D feature volume V of HSDF-Lane.

    Args:
        bev_grid (dict | BEVGrid): the BEV grid (forward/lateral ranges, resolution).
        input_size (Sequence[int]): (H_in, W_in) of the network input the intrinsics refer to.
        max_slope_deg (float): theta of eq. 1, in degrees. Defaults to 5.0.
        z_resolution (float): delta_z of eq. 2, the target vertical spacing in metres.
            Defaults to 1.5.
        placement (str): ``'uniform'`` (paper eq. 3) or ``'fixed_spacing'`` (official code).
            Defaults to ``'uniform'``.
        projection_convention (str): pixel convention of the projection, ``'paper'``
            (align_corners=False) or ``'official'`` (see ``models/utils/projection.py``).
            Defaults to ``'paper'``.
    """

    def __init__(self,
                 bev_grid: dict,
                 input_size: Sequence[int],
                 max_slope_deg: float = 5.0,
                 z_resolution: float = 1.5,
                 placement: str = 'uniform',
                 projection_convention: str = 'paper') -> None:
        super().__init__()
        if placement not in PLACEMENTS:
            raise ValueError(f'placement must be one of {PLACEMENTS}, got {placement!r}')
        if projection_convention not in CONVENTIONS:
            raise ValueError(f'projection_convention must be one of {CONVENTIONS}, '
                             f'got {projection_convention!r}')
        if not 0 < max_slope_deg < 90:
            raise ValueError(f'max_slope_deg must be in (0, 90), got {max_slope_deg}')
        if not z_resolution > 0:
            raise ValueError(f'z_resolution must be > 0, got {z_resolution}')
        if len(input_size) != 2 or min(input_size) <= 0:
            raise ValueError(f'input_size must be (H, W) > 0, got {input_size}')
        self.grid = BEVGrid.from_cfg(bev_grid)
        self.input_size = tuple(int(v) for v in input_size)
        self.max_slope_deg = float(max_slope_deg)
        self.z_resolution = float(z_resolution)
        self.placement = placement
        self.projection_convention = projection_convention
        self._build_samples()

    # ----------------------------------------------------------------- buffers
    def _build_samples(self) -> None:
        """Precompute sample heights, the padding mask and the ground points (non-persistent)."""
        height, width = self.grid.shape
        forward = torch.as_tensor(self.grid.row_centers(), dtype=torch.float64)  # (H,)
        lateral = torch.as_tensor(self.grid.col_centers(), dtype=torch.float64)  # (W,)
        tan_theta = math.tan(math.radians(self.max_slope_deg))
        z_min = -forward * tan_theta
        z_max = forward * tan_theta
        span = z_max - z_min
        # eq. 2; the tolerance keeps an exact multiple of delta_z from gaining a sample.
        num_samples = torch.clamp(torch.ceil(span / self.z_resolution - 1e-9) + 1, min=2).long()
        num_max = int(num_samples.max())
        slots = torch.arange(num_max, dtype=torch.float64)[:, None]  # (N_max, 1)
        if self.placement == 'uniform':
            denom = (num_samples - 1).to(torch.float64)[None, :]
            z_rows = z_min[None, :] + slots / denom * span[None, :]
            valid_rows = slots < num_samples[None, :]
        else:
            unclamped = z_min[None, :] + slots * self.z_resolution
            valid_rows = (unclamped <= z_max[None, :] + 1e-4) | (slots < 2)
            z_rows = torch.minimum(unclamped, z_max[None, :].expand_as(unclamped))
        z_rows = torch.where(valid_rows, z_rows, z_max[None, :].expand_as(z_rows))
        z_samples = z_rows[:, :, None].expand(num_max, height, width)
        sample_mask = valid_rows[:, :, None].expand(num_max, height, width)
        points = torch.stack(
            (lateral[None, None, :].expand(num_max, height, width),
             forward[None, :, None].expand(num_max, height, width), z_samples),
            dim=-1)  # (N_max, H, W, 3) ground-frame x right, y forward, z up
        relative_z = 2 * (z_samples - z_min[None, :, None]) / span[None, :, None] - 1

        self.num_max = num_max
        self.register_buffer('z_samples', z_samples.float().contiguous(), persistent=False)
        self.register_buffer('sample_mask', sample_mask.contiguous(), persistent=False)
        self.register_buffer('num_samples', num_samples, persistent=False)
        self.register_buffer('points', points.float().contiguous(), persistent=False)
        self.register_buffer('relative_z', relative_z.float().contiguous(), persistent=False)
        self.register_buffer('z_min', z_min.float(), persistent=False)
        self.register_buffer('z_max', z_max.float(), persistent=False)
        # (z_max - z_min) / delta_z per cell: the renderer's temperature scale (eq. 7).
        self.register_buffer(
            'relative_span', (span / self.z_resolution)[:, None].expand(height, width).float()
            .contiguous(), persistent=False)

    # ----------------------------------------------------------------- forward
    def forward(self, img_feat: Tensor, intrinsic: Tensor, ground2cam: Tensor) -> Dict[str, Tensor]:
        """Sample the image feature map at every (x, y, z_k) of the grid.

        Args:
            img_feat (Tensor): (B, C, H_f, W_f) image features of the network input.
            intrinsic (Tensor): (B, 3, 3) K for the network input (``input_size``).
            ground2cam (Tensor): (B, 4, 4) ground -> OpenCV camera transforms.

        Returns:
            dict[str, Tensor]:

            - ``volume`` (B, C, N_max, H, W): the dense feature volume V.
            - ``z`` (N_max, H, W): sample heights z_k (padding slots hold z_max).
            - ``sample_mask`` (N_max, H, W) bool: non-padding slots.
            - ``in_image`` (B, N_max, H, W) bool: in front of the camera and inside the image.
            - ``relative_z`` (N_max, H, W): z_k mapped to [-1, 1] inside each cell's range.
            - ``relative_span`` (H, W): (z_max - z_min) / delta_z.
        """
        if not isinstance(img_feat, Tensor) or img_feat.dim() != 4:
            shape = tuple(img_feat.shape) if isinstance(img_feat, Tensor) else type(img_feat)
            raise ValueError(f'img_feat must be a (B, C, H_f, W_f) tensor, got {shape}')
        batch, channels, feat_h, feat_w = img_feat.shape
        num_max, height, width = self.z_samples.shape
        loc, _, in_image = project_to_feature(
            self.points.view(-1, 3), intrinsic, ground2cam, self.input_size, (feat_h, feat_w),
            convention=self.projection_convention)
        grid = (loc * 2 - 1).view(batch, num_max * height, width, 2).to(img_feat.dtype)
        volume = F.grid_sample(
            img_feat, grid, mode='bilinear', padding_mode='zeros',
            align_corners=self.projection_convention == 'official')
        return dict(
            volume=volume.view(batch, channels, num_max, height, width),
            z=self.z_samples,
            sample_mask=self.sample_mask,
            in_image=in_image.view(batch, num_max, height, width),
            relative_z=self.relative_z,
            relative_span=self.relative_span)

    def extra_repr(self) -> str:
        return (f'grid={self.grid.shape}, theta={self.max_slope_deg} deg, '
                f'delta_z={self.z_resolution} m, N_max={self.num_max}, '
                f'placement={self.placement!r}, convention={self.projection_convention!r}')
