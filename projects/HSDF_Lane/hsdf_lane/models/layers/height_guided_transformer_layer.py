# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""One layer of the height-guided deformable transformer (docs/paper_vs_official.md)."""
from typing import Optional

import torch
from mmcv.cnn.bricks.transformer import FFN
from mmcv.ops import MultiScaleDeformableAttention
from mmengine.model import BaseModule, xavier_init
from torch import Tensor, nn

from ...registry import MODELS
from .deformable_attention_inference import attend, project_values

# the inference path runs the layer over query chunks of at most this many bytes per (chunk, C)
# tensor: below glibc's largest mmap threshold (32 MB), the per-chunk temporaries reuse freed
# heap memory instead of faulting in fresh pages for every operation
INFERENCE_CHUNK_BYTES = 16 << 20


@MODELS.register_module()
class HeightGuidedTransformerLayer(BaseModule):
    """BEV self-attention, height-guided image cross-attention and FFN, in the official order.

    1. Deformable self-attention over the BEV map: offsets and weights come from
       ``query + query_pos``, the value is ``query`` without encoding, the reference points are
       the fixed cell centres and the residual is ``query``: ``x1 = query + drop(attn)``.
    2. ``LayerNorm`` (norm1): ``n1 = norm1(x1)``.
    3. Deformable cross-attention into the image features with query ``n1`` (no positional
       encoding) and the height-guided reference points. Its residual is the **un-normalised**
       ``x1`` (the official code skips norm1 on the residual path): ``x2 = x1 + drop(attn)``.
    4. ``norm2``, FFN (Linear C -> ff, ReLU, Linear ff -> C, internal residual), ``norm3``.

    Both attentions are mmcv's ``MultiScaleDeformableAttention`` (``batch_first=True``; the CUDA
    kernel for CUDA tensors, ``multi_scale_deformable_attn_pytorch`` otherwise) with the
    Deformable-DETR initialisation mmcv applies on construction. The FFN's Linear weights are
    Xavier-uniform initialised with zero bias.

    Parameters at C = 1024, ff = 1024, 1 level: 6,549,744 (self-attention 2,296,000,
    cross-attention 2,148,400, FFN 2,099,200, LayerNorms 3 x 2,048). At C = 256, ff = 512,
    3 levels: 613,968.

    Args:
        embed_dims (int): channels C.
        feedforward_channels (int): hidden width of the FFN (C for the base model, 2C for FPN).
        num_levels (int): image feature levels of the cross-attention. Defaults to 1.
        self_attn_heads (int): heads of the BEV self-attention. Defaults to 8.
        self_attn_points (int): sampling points per head of the self-attention. Defaults to 8.
        cross_attn_heads (int): heads of the image cross-attention. Defaults to 4.
        cross_attn_points (int): sampling points per head and level of the cross-attention.
            Defaults to 4.
        attn_dropout (float): dropout on both attention outputs before the residual.
            Defaults to 0.1.
        ffn_dropout (float): dropout inside the FFN. Defaults to 0.0.
        im2col_step (int): im2col step of the CUDA kernel. Defaults to 64.
        init_cfg (dict, optional): mmengine init config. Defaults to None.
    """

    def __init__(self,
                 embed_dims: int,
                 feedforward_channels: int,
                 num_levels: int = 1,
                 self_attn_heads: int = 8,
                 self_attn_points: int = 8,
                 cross_attn_heads: int = 4,
                 cross_attn_points: int = 4,
                 attn_dropout: float = 0.1,
                 ffn_dropout: float = 0.0,
                 im2col_step: int = 64,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        sizes = dict(embed_dims=embed_dims,
                     feedforward_channels=feedforward_channels,
                     num_levels=num_levels,
                     self_attn_heads=self_attn_heads,
                     self_attn_points=self_attn_points,
                     cross_attn_heads=cross_attn_heads,
                     cross_attn_points=cross_attn_points)
        for name, value in sizes.items():
            if not isinstance(value, int) or value <= 0:
                raise ValueError(f'HeightGuidedTransformerLayer: {name} must be a positive int, '
                                 f'got {value!r}')
        self.embed_dims = embed_dims
        self.num_levels = num_levels
        self.self_attn = MultiScaleDeformableAttention(embed_dims=embed_dims,
                                                       num_heads=self_attn_heads,
                                                       num_levels=1,
                                                       num_points=self_attn_points,
                                                       im2col_step=im2col_step,
                                                       dropout=attn_dropout,
                                                       batch_first=True)
        self.norm1 = nn.LayerNorm(embed_dims)
        self.cross_attn = MultiScaleDeformableAttention(embed_dims=embed_dims,
                                                        num_heads=cross_attn_heads,
                                                        num_levels=num_levels,
                                                        num_points=cross_attn_points,
                                                        im2col_step=im2col_step,
                                                        dropout=attn_dropout,
                                                        batch_first=True)
        self.norm2 = nn.LayerNorm(embed_dims)
        self.ffn = FFN(embed_dims=embed_dims,
                       feedforward_channels=feedforward_channels,
                       num_fcs=2,
                       ffn_drop=ffn_dropout,
                       act_cfg=dict(type='ReLU', inplace=True),
                       add_identity=True)
        self.norm3 = nn.LayerNorm(embed_dims)
        for module in self.ffn.modules():
            if isinstance(module, nn.Linear):
                xavier_init(module, distribution='uniform', bias=0.)

    def forward(self, query: Tensor, query_pos: Tensor, bev_reference_points: Tensor,
                bev_spatial_shapes: Tensor, bev_level_start_index: Tensor, img_value: Tensor,
                img_reference_points: Tensor, img_spatial_shapes: Tensor,
                img_level_start_index: Tensor, inference: bool = False) -> Tensor:
        """Run the layer.

        Args:
            query (Tensor): (B, N, C) BEV queries, N = H * W in row-major order.
            query_pos (Tensor): (B, N, C) positional encoding added for the self-attention
                offsets and weights only.
            bev_reference_points (Tensor): (B or 1, N, 1, 2) normalised (x, y) cell centres.
            bev_spatial_shapes (Tensor): (1, 2) long, the BEV (H, W).
            bev_level_start_index (Tensor): (1,) long, zeros.
            img_value (Tensor): (B, S, C) flattened image features of all levels,
                S = sum_l h_l * w_l.
            img_reference_points (Tensor): (B, N, L, 2) normalised (u, v) image locations.
            img_spatial_shapes (Tensor): (L, 2) long, (h_l, w_l) per level.
            img_level_start_index (Tensor): (L,) long, offset of each level inside ``img_value``.
            inference (bool): eval-mode path (:meth:`forward_inference`, equal up to float
                rounding). Defaults to False.

        Returns:
            Tensor: (B, N, C) updated BEV queries.
        """
        batch_size = query.shape[0]
        if bev_reference_points.shape[0] != batch_size:
            bev_reference_points = bev_reference_points.expand(batch_size, -1, -1, -1)
        if inference:
            return self.forward_inference(query, query_pos, bev_reference_points,
                                          bev_spatial_shapes, bev_level_start_index, img_value,
                                          img_reference_points, img_spatial_shapes,
                                          img_level_start_index)
        self_out = self.self_attn(query=query,
                                  value=query,
                                  identity=query,
                                  query_pos=query_pos,
                                  reference_points=bev_reference_points,
                                  spatial_shapes=bev_spatial_shapes,
                                  level_start_index=bev_level_start_index)
        cross_out = self.cross_attn(query=self.norm1(self_out),
                                    value=img_value,
                                    identity=self_out,
                                    reference_points=img_reference_points,
                                    spatial_shapes=img_spatial_shapes,
                                    level_start_index=img_level_start_index)
        return self.norm3(self.ffn(self.norm2(cross_out)))

    def forward_inference(self, query: Tensor, query_pos: Tensor, bev_reference_points: Tensor,
                          bev_spatial_shapes: Tensor, bev_level_start_index: Tensor,
                          img_value: Tensor, img_reference_points: Tensor,
                          img_spatial_shapes: Tensor, img_level_start_index: Tensor) -> Tensor:
        """:meth:`forward` in eval mode, query chunk by query chunk (same arguments).

        Both attentions project their values once (:func:`project_values`); everything after
        that is per query, so it runs on chunks of :data:`INFERENCE_CHUNK_BYTES`: offsets,
        weights, the gather-based deformable core (:func:`attend`), the residuals, the norms
        and the FFN. Dropout is the identity in eval mode. Equal to :meth:`forward` up to
        float rounding (docs/deployment.md "Exact inference path").
        """
        if self.training:
            raise RuntimeError('HeightGuidedTransformerLayer.forward_inference is the eval-mode '
                               'path; call model.eval() first')
        batch_size, num_query, channels = query.shape
        if bev_reference_points.shape[0] != batch_size:
            bev_reference_points = bev_reference_points.expand(batch_size, -1, -1, -1)
        self_value = project_values(self.self_attn, query)
        cross_value = project_values(self.cross_attn, img_value)
        output = torch.empty_like(query)
        chunk = max(1, INFERENCE_CHUNK_BYTES // (batch_size * channels * query.element_size()))
        for start in range(0, num_query, chunk):
            rows = slice(start, start + chunk)
            identity = query[:, rows]
            offset_query = identity if query_pos is None else identity + query_pos[:, rows]
            self_out = attend(self.self_attn, offset_query, self_value,
                              bev_reference_points[:, rows], bev_spatial_shapes,
                              bev_level_start_index).add_(identity)
            cross_out = attend(self.cross_attn, self.norm1(self_out), cross_value,
                               img_reference_points[:, rows], img_spatial_shapes,
                               img_level_start_index).add_(self_out)
            output[:, rows] = self.norm3(self.ffn(self.norm2(cross_out)))
        return output

