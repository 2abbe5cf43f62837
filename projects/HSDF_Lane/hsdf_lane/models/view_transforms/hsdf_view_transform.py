# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""HSDF view transform: dense vertical sampling -> HSDF field -> rendering (+ its losses)."""
from typing import Dict, Optional, Tuple

import torch
from mmengine.model import BaseModule
from torch import Tensor

from ...registry import MODELS
from ..utils.bilinear_taps import bilinear_taps, gather_taps
from ..utils.camera_cache import CameraCache, camera_key
from ..utils.projection import project_to_feature

# the inference path runs the field on chunks of samples whose temporaries stay below this many
# bytes (under glibc's largest mmap threshold, so they reuse freed heap memory)
INFERENCE_CHUNK_BYTES = 16 << 20


@MODELS.register_module()
class HSDFViewTransform(BaseModule):
    """Lifts an image feature map to the BEV through the HSDF (paper Sec. 3.2-3.3).

    The sampler, field and renderer are built from sub-configs; the BEV grid of the field is
    the sampler's, so it is configured once.

    Args:
        sampler (dict): config of :class:`DenseVerticalSampler`.
        field (dict): config of :class:`HSDFField` (``bev_grid`` and ``in_channels`` are filled
            in from the sampler and ``in_channels`` when missing).
        renderer (dict): config of :class:`HSDFRenderer` (``feat_channels`` filled in).
        in_channels (int): C of the image features.
        loss_render (dict, optional): config of the rendered-height loss.
        loss_field (dict, optional): config of the per-sample HSDF loss.
        loss_eikonal (dict, optional): config of the height-directional eikonal loss.
        init_cfg (dict, optional): mmengine init config.
    """

    def __init__(self,
                 sampler: dict,
                 field: dict,
                 renderer: dict,
                 in_channels: int,
                 loss_render: Optional[dict] = None,
                 loss_field: Optional[dict] = None,
                 loss_eikonal: Optional[dict] = None,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.sampler = MODELS.build(sampler)
        field = dict(field)
        field.setdefault('bev_grid', self.sampler.grid.to_cfg())
        field.setdefault('in_channels', in_channels)
        self.field = MODELS.build(field)
        renderer = dict(renderer)
        renderer.setdefault('feat_channels', in_channels)
        self.renderer = MODELS.build(renderer)
        self.loss_render = MODELS.build(loss_render) if loss_render else None
        self.loss_field = MODELS.build(loss_field) if loss_field else None
        self.loss_eikonal = MODELS.build(loss_eikonal) if loss_eikonal else None
        flat_index = self.sampler.sample_mask.flatten().nonzero().squeeze(1)
        self.register_buffer('valid_index', flat_index, persistent=False)
        coords = self.field.normalized_coords(
            self.sampler.points.view(-1, 3)[flat_index],
            self.sampler.relative_z.flatten()[flat_index])
        self.register_buffer('valid_coords', coords, persistent=False)
        # inference path: the valid samples grouped by BEV cell (slots in increasing order) and
        # the start of each cell's 4 * N(x) bilinear taps in that order
        num_cells = self.sampler.z_samples[0].numel()
        cells = flat_index % num_cells
        self.register_buffer('cell_order', torch.argsort(cells, stable=True), persistent=False)
        counts = torch.bincount(cells, minlength=num_cells)
        self.register_buffer('cell_offsets',
                             torch.cat((counts.new_zeros(1), 4 * counts.cumsum(0)[:-1])),
                             persistent=False)
        self.camera_cache = CameraCache()

    @property
    def grid(self):
        """The BEV grid (:class:`BEVGrid`) shared by all sub-modules."""
        return self.sampler.grid

    def forward(self, img_feat: Tensor, intrinsic: Tensor, ground2cam: Tensor,
                inference: bool = False) -> Dict[str, Tensor]:
        """Run sampler, field and renderer.

        Args:
            img_feat (Tensor): (B, C, H_f, W_f) image features.
            intrinsic (Tensor): (B, 3, 3) K for the network input.
            ground2cam (Tensor): (B, 4, 4) ground -> OpenCV camera.
            inference (bool): the eval-mode inference path (:meth:`forward_inference`), which
                returns ``height`` and ``features`` only. Defaults to False.

        Returns:
            dict[str, Tensor]: ``height`` (B, 1, H, W), ``height_raw`` (B, 1, H, W),
            ``features`` (B, C, H, W) F_hsdf, ``hsdf`` (B, N, H, W) s (0 at padding slots),
            ``z`` (N, H, W), ``sample_mask`` (N, H, W), ``in_image`` (B, N, H, W),
            ``weights`` (B, N, H, W).
        """
        if inference:
            return self.forward_inference(img_feat, intrinsic, ground2cam)
        sampled = self.sampler(img_feat, intrinsic, ground2cam)
        volume = sampled['volume']
        batch, channels, num_max, height, width = volume.shape
        # (B, C, N*H*W) -> (B, M, C) for the M valid slots only.
        valid_feats = volume.flatten(2).index_select(2, self.valid_index).transpose(1, 2)
        coords = self.valid_coords[None].expand(batch, -1, -1)
        valid_s = self.field(valid_feats, coords)
        hsdf = valid_s.new_zeros(batch, num_max * height * width)
        hsdf = hsdf.index_copy(1, self.valid_index, valid_s).view(batch, num_max, height, width)
        rendered = self.renderer(hsdf, sampled['z'], sampled['sample_mask'], volume,
                                 sampled['relative_span'])
        return dict(
            height=rendered['height'],
            height_raw=rendered['height_raw'],
            features=rendered['features'],
            weights=rendered['weights'],
            hsdf=hsdf,
            z=sampled['z'],
            sample_mask=sampled['sample_mask'],
            in_image=sampled['in_image'])

    def forward_inference(self, img_feat: Tensor, intrinsic: Tensor,
                          ground2cam: Tensor) -> Dict[str, Tensor]:
        """The height map and F_hsdf only, without the dense feature volume (eval mode).

        Equal to :meth:`forward`'s ``height`` and ``features`` up to float rounding
        (docs/deployment.md "Exact inference path"):

        * the bilinear taps of the valid samples (the only samples the field and the renderer
          use) come from the camera-keyed :attr:`camera_cache`;
        * the compression Linear runs on the H_f x W_f feature map before the sampling
          (sampling and Linear are both linear), not on every sample;
        * ``F~ = sum_k w_k V_k`` (eq. 9) is one weighted gather of the image features over each
          cell's taps, so the (B, C, N, H, W) volume is never built.

        Args:
            img_feat (Tensor): (B, C, H_f, W_f) image features.
            intrinsic (Tensor): (B, 3, 3) K for the network input.
            ground2cam (Tensor): (B, 4, 4) ground -> OpenCV camera.

        Returns:
            dict[str, Tensor]: ``height`` (B, 1, H, W) and ``features`` (B, C, H, W).
        """
        if self.training:
            raise RuntimeError('HSDFViewTransform.forward_inference is the eval-mode path; '
                               'call model.eval() first (training uses forward)')
        if not isinstance(img_feat, Tensor) or img_feat.dim() != 4:
            shape = tuple(img_feat.shape) if isinstance(img_feat, Tensor) else type(img_feat)
            raise ValueError(f'img_feat must be a (B, C, H_f, W_f) tensor, got {shape}')
        heights, features = [], []
        for index in range(img_feat.shape[0]):
            height, feature = self._infer_one(img_feat[index], intrinsic[index:index + 1],
                                              ground2cam[index:index + 1])
            heights.append(height)
            features.append(feature)
        return dict(height=torch.cat(heights), features=torch.cat(features))

    def _sample_taps(self, intrinsic: Tensor, ground2cam: Tensor,
                     feat_size: Tuple[int, int], dtype: torch.dtype) -> Tuple[Tensor, ...]:
        """Bilinear taps of the valid samples for one camera (cached by its values).

        Returns:
            tuple[Tensor, Tensor, Tensor, Tensor]: ``index`` / ``weight`` (M, 4) in sample
            order and ``cell_index`` / ``cell_weight`` (M, 4) in :attr:`cell_order`.
        """
        sampler = self.sampler
        align = sampler.projection_convention == 'official'

        def compute() -> Tuple[Tensor, ...]:
            points = sampler.points.view(-1, 3).index_select(0, self.valid_index)
            loc, _, _ = project_to_feature(points, intrinsic, ground2cam, sampler.input_size,
                                           feat_size, convention=sampler.projection_convention)
            index, weight = bilinear_taps((loc[0] * 2 - 1).to(dtype), feat_size, align)
            return (index, weight, index.index_select(0, self.cell_order),
                    weight.index_select(0, self.cell_order))

        key = camera_key(intrinsic, ground2cam, tuple(feat_size), str(intrinsic.device), dtype,
                         sampler.projection_convention)
        return self.camera_cache.get(key, compute)

    def _infer_one(self, img_feat: Tensor, intrinsic: Tensor,
                   ground2cam: Tensor) -> Tuple[Tensor, Tensor]:
        """:meth:`forward_inference` for one (C, H_f, W_f) feature map and its (1, ...) camera."""
        channels, feat_h, feat_w = img_feat.shape
        num_max, height, width = self.sampler.z_samples.shape
        index, weight, cell_index, cell_weight = self._sample_taps(
            intrinsic, ground2cam, (feat_h, feat_w), img_feat.dtype)
        with torch.autocast(device_type=img_feat.device.type, enabled=False):
            table = img_feat.float().flatten(1).t().contiguous()  # (P, C) pixel rows
        linear = self.field.compress_linear
        if linear is not None:
            # Linear(sample(f)) = sample(W f) + b: W is applied to the P pixels, not M samples
            table_proj = torch.mm(table, linear.weight.t().to(table.dtype))
        num_valid = index.shape[0]
        valid_s = None
        # the field runs on chunks of samples (temporaries below INFERENCE_CHUNK_BYTES)
        chunk = max(1, INFERENCE_CHUNK_BYTES // (4 * (2 * self.field.fused_channels + 256)))
        for start in range(0, num_valid, chunk):
            rows = slice(start, start + chunk)
            if linear is None:
                projected = gather_taps(table, index[rows], weight[rows])
            else:
                projected = gather_taps(table_proj, index[rows], weight[rows]).add_(linear.bias)
            chunk_s = self.field.forward_projected(projected, self.valid_coords[rows])
            if valid_s is None:
                valid_s = chunk_s.new_empty(num_valid)
            valid_s[rows] = chunk_s
        hsdf = valid_s.new_zeros(num_max * height * width)
        hsdf = hsdf.index_copy(0, self.valid_index, valid_s).view(1, num_max, height, width)
        renderer = self.renderer
        height_map, _, weights = renderer.render_height(hsdf, self.sampler.z_samples,
                                                        self.sampler.sample_mask,
                                                        self.sampler.relative_span)
        with torch.autocast(device_type=img_feat.device.type, enabled=False):
            sample_w = weights.flatten().index_select(0, self.valid_index)
            tap_w = cell_weight * sample_w.index_select(0, self.cell_order)[:, None]
            features_raw = gather_taps(table, cell_index.flatten(), tap_w.flatten(),
                                       self.cell_offsets)  # (H * W, C)
            features_raw = features_raw.t().reshape(1, channels, height, width).contiguous()
        return height_map, renderer.refine_features(features_raw, img_feat.dtype)

    def loss(self, outputs: Dict[str, Tensor], gt_height: Tensor,
             gt_mask: Tensor) -> Dict[str, Tensor]:
        """The geometry losses L_render, L_hsdf and L_eik (weights from their configs).

        Args:
            outputs (dict[str, Tensor]): the output of :meth:`forward`.
            gt_height (Tensor): (B, 1, H, W) ground-truth road height.
            gt_mask (Tensor): (B, 1, H, W) valid ground-truth cells (0/1 or bool).

        Returns:
            dict[str, Tensor]: ``loss_hsdf_render``, ``loss_hsdf_field``,
            ``loss_hsdf_eikonal`` for the configured losses.
        """
        expected = tuple(outputs['height'].shape)
        for name, value in (('gt_height', gt_height), ('gt_mask', gt_mask)):
            if tuple(value.shape) != expected:
                raise ValueError(f'{name} must have shape {expected}, got {tuple(value.shape)}')
        losses = {}
        if self.loss_render is not None:
            losses['loss_hsdf_render'] = self.loss_render(outputs['height'], gt_height, gt_mask)
        if self.loss_field is not None:
            losses['loss_hsdf_field'] = self.loss_field(outputs['hsdf'], outputs['z'],
                                                        outputs['sample_mask'], gt_height,
                                                        gt_mask)
        if self.loss_eikonal is not None:
            losses['loss_hsdf_eikonal'] = self.loss_eikonal(outputs['hsdf'], outputs['z'],
                                                            outputs['sample_mask'], gt_mask)
        return losses


def oracle_hsdf(z: Tensor, surface: Tensor) -> Tensor:
    """The exact HSDF ``s = z - h(x, y)`` of a surface (used by checks and tests).

    Args:
        z (Tensor): (N, H, W) sample heights.
        surface (Tensor): (B, 1, H, W) or (B, H, W) surface heights.

    Returns:
        Tensor: (B, N, H, W).
    """
    if surface.dim() == 4:
        surface = surface[:, 0]
    return z[None] - surface[:, None]

