# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""mmcv's ``MultiScaleDeformableAttention`` forward with a gather-based CPU core (inference).

On CPU, mmcv runs ``multi_scale_deformable_attn_pytorch``: one ``grid_sample`` per level into a
(B * heads, C_h, queries, points) tensor, a stack, a product with the attention weights and a
sum. For the BEV self-attention of the base model that intermediate holds 8 x 128 x 9600 x 8
floats (315 MB) per layer. :func:`deformable_attention_inference` computes the same
``sum_{l, p} a_{l, p} * bilinear(value_l, loc_{l, p})`` as one weighted gather of value rows
over the 4 bilinear taps of every (level, point) (:func:`gather_taps`), which is several times
faster on CPU and equal up to float rounding (docs/deployment.md "Exact inference path"). CUDA
tensors keep mmcv's CUDA kernel (the module itself is called).
"""
from typing import Optional

import torch
from mmcv.ops import MultiScaleDeformableAttention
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
    # (B, heads, Q, L, P, ...): one bag per (batch, head, query)
    locations = sampling_locations.permute(0, 2, 1, 3, 4, 5)
    weights = attention_weights.permute(0, 2, 1, 3, 4)
    bag_base = torch.arange(batch * num_heads, device=value.device).view(
        batch, num_heads, 1, 1) * num_value
    indices, tap_weights = [], []
    for level, (level_h, level_w) in enumerate(spatial_shapes.tolist()):
        # grid_sample's grid is 2 * loc - 1 (align_corners=False), as in mmcv
        index, weight = bilinear_taps(2 * locations[:, :, :, level].float() - 1,
                                      (level_h, level_w))
        start = int(level_start_index[level])
        indices.append(index + (bag_base + start)[..., None])  # (B, heads, Q, P, 4)
        tap_weights.append(weight * weights[:, :, :, level, :, None].float())
    index = torch.stack(indices, 3).reshape(batch * num_heads * num_query, -1)
    weight = torch.stack(tap_weights, 3).reshape(batch * num_heads * num_query, -1)
    table = value.float().permute(0, 2, 1, 3).reshape(batch * num_heads * num_value, head_dims)
    output = gather_taps(table, index, weight)  # (B * heads * Q, C_h)
    return output.view(batch, num_heads, num_query, head_dims).permute(0, 2, 1, 3).reshape(
        batch, num_query, num_heads * head_dims)


def deformable_attention_inference(attn: MultiScaleDeformableAttention,
                                   query: Tensor,
                                   value: Tensor,
                                   identity: Tensor,
                                   reference_points: Tensor,
                                   spatial_shapes: Tensor,
                                   level_start_index: Tensor,
                                   query_pos: Optional[Tensor] = None) -> Tensor:
    """The forward of a ``batch_first`` mmcv deformable attention with the gather core.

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
    if value.is_cuda or not attn.batch_first or reference_points.shape[-1] != 2:
        return attn(query=query, value=value, identity=identity, query_pos=query_pos,
                    reference_points=reference_points, spatial_shapes=spatial_shapes,
                    level_start_index=level_start_index)
    if query_pos is not None:
        query = query + query_pos
    batch, num_query, _ = query.shape
    num_value = value.shape[1]
    if int((spatial_shapes[:, 0] * spatial_shapes[:, 1]).sum()) != num_value:
        raise ValueError(f'deformable_attention_inference: spatial_shapes '
                         f'{spatial_shapes.tolist()} do not add up to the {num_value} values')
    heads, levels, points = attn.num_heads, attn.num_levels, attn.num_points
    value = attn.value_proj(value).view(batch, num_value, heads, -1)
    offsets = attn.sampling_offsets(query).view(batch, num_query, heads, levels, points, 2)
    weights = attn.attention_weights(query).view(batch, num_query, heads, levels * points)
    weights = weights.softmax(-1).view(batch, num_query, heads, levels, points)
    normalizer = torch.stack((spatial_shapes[..., 1], spatial_shapes[..., 0]), -1)
    locations = (reference_points[:, :, None, :, None, :]
                 + offsets / normalizer[None, None, None, :, None, :])
    output = deformable_attention_core(value, spatial_shapes, level_start_index, locations,
                                       weights)
    return attn.dropout(attn.output_proj(output)) + identity
