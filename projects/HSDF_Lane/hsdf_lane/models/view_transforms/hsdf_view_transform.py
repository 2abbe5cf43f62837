# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""HSDF view transform: dense vertical sampling -> HSDF field -> rendering (+ its losses)."""
from typing import Dict, Optional

from mmengine.model import BaseModule
from torch import Tensor

from ...registry import MODELS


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

    @property
    def grid(self):
        """The BEV grid (:class:`BEVGrid`) shared by all sub-modules."""
        return self.sampler.grid

    def forward(self, img_feat: Tensor, intrinsic: Tensor, ground2cam: Tensor) -> Dict[str, Tensor]:
        """Run sampler, field and renderer.

        Args:
            img_feat (Tensor): (B, C, H_f, W_f) image features.
            intrinsic (Tensor): (B, 3, 3) K for the network input.
            ground2cam (Tensor): (B, 4, 4) ground -> OpenCV camera.

        Returns:
            dict[str, Tensor]: ``height`` (B, 1, H, W), ``height_raw`` (B, 1, H, W),
            ``features`` (B, C, H, W) F_hsdf, ``hsdf`` (B, N, H, W) s (0 at padding slots),
            ``z`` (N, H, W), ``sample_mask`` (N, H, W), ``in_image`` (B, N, H, W),
            ``weights`` (B, N, H, W).
        """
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

