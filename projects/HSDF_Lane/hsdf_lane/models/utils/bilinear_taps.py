# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Bilinear sampling written as weighted row gathers (the inference path, docs/deployment.md).

``F.grid_sample(value, grid, mode='bilinear', padding_mode='zeros')`` reads, for every sample,
the four neighbouring pixels of ``value`` and blends them with bilinear weights (a neighbour
outside the map contributes zero). :func:`bilinear_taps` computes those four flat pixel
indices and weights once, with the arithmetic of ``grid_sample``'s CPU kernel (same
unnormalisation, same corner-weight formulas), and :func:`gather_taps` applies them to a
(P, C) table of pixel rows with ``F.embedding_bag`` (one weighted sum per bag, duplicates and
any order allowed).

Written this way, a bilinear sample followed by a weighted sum over samples (the renderer's
``F~ = sum_k w_k V_k``, eq. 9, or the deformable attention's sum over points) becomes one
weighted gather over all the taps of a cell or query: the dense (C, N, H, W) volume or the
(heads, C, queries, points) intermediate of the grid-sample formulation is never built. The
results equal the grid-sample formulation up to float rounding.
"""
from typing import Optional, Sequence, Tuple

import torch
import torch.nn.functional as F
from torch import Tensor


def bilinear_taps(grid: Tensor, size: Sequence[int],
                  align_corners: bool = False) -> Tuple[Tensor, Tensor]:
    """Flat pixel indices and weights of ``grid_sample``'s four bilinear neighbours.

    Args:
        grid (Tensor): (..., 2) sampling locations (x, y) normalised to [-1, 1] as for
            ``F.grid_sample`` (values outside are allowed and sample zeros).
        size (Sequence[int]): (H, W) of the sampled map.
        align_corners (bool): the ``align_corners`` flag of the equivalent ``grid_sample``.

    Returns:
        tuple[Tensor, Tensor]: ``index`` (..., 4) int64 flat pixel indices ``y * W + x`` of
        the north-west, north-east, south-west and south-east neighbours (0 where the
        neighbour is outside the map) and ``weight`` (..., 4) in ``grid``'s dtype (0 where
        outside).
    """
    if grid.shape[-1] != 2:
        raise ValueError(f'bilinear_taps: grid must have shape (..., 2), got {tuple(grid.shape)}')
    height, width = (int(v) for v in size)
    gx, gy = grid[..., 0], grid[..., 1]
    # the unnormalisation and weight formulas of PyTorch's CPU grid-sample kernel
    if align_corners:
        x = gx * ((width - 1) / 2) + (width - 1) / 2
        y = gy * ((height - 1) / 2) + (height - 1) / 2
    else:
        x = (gx + 1) * (width / 2) - 0.5
        y = (gy + 1) * (height / 2) - 0.5
    x0, y0 = torch.floor(x), torch.floor(y)
    x1, y1 = x0 + 1, y0 + 1
    east, south = x - x0, y - y0
    west, north = 1 - east, 1 - south
    weights = (north * west, north * east, south * west, south * east)
    columns, rows = (x0, x1, x0, x1), (y0, y0, y1, y1)
    index, weight = [], []
    for col, row, value in zip(columns, rows, weights):
        inside = (col >= 0) & (col <= width - 1) & (row >= 0) & (row <= height - 1)
        flat = row.long() * width + col.long()
        index.append(torch.where(inside, flat, torch.zeros_like(flat)))
        weight.append(torch.where(inside, value, torch.zeros_like(value)))
    return torch.stack(index, -1), torch.stack(weight, -1)


def gather_taps(table: Tensor, index: Tensor, weight: Tensor,
                offsets: Optional[Tensor] = None) -> Tensor:
    """Weighted sums of table rows: ``out[i] = sum_j weight[i, j] * table[index[i, j]]``.

    Args:
        table (Tensor): (P, C) rows (pixels) to gather from.
        index (Tensor): (Q, J) int64 row indices, or (T,) with ``offsets``.
        weight (Tensor): same shape as ``index``, the weight of each gathered row.
        offsets (Tensor, optional): (Q,) int64 start of each bag inside a flat ``index``
            (bags of different sizes, none empty).

    Returns:
        Tensor: (Q, C) in ``table``'s dtype.
    """
    if index.shape != weight.shape:
        raise ValueError(f'gather_taps: index {tuple(index.shape)} and weight '
                         f'{tuple(weight.shape)} must have the same shape')
    if (offsets is None) != (index.dim() == 2):
        raise ValueError('gather_taps: give a (Q, J) index without offsets or a flat index '
                         'with offsets')
    return F.embedding_bag(index, table, offsets, mode='sum',
                           per_sample_weights=weight.to(table.dtype))
