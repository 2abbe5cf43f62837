# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Height-guided deformable transformer: learned BEV queries read the image where the predicted
road height says each BEV cell is (HeightLane's spatial transform,
docs/paper_vs_official.md "Transformer and LSPE")."""
from typing import List, Mapping, Optional, Sequence, Tuple, Union

import torch
from mmengine.model import BaseModule, ModuleList
from torch import Tensor, nn

from ...registry import MODELS
from ...structures.bev_grid import BEVGrid
from ..utils.projection import CONVENTIONS, project_to_feature

QUERY_CONTENTS = ('embedding', 'embedding+hsdf')


@MODELS.register_module()
class HeightGuidedTransformer(BaseModule):
    """Stack of :class:`HeightGuidedTransformerLayer` over learned BEV queries.

    The queries are an ``nn.Embedding(H * W, C)`` (one per BEV cell, row-major); with
    ``query_content='embedding+hsdf'`` the rendered HSDF feature is added to them. Each cell
    centre ``(x, y)`` of the BEV grid is lifted to
    ``(x, y, height[i, j])`` with the predicted height map and projected into the level-0 image
    feature map with :func:`project_to_feature`; the same normalised point is used for every
    level. The height map is **not** detached: the cross-attention loss back-propagates through
    the sampling locations into the height map (and the HSDF branch behind it).

    The reference points are not clamped (as in the official code). Points behind the camera
    (depth < 1e-3) are not treated either: their depth is clamped to 1e-3 inside the projection,
    which throws them far outside [0, 1], where the deformable attention samples zero padding.
    For a forward-looking camera and the OpenLane grid (forward 3-103 m) no cell reaches that
    case in practice.

    Args:
        bev_grid (dict | BEVGrid): the shared BEV grid (H rows x W columns).
        embed_dims (int): channels C of queries, encoding and image features.
        num_layers (int): number of layers (official: 2 for base, 4 for FPN).
        layer_cfg (dict): config of each layer; ``type`` defaults to
            ``'HeightGuidedTransformerLayer'`` and ``embed_dims`` to ``embed_dims``.
        projection_convention (str): ``'paper'`` (align_corners=False, consistent with mmcv's
            deformable attention) or ``'official'`` (``u / (W_f - 1)``, the released
            checkpoints). Defaults to ``'paper'``.
        query_content (str): ``'embedding'``: the learned embedding is the only query content,
            as in the authors' code; ``'embedding+hsdf'``: the rendered HSDF feature is added to
            it (one reading of the paper's Fig. 2, whose text has the heatmap predicted from
            F_hsdf enter the queries as a positional encoding only; same parameters).
            Defaults to ``'embedding'`` (docs/paper_vs_official.md, "BEV query content").
        init_cfg (dict, optional): mmengine init config. Defaults to None.
    """

    def __init__(self,
                 bev_grid: Union[Mapping, BEVGrid],
                 embed_dims: int,
                 num_layers: int,
                 layer_cfg: Mapping,
                 projection_convention: str = 'paper',
                 query_content: str = 'embedding',
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        if query_content not in QUERY_CONTENTS:
            raise ValueError(f'HeightGuidedTransformer: query_content must be one of '
                             f'{QUERY_CONTENTS}, got {query_content!r}')
        self.query_content = query_content
        if projection_convention not in CONVENTIONS:
            raise ValueError(f'HeightGuidedTransformer: projection_convention must be one of '
                             f'{CONVENTIONS}, got {projection_convention!r}')
        if not isinstance(num_layers, int) or num_layers <= 0:
            raise ValueError(f'HeightGuidedTransformer: num_layers must be a positive int, '
                             f'got {num_layers!r}')
        self.grid = BEVGrid.from_cfg(bev_grid)
        self.embed_dims = embed_dims
        self.projection_convention = projection_convention
        num_rows, num_cols = self.grid.shape
        self.query_embedding = nn.Embedding(num_rows * num_cols, embed_dims)
        layer_cfg = dict(layer_cfg)
        layer_cfg.setdefault('type', 'HeightGuidedTransformerLayer')
        layer_cfg.setdefault('embed_dims', embed_dims)
        if layer_cfg['embed_dims'] != embed_dims:
            raise ValueError(f'HeightGuidedTransformer: layer_cfg.embed_dims '
                             f'({layer_cfg["embed_dims"]}) differs from embed_dims ({embed_dims})')
        self.layers = ModuleList([MODELS.build(dict(layer_cfg)) for _ in range(num_layers)])
        self.num_levels = self.layers[0].num_levels

        x, y = self.grid.cell_centers()
        cell_xy = torch.stack((torch.from_numpy(x), torch.from_numpy(y)), -1).float()
        self.register_buffer('cell_xy', cell_xy.reshape(-1, 2), persistent=False)
        rows, cols = torch.meshgrid(torch.arange(num_rows, dtype=torch.float32),
                                    torch.arange(num_cols, dtype=torch.float32),
                                    indexing='ij')
        bev_reference = torch.stack(((cols + 0.5) / num_cols, (rows + 0.5) / num_rows), -1)
        self.register_buffer('bev_reference_points',
                             bev_reference.reshape(1, -1, 1, 2),
                             persistent=False)

    def forward(self,
                img_feats: Sequence[Tensor],
                height: Tensor,
                bev_pos: Tensor,
                intrinsic: Tensor,
                ground2cam: Tensor,
                input_size: Sequence[int],
                hsdf_feat: Optional[Tensor] = None,
                inference: bool = False) -> Tensor:
        """Lift the image features to the BEV grid.

        Args:
            img_feats (Sequence[Tensor]): ``num_levels`` tensors (B, C, h_l, w_l), level 0 the
                one the projection is normalised to.
            height (Tensor): (B, 1, H, W) predicted road height in metres (not detached).
            bev_pos (Tensor): (B, H * W, C) positional encoding of the BEV queries (LSPE).
            intrinsic (Tensor): (B, 3, 3) K of the network input image.
            ground2cam (Tensor): (B, 4, 4) ground -> OpenCV camera.
            input_size (Sequence[int]): (H_in, W_in) of the network input.
            hsdf_feat (Tensor, optional): (B, C, H, W) rendered HSDF feature, required when
                ``query_content='embedding+hsdf'``.
            inference (bool): eval-mode path of the layers (the gather-based deformable
                attention core on CPU, query chunks; equal up to float rounding), returning
                the BEV feature as a channels-last view. Defaults to False.

        Returns:
            Tensor: (B, C, H, W) BEV feature.
        """
        num_rows, num_cols = self.grid.shape
        batch_size = self._check_inputs(img_feats, height, bev_pos)
        img_reference_points = self.reference_points(height, intrinsic, ground2cam, input_size,
                                                     tuple(img_feats[0].shape[-2:]))
        img_reference_points = img_reference_points.unsqueeze(2).expand(-1, -1, self.num_levels, -1)
        img_value, img_spatial_shapes, img_level_start_index = self._flatten_levels(img_feats)
        device = img_value.device
        bev_spatial_shapes = torch.tensor([[num_rows, num_cols]], dtype=torch.long, device=device)
        bev_level_start_index = torch.zeros(1, dtype=torch.long, device=device)
        query = self.query_embedding.weight.unsqueeze(0).expand(batch_size, -1, -1)
        if self.query_content == 'embedding+hsdf':
            expected = (batch_size, self.embed_dims, num_rows, num_cols)
            if hsdf_feat is None or tuple(hsdf_feat.shape) != expected:
                shape = None if hsdf_feat is None else tuple(hsdf_feat.shape)
                raise ValueError(f'HeightGuidedTransformer.forward: query_content='
                                 f'"embedding+hsdf" needs hsdf_feat of shape {expected}, '
                                 f'got {shape}')
            query = query + hsdf_feat.flatten(2).transpose(1, 2)
        for layer in self.layers:
            query = layer(query=query,
                          query_pos=bev_pos,
                          bev_reference_points=self.bev_reference_points,
                          bev_spatial_shapes=bev_spatial_shapes,
                          bev_level_start_index=bev_level_start_index,
                          img_value=img_value,
                          img_reference_points=img_reference_points,
                          img_spatial_shapes=img_spatial_shapes,
                          img_level_start_index=img_level_start_index,
                          inference=inference)
        if inference:
            # eval only: the channels-last view, without a copy (the lane head's inference path
            # reads it as (B, H, W, C) rows)
            return query.view(batch_size, num_rows, num_cols, self.embed_dims).permute(0, 3, 1, 2)
        # contiguous (B, C, H, W): a permuted view is channels-last, which runs the lane head's
        # convolutions channels-last and gives their 1 x 1 weights gradients with other strides
        # than the weights (DDP: "Grad strides do not match bucket view strides")
        return query.permute(0, 2, 1).reshape(batch_size, self.embed_dims, num_rows,
                                              num_cols).contiguous()

    def reference_points(self, height: Tensor, intrinsic: Tensor, ground2cam: Tensor,
                         input_size: Sequence[int], feat_size: Sequence[int]) -> Tensor:
        """Height-guided reference points of every BEV cell.

        Args:
            height (Tensor): (B, 1, H, W) road height in metres.
            intrinsic (Tensor): (B, 3, 3) K of the network input image.
            ground2cam (Tensor): (B, 4, 4) ground -> OpenCV camera.
            input_size (Sequence[int]): (H_in, W_in) of the network input.
            feat_size (Sequence[int]): (h_0, w_0) of the feature map the points are normalised to.

        Returns:
            Tensor: (B, H * W, 2) normalised (u, v) feature locations, not clamped.
        """
        batch_size = height.shape[0]
        cell_xy = self.cell_xy.to(height.dtype).unsqueeze(0).expand(batch_size, -1, -1)
        points = torch.cat((cell_xy, height.flatten(1).unsqueeze(-1)), dim=-1)
        loc, _, _ = project_to_feature(points,
                                       intrinsic,
                                       ground2cam,
                                       input_size,
                                       feat_size,
                                       convention=self.projection_convention)
        return loc

    @staticmethod
    def _flatten_levels(img_feats: Sequence[Tensor]) -> Tuple[Tensor, Tensor, Tensor]:
        """(B, S, C) value, (L, 2) long spatial shapes and (L,) long level start indices."""
        device = img_feats[0].device
        spatial_shapes = torch.tensor([tuple(feat.shape[-2:]) for feat in img_feats],
                                      dtype=torch.long,
                                      device=device)
        level_sizes = spatial_shapes.prod(1)
        level_start_index = torch.cat((level_sizes.new_zeros(1), level_sizes.cumsum(0)[:-1]))
        value = torch.cat([feat.flatten(2).transpose(1, 2) for feat in img_feats], dim=1)
        return value, spatial_shapes, level_start_index

    def _check_inputs(self, img_feats: Sequence[Tensor], height: Tensor, bev_pos: Tensor) -> int:
        """Validate the forward inputs and return the batch size."""
        num_rows, num_cols = self.grid.shape
        if not isinstance(img_feats, (list, tuple)) or len(img_feats) != self.num_levels:
            count = len(img_feats) if isinstance(img_feats, (list, tuple)) else type(img_feats)
            raise ValueError(f'HeightGuidedTransformer.forward: img_feats must be a list of '
                             f'{self.num_levels} feature maps, got {count}')
        if not isinstance(height, Tensor) or height.dim() != 4 or tuple(
                height.shape[1:]) != (1, num_rows, num_cols):
            shape = tuple(height.shape) if isinstance(height, Tensor) else type(height).__name__
            raise ValueError(f'HeightGuidedTransformer.forward: height must have shape '
                             f'(B, 1, {num_rows}, {num_cols}), got {shape}')
        batch_size = height.shape[0]
        feat_shapes: List[tuple] = [tuple(feat.shape) for feat in img_feats]
        for level, shape in enumerate(feat_shapes):
            if len(shape) != 4 or shape[0] != batch_size or shape[1] != self.embed_dims:
                raise ValueError(f'HeightGuidedTransformer.forward: img_feats[{level}] must have '
                                 f'shape ({batch_size}, {self.embed_dims}, h, w), got {shape}')
        expected = (batch_size, num_rows * num_cols, self.embed_dims)
        if tuple(bev_pos.shape) != expected:
            raise ValueError(f'HeightGuidedTransformer.forward: bev_pos must have shape '
                             f'{expected}, got {tuple(bev_pos.shape)}')
        return batch_size
