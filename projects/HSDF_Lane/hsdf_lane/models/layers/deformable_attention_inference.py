# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""mmcv's ``MultiScaleDeformableAttention`` forward with a gather-based CPU core (inference).

On CPU, mmcv runs ``multi_scale_deformable_attn_pytorch``: one ``grid_sample`` per level into a
(B * heads, C_h, queries, points) tensor, a stack, a product with the attention weights and a
sum. For the BEV self-attention of the base model that intermediate holds 8 x 128 x 9600 x 8
floats (315 MB) per layer. :func:`deformable_attention_core` computes the same
``sum_{l, p} a_{l, p} * bilinear(value_l, loc_{l, p})`` as one weighted gather of value rows
over the 4 bilinear taps of every (level, point) (:func:`gather_taps`), reading the projected
values in their (B, S, heads, C_h) layout and writing (B, Q, heads * C_h) directly, without
permuted copies. It is several times faster on CPU and equal up to float rounding
(docs/deployment.md "Exact inference path").

The attention is split in two so that a layer can run query chunk by query chunk
(:meth:`HeightGuidedTransformerLayer.forward`): :func:`project_values` once for all values,
then :func:`attend` per chunk of queries. CUDA tensors keep mmcv's CUDA kernel.
"""
from typing import Optional

import torch
from mmcv.ops import MultiScaleDeformableAttention
from mmcv.ops.multi_scale_deform_attn import MultiScaleDeformableAttnFunction
from torch import Tensor

from ..utils.bilinear_taps import bilinear_taps, gather_taps


def deformable_attention_core(value: Tensor, spatial_shapes: Tensor, level_start_index: Tensor,
                              sampling_locations: Tensor, attention_weights: Tensor) -> Tensor:
    """``multi_scale_deformable_attn_pytorch`` as a weighted gather.

    Args:
        value (Tensor): (B, S, heads, C_h) projected values of all levels.
        spatial_shapes (Tensor): (L, 2) long (h_l, w_l).
        level_start_index (Tensor): (L,) long start of each level inside ``S``.
        sampling_locations (Tensor): (B, Q, heads, L, P, 2) (x, y) in [0, 1] (outside reads
            zeros).
        attention_weights (Tensor): (B, Q, heads, L, P), softmax-normalised over (L, P).

    Returns:
        Tensor: (B, Q, heads * C_h) float32 (the taps are computed in float32).
    """
    batch, num_value, num_heads, head_dims = value.shape
    _, num_query, _, num_levels, num_points, _ = sampling_locations.shape
    if tuple(attention_weights.shape) != tuple(sampling_locations.shape[:-1]):
        raise ValueError(f'deformable_attention_core: attention_weights '
                         f'{tuple(attention_weights.shape)} must match sampling_locations '
                         f'{tuple(sampling_locations.shape)} without its last dimension')
    # table row of (b, s, h) in the contiguous (B, S, heads, C_h) values: (b * S + s) * heads + h,
    # s = level start + y * w_l + x; all levels at once (per-level sizes broadcast)
    device = value.device
    index_dtype = torch.int32 if batch * num_value * num_heads < 2**31 else torch.int64
    level_h = spatial_shapes[:, 0].to(device).view(1, 1, 1, -1, 1)
    level_w = spatial_shapes[:, 1].to(device).view(1, 1, 1, -1, 1)
    offset = (torch.arange(batch, device=device).view(-1, 1, 1, 1, 1) * num_value * num_heads
              + torch.arange(num_heads, device=device).view(1, 1, -1, 1, 1)
              + level_start_index.to(device).view(1, 1, 1, -1, 1) * num_heads)
    # grid_sample's grid is 2 * loc - 1 (align_corners=False), as in mmcv
    index, weight = bilinear_taps(2 * sampling_locations.float() - 1,
                                  (level_h.float(), level_w.float()), index_scale=num_heads,
                                  index_offset=offset, index_dtype=index_dtype)
    weight.mul_(attention_weights.float()[..., None])  # (B, Q, heads, L, P, 4)
    index = index.view(batch * num_query * num_heads, -1)
    weight = weight.view(batch * num_query * num_heads, -1)
    table = value.float().reshape(batch * num_value * num_heads, head_dims)
    output = gather_taps(table, index, weight)  # (B * Q * heads, C_h)
    return output.view(batch, num_query, num_heads * head_dims)


def project_values(attn: MultiScaleDeformableAttention, value: Tensor) -> Tensor:
    """``value_proj`` of all values, as (B, S, heads, C_h) for :func:`attend`."""
    batch, num_value, _ = value.shape
    return attn.value_proj(value).view(batch, num_value, attn.num_heads, -1)


def attend(attn: MultiScaleDeformableAttention, query: Tensor, value: Tensor,
           reference_points: Tensor, spatial_shapes: Tensor,
           level_start_index: Tensor) -> Tensor:
    """``output_proj(attention)`` of mmcv's forward for a chunk of queries (no residual).

    Args:
        attn (MultiScaleDeformableAttention): the ``batch_first`` module.
        query (Tensor): (B, Q, C) queries with their positional encoding already added.
        value (Tensor): (B, S, heads, C_h) from :func:`project_values`.
        reference_points (Tensor): (B, Q, L, 2) normalised reference points.
        spatial_shapes (Tensor): (L, 2) long (h_l, w_l).
        level_start_index (Tensor): (L,) long.

    Returns:
        Tensor: (B, Q, C) before dropout and residual.
    """
    if not attn.batch_first or reference_points.shape[-1] != 2:
        raise ValueError('deformable attention inference: needs batch_first=True and (x, y) '
                         'reference points')
    batch, num_query, _ = query.shape
    heads, levels, points = attn.num_heads, attn.num_levels, attn.num_points
    offsets = attn.sampling_offsets(query).view(batch, num_query, heads, levels, points, 2)
    weights = attn.attention_weights(query).view(batch, num_query, heads, levels * points)
    weights = weights.softmax(-1).view(batch, num_query, heads, levels, points)
    normalizer = torch.stack((spatial_shapes[..., 1], spatial_shapes[..., 0]), -1)
    locations = (reference_points[:, :, None, :, None, :]
                 + offsets / normalizer[None, None, None, :, None, :])
    if value.is_cuda:
        output = MultiScaleDeformableAttnFunction.apply(value, spatial_shapes,
                                                        level_start_index, locations, weights,
                                                        attn.im2col_step)
    else:
        output = deformable_attention_core(value, spatial_shapes, level_start_index, locations,
                                           weights)
    return attn.output_proj(output.to(query.dtype))


def deformable_attention_inference(attn: MultiScaleDeformableAttention,
                                   query: Tensor,
                                   value: Tensor,
                                   identity: Tensor,
                                   reference_points: Tensor,
                                   spatial_shapes: Tensor,
                                   level_start_index: Tensor,
                                   query_pos: Optional[Tensor] = None) -> Tensor:
    """The whole forward of a ``batch_first`` mmcv deformable attention with the gather core.

    Args:
        attn (MultiScaleDeformableAttention): the module (its projections are used).
        query (Tensor): (B, Q, C) queries.
        value (Tensor): (B, S, C) values before ``value_proj``.
        identity (Tensor): (B, Q, C) residual.
        reference_points (Tensor): (B, Q, L, 2) normalised reference points.
        spatial_shapes (Tensor): (L, 2) long (h_l, w_l).
        level_start_index (Tensor): (L,) long.
        query_pos (Tensor, optional): (B, Q, C) added to ``query`` for the offsets and
            weights.

    Returns:
        Tensor: (B, Q, C) ``identity + dropout(output_proj(attention))``.
    """
    num_value = value.shape[1]
    if int((spatial_shapes[:, 0] * spatial_shapes[:, 1]).sum()) != num_value:
        raise ValueError(f'deformable_attention_inference: spatial_shapes '
                         f'{spatial_shapes.tolist()} do not add up to the {num_value} values')
    if query_pos is not None:
        query = query + query_pos
    output = attend(attn, query, project_values(attn, value), reference_points,
                    spatial_shapes, level_start_index)
    return attn.dropout(output) + identity
