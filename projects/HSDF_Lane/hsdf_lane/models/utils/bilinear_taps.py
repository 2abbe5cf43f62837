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
from typing import Optional, Sequence, Tuple, Union

import torch
import torch.nn.functional as F
from torch import Tensor


def bilinear_taps(grid: Tensor, size: Sequence[Union[int, Tensor]], align_corners: bool = False,
                  index_scale: int = 1, index_offset: Optional[Tensor] = None,
                  index_dtype: torch.dtype = torch.int64) -> Tuple[Tensor, Tensor]:
    """Flat pixel indices and weights of ``grid_sample``'s four bilinear neighbours.

    Args:
        grid (Tensor): (..., 2) sampling locations (x, y) normalised to [-1, 1] as for
            ``F.grid_sample`` (values outside are allowed and sample zeros).
        size (Sequence[int | Tensor]): (H, W) of the sampled map; tensors broadcastable to
            ``grid[..., 0]`` give every location its own map size (e.g. one per level).
        align_corners (bool): the ``align_corners`` flag of the equivalent ``grid_sample``.
        index_scale (int): the flat index ``y * W + x`` is multiplied by it. Defaults to 1.
        index_offset (Tensor, optional): integer tensor broadcastable to ``grid[..., 0]``
            added to the scaled index (the start of the map inside a larger table).
        index_dtype (torch.dtype): int64 (default) or int32 indices.

    Returns:
        tuple[Tensor, Tensor]: ``index`` (..., 4) flat indices
        ``(y * W + x) * index_scale + index_offset`` of the north-west, north-east, south-west
        and south-east neighbours (0 where the neighbour is outside the map) and ``weight``
        (..., 4) in ``grid``'s dtype (0 where outside).
    """
    if grid.shape[-1] != 2:
        raise ValueError(f'bilinear_taps: grid must have shape (..., 2), got {tuple(grid.shape)}')
    height, width = (v if isinstance(v, Tensor) else int(v) for v in size)
    gx, gy = grid[..., 0], grid[..., 1]
    # the unnormalisation and weight formulas of PyTorch's CPU grid-sample kernel
    if align_corners:
        x = gx * ((width - 1) / 2) + (width - 1) / 2
        y = gy * ((height - 1) / 2) + (height - 1) / 2
    else:
        x = (gx + 1) * (width / 2) - 0.5
        y = (gy + 1) * (height / 2) - 0.5
    x0, y0 = torch.floor(x), torch.floor(y)
    east, south = x - x0, y - y0
    west, north = 1 - east, 1 - south
    col0, row0 = x0.to(index_dtype), y0.to(index_dtype)
    if isinstance(width, Tensor):
        width, height = width.to(index_dtype), height.to(index_dtype)
    base = row0 * width + col0
    if index_scale != 1:
        base = base * index_scale
    if index_offset is not None:
        base = base + index_offset.to(index_dtype)
    step_x, step_y = index_scale, width * index_scale
    col_in = ((col0 >= 0) & (col0 < width), (col0 >= -1) & (col0 < width - 1))
    row_in = ((row0 >= 0) & (row0 < height), (row0 >= -1) & (row0 < height - 1))
    shape = base.shape + (4, )
    index = torch.zeros(shape, dtype=index_dtype, device=grid.device)
    weight = torch.zeros(shape, dtype=grid.dtype, device=grid.device)
    corners = ((0, 0, north * west), (1, 0, north * east), (0, 1, south * west),
               (1, 1, south * east))
    for corner, (dx, dy, value) in enumerate(corners):
        inside = col_in[dx] & row_in[dy]
        flat = base
        if dx:
            flat = flat + step_x
        if dy:
            flat = flat + step_y
        index[..., corner] = torch.where(inside, flat, torch.zeros_like(flat))
        weight[..., corner] = torch.where(inside, value, torch.zeros_like(value))
    return index, weight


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
