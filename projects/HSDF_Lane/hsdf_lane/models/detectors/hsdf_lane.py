# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The HSDF-Lane detector (paper Sec. 3, Fig. 2)."""
import copy
from typing import Dict, Optional, Sequence, Tuple, Union

import torch
from mmengine.model import BaseModel
from mmengine.structures import PixelData
from torch import Tensor

from ...registry import MODELS, TASK_UTILS
from ...structures.lane_data_sample import LaneSampleList as SampleList
from ..utils.official_checkpoint import check_official_weights_fit
from .fast_inference import fast_inference_context

INFERENCE_PATHS = ('exact', 'training_graph')


@MODELS.register_module()
class HSDFLane(BaseModel):
    """Monocular 3D lane detector with a height-aligned signed distance field.

    Data flow: image -> ``backbone`` (-> ``neck``) -> ``view_transform`` (dense vertical
    sampling, HSDF MLP, rendering: height map H and surface feature F_hsdf) ->
    ``heatmap_head`` (lane heatmap M from F_hsdf) -> ``lspe`` (p_bev = p_geo + M v) ->
    ``transformer`` (learned BEV queries, deformable self-attention, cross-attention at the
    projections of (x, y, H)) -> ``lane_head`` (seg, embedding, offset) -> ``post_processor``
    (3D lanes in the ground frame, z from H). ``aux_head_2d`` supervises the image feature
    during training only.

    The BEV grid and the network input size are given once (``bev_grid``, ``input_size``) and
    pushed into every sub-module config that needs them.

    Args:
        bev_grid (dict): the BEV grid (see :class:`BEVGrid`).
        input_size (Sequence[int]): (H, W) of the network input.
        backbone (dict): image backbone config (e.g. ``mmdet.ResNet``).
        view_transform (dict): :class:`HSDFViewTransform` config (or another view transform
            with the same outputs, e.g. :class:`DirectHeightViewTransform`).
        heatmap_head (dict, optional): :class:`LaneHeatmapHead` config; None removes the
            heatmap and its loss (only with an LSPE that does not read it,
            ``semantic_encoding='none'``).
        lspe (dict): :class:`LSPE` config.
        transformer (dict): :class:`HeightGuidedTransformer` config.
        lane_head (dict): :class:`BEVLaneHead` config.
        post_processor (dict): :class:`LanePostProcessor` config (TASK_UTILS).
        neck (dict, optional): e.g. ``mmdet.FPN``. Defaults to None.
        aux_head_2d (dict, optional): :class:`ImageLaneAuxHead` config. Defaults to None.
        hsdf_feature_level (int): index of the backbone/neck output used for the HSDF
            sampling and the 2D head (the other outputs only feed the transformer).
            Defaults to 0.
        data_preprocessor (dict, optional): :class:`LaneDataPreprocessor` config.
        init_cfg (dict, optional): mmengine init config.
        train_cfg (dict, optional): accepted as mmdet3d detectors accept it (mmdet3d's
            ``init_model`` sets ``model.train_cfg=None``); kept as ``self.train_cfg``, unused.
        test_cfg (dict, optional): how :meth:`predict` runs the network (the post-processing
            is configured by ``post_processor``; docs/deployment.md "Inference paths"):

            - ``inference_path``: ``'exact'`` (default) computes only what ``predict``
              returns, equal to the training graph up to float rounding
              (:meth:`forward_inference`); ``'training_graph'`` runs :meth:`_forward`.
            - ``fast`` (bool): on top of the exact path, the changes that move the outputs
              slightly (:meth:`forward_inference`). Defaults to False.
            - ``camera_cache`` (bool): keep the camera-only geometry per distinct camera.
              Defaults to True.
    """

    def __init__(self,
                 bev_grid: dict,
                 input_size: Sequence[int],
                 backbone: dict,
                 view_transform: dict,
                 heatmap_head: Optional[dict],
                 lspe: dict,
                 transformer: dict,
                 lane_head: dict,
                 post_processor: dict,
                 neck: Optional[dict] = None,
                 aux_head_2d: Optional[dict] = None,
                 hsdf_feature_level: int = 0,
                 data_preprocessor: Optional[dict] = None,
                 init_cfg: Optional[dict] = None,
                 train_cfg: Optional[dict] = None,
                 test_cfg: Optional[dict] = None) -> None:
        if data_preprocessor is None:
            data_preprocessor = dict(type='LaneDataPreprocessor')
        super().__init__(data_preprocessor=data_preprocessor, init_cfg=init_cfg)
        if bev_grid is None or input_size is None:
            raise ValueError('HSDFLane needs bev_grid and input_size; experiment configs pass '
                             'them with model = dict(bev_grid={{_base_.bev_grid}}, '
                             'input_size={{_base_.input_size}})')
        self.bev_grid = dict(bev_grid)
        self.input_size = tuple(int(v) for v in input_size)
        self.hsdf_feature_level = hsdf_feature_level
        self.train_cfg, self.test_cfg = train_cfg, test_cfg
        self._inference_options()  # validate test_cfg early
        self.backbone = MODELS.build(backbone)
        self.neck = MODELS.build(neck) if neck is not None else None
        view_transform = copy.deepcopy(view_transform)
        view_transform['sampler'].setdefault('bev_grid', self.bev_grid)
        view_transform['sampler'].setdefault('input_size', self.input_size)
        self.view_transform = MODELS.build(view_transform)
        self.heatmap_head = MODELS.build(heatmap_head) if heatmap_head is not None else None
        self.lspe = MODELS.build(self._with_grid(lspe))
        if self.heatmap_head is None and getattr(self.lspe, 'uses_heatmap', True):
            raise ValueError('HSDFLane: heatmap_head=None needs an LSPE that does not read the '
                             "heatmap (lspe.semantic_encoding='none')")
        self.transformer = MODELS.build(self._with_grid(transformer))
        self.lane_head = MODELS.build(lane_head)
        self.aux_head_2d = MODELS.build(aux_head_2d) if aux_head_2d is not None else None
        self.post_processor = TASK_UTILS.build(self._with_grid(post_processor))

    def _inference_options(self) -> Dict[str, object]:
        """``test_cfg``'s inference keys with their defaults (ValueError on bad values)."""
        cfg = dict(self.test_cfg or {})
        options = dict(inference_path=cfg.get('inference_path', 'exact'),
                       fast=cfg.get('fast', False),
                       camera_cache=cfg.get('camera_cache', True))
        if options['inference_path'] not in INFERENCE_PATHS:
            raise ValueError(f'HSDFLane: test_cfg.inference_path must be one of '
                             f'{INFERENCE_PATHS}, got {options["inference_path"]!r}')
        for key in ('fast', 'camera_cache'):
            if not isinstance(options[key], bool):
                raise ValueError(f'HSDFLane: test_cfg.{key} must be True or False, '
                                 f'got {options[key]!r}')
        if options['fast'] and options['inference_path'] != 'exact':
            raise ValueError('HSDFLane: test_cfg.fast=True builds on '
                             "test_cfg.inference_path='exact'")
        return options

    def _with_grid(self, cfg: dict) -> dict:
        cfg = copy.deepcopy(cfg)
        cfg.setdefault('bev_grid', self.bev_grid)
        return cfg

    def _load_from_state_dict(self, state_dict: dict, prefix: str, *args, **kwargs) -> None:
        """Refuse official-layout weights this model cannot hold (paper-default LSPE p_geo or
        learnable temperature), naming the ``*_official`` config; then load as usual."""
        check_official_weights_fit(self, state_dict, prefix)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    # ------------------------------------------------------------------ network
    def extract_feat(self, inputs: Tensor) -> Tuple[Tensor, ...]:
        """Backbone (+ neck) features.

        Args:
            inputs (Tensor): (B, 3, H_in, W_in) normalised images.

        Returns:
            tuple[Tensor]: feature maps (B, C, h_l, w_l), finest first.
        """
        feats = self.backbone(inputs)
        if self.neck is not None:
            feats = self.neck(feats)
        return tuple(feats)

    def _forward(self, inputs: Tensor, data_samples: Optional[SampleList] = None,
                 with_aux: bool = False) -> Dict[str, Tensor]:
        """The whole network; returns every intermediate output the losses need.

        Args:
            inputs (Tensor): (B, 3, H_in, W_in) normalised images.
            data_samples (list[LaneDataSample]): samples carrying ``intrinsic`` (3, 3) and
                ``ground2cam`` (4, 4) in their metainfo.
            with_aux (bool): also run the 2D auxiliary head.

        Returns:
            dict[str, Tensor]: ``seg``, ``embedding``, ``offset`` (B, k, H, W), ``height``
            (B, 1, H, W), ``heatmap`` (B, 1, H, W) (with a heatmap head), the view-transform
            outputs under
            ``view_transform``, and ``seg_2d``/``embedding_2d`` when ``with_aux``.
        """
        intrinsic, ground2cam = self._checked_cameras(inputs, data_samples)
        outputs, geometry, heatmap, hsdf_feat = self._run_stages(inputs, intrinsic, ground2cam)
        outputs.update(height=geometry['height'], view_transform=geometry)
        if heatmap is not None:
            outputs['heatmap'] = heatmap
        if with_aux and self.aux_head_2d is not None:
            aux = self.aux_head_2d(hsdf_feat)
            outputs.update(seg_2d=aux['seg'], embedding_2d=aux['embedding'])
        return outputs

    def forward_inference(self, inputs: Tensor, data_samples: SampleList,
                          fast: bool = False) -> Dict[str, Tensor]:
        """The network as :meth:`predict` needs it: no 2D head, no loss-only outputs.

        Exact path (``fast=False``): every stage computes only what ``predict`` reads, with
        outputs equal to :meth:`_forward` up to float rounding (docs/deployment.md "Exact
        inference path"): the view transform without its dense volume (camera geometry cached
        per camera), the deformable attentions with a gather-based CPU core, the BEV head's
        upsampled block at native resolution. ``fast=True`` adds
        :func:`fast_inference_context` (numerics move slightly). Needs eval mode.

        Args:
            inputs (Tensor): (B, 3, H_in, W_in) normalised images.
            data_samples (list[LaneDataSample]): with ``intrinsic`` / ``ground2cam``.
            fast (bool): also apply the fast options. Defaults to False.

        Returns:
            dict[str, Tensor]: ``seg``, ``embedding``, ``offset`` (B, k, H, W), ``height``
            (B, 1, H, W) and, with a heatmap head, ``heatmap`` (B, 1, H, W).
        """
        if self.training:
            raise RuntimeError('HSDFLane.forward_inference is the eval-mode path; call '
                               'model.eval() first (training uses _forward)')
        intrinsic, ground2cam = self._checked_cameras(inputs, data_samples)
        cache = getattr(self.view_transform, 'camera_cache', None)
        if cache is not None:
            cache.enabled = self._inference_options()['camera_cache']
        with fast_inference_context(inputs, enabled=fast) as images:
            outputs, geometry, heatmap, _ = self._run_stages(images, intrinsic, ground2cam,
                                                             inference=True)
        outputs['height'] = geometry['height']
        if heatmap is not None:
            outputs['heatmap'] = heatmap
        return {key: value.float() for key, value in outputs.items()}

    def _run_stages(self, inputs: Tensor, intrinsic: Tensor, ground2cam: Tensor,
                    inference: bool = False) -> Tuple[Dict[str, Tensor], dict, Optional[Tensor],
                                                      Tensor]:
        """Backbone -> view transform -> heatmap + LSPE -> transformer -> BEV lane head.

        Args:
            inputs (Tensor): (B, 3, H_in, W_in) normalised images.
            intrinsic (Tensor): (B, 3, 3) K of the network input.
            ground2cam (Tensor): (B, 4, 4) ground -> camera transforms.
            inference (bool): run the stages' exact inference variants (eval mode only; the
                view transforms without one run as in training).

        Returns:
            tuple: the lane head's outputs (dict of (B, k, H, W)), the view-transform outputs
            (dict with ``height`` (B, 1, H, W) and ``features``), the heatmap (B, 1, H, W) or
            None without a heatmap head, and the HSDF-level image feature (B, C, h, w).
        """
        stage_args = dict(inference=True) if inference else {}
        feats = self.extract_feat(inputs)
        hsdf_feat = feats[self.hsdf_feature_level]
        view_args = stage_args if hasattr(self.view_transform, 'forward_inference') else {}
        geometry = self.view_transform(hsdf_feat, intrinsic, ground2cam, **view_args)
        heatmap = (self.heatmap_head(geometry['features'])
                   if self.heatmap_head is not None else None)
        bev_pos = self.lspe(heatmap, geometry['height'])
        bev_feat = self.transformer(list(feats), geometry['height'], bev_pos, intrinsic,
                                    ground2cam, self.input_size,
                                    hsdf_feat=geometry['features'], **stage_args)
        outputs = dict(self.lane_head(bev_feat, **stage_args))
        return outputs, geometry, heatmap, hsdf_feat

    def _checked_cameras(self, inputs: Tensor,
                         data_samples: Optional[SampleList]) -> Tuple[Tensor, Tensor]:
        """Check the (B, 3, H_in, W_in) input size, then stack the samples' cameras."""
        if inputs.dim() != 4 or tuple(inputs.shape[-2:]) != self.input_size:
            raise ValueError(f'HSDFLane: inputs must be (B, 3, {self.input_size[0]}, '
                             f'{self.input_size[1]}) images, got {tuple(inputs.shape)}')
        return self._cameras(data_samples, inputs)

    @staticmethod
    def _cameras(data_samples: Optional[SampleList], inputs: Tensor) -> Tuple[Tensor, Tensor]:
        """Stack ``intrinsic`` (B, 3, 3) and ``ground2cam`` (B, 4, 4) from the samples."""
        if not data_samples or len(data_samples) != inputs.shape[0]:
            raise ValueError('HSDFLane: one data sample with intrinsic and ground2cam '
                             'metainfo is required per image')
        stacked = []
        for key in ('intrinsic', 'ground2cam'):
            values = []
            for sample in data_samples:
                if key not in sample.metainfo:
                    raise ValueError(f'HSDFLane: data sample {sample.metainfo.get("file_path")}'
                                     f' has no {key!r} in its metainfo')
                values.append(torch.as_tensor(sample.metainfo[key], dtype=torch.float32))
            stacked.append(torch.stack(values).to(inputs.device))
        return stacked[0], stacked[1]

    # ------------------------------------------------------------------ modes
    def forward(self, inputs: Union[Tensor, dict], data_samples: Optional[SampleList] = None,
                mode: str = 'tensor'):
        """mmengine entry point: ``'loss'``, ``'predict'`` or ``'tensor'``."""
        if isinstance(inputs, dict):
            inputs = inputs['img']
        if mode == 'loss':
            return self.loss(inputs, data_samples)
        if mode == 'predict':
            return self.predict(inputs, data_samples)
        if mode == 'tensor':
            return self._forward(inputs, data_samples)
        raise ValueError(f'HSDFLane: mode must be "loss", "predict" or "tensor", got {mode!r}')

    def loss(self, inputs: Tensor, data_samples: SampleList) -> Dict[str, Tensor]:
        """Every loss of eq. 13 / S1-S13, each under its own name.

        Args:
            inputs (Tensor): (B, 3, H_in, W_in) normalised images.
            data_samples (list[LaneDataSample]): with ``gt_bev_targets``, ``gt_height_map``
                and, when the 2D head is used, ``gt_image_targets``.

        Returns:
            dict[str, Tensor]: named, weighted losses.
        """
        outputs = self._forward(inputs, data_samples, with_aux=self.aux_head_2d is not None)
        bev = self._stack_pixel_data(data_samples, 'gt_bev_targets',
                                     ('seg', 'instance', 'offset', 'heatmap'))
        height = self._stack_pixel_data(data_samples, 'gt_height_map', ('height', 'mask'))
        losses = dict(self.lane_head.loss(outputs, bev))
        losses.update(self.view_transform.loss(outputs['view_transform'], height['height'],
                                               height['mask']))
        if self.heatmap_head is not None:
            losses.update(self.heatmap_head.loss(outputs['heatmap'], bev['heatmap']))
        if self.aux_head_2d is not None:
            image = self._stack_pixel_data(data_samples, 'gt_image_targets', ('seg', 'instance'))
            losses.update(self.aux_head_2d.loss(
                dict(seg=outputs['seg_2d'], embedding=outputs['embedding_2d']), image))
        return losses

    def predict(self, inputs: Tensor, data_samples: SampleList) -> SampleList:
        """3D lanes and the height map for each sample (the 2D head is skipped).

        In eval mode the network runs :meth:`forward_inference` (``test_cfg.inference_path``
        and ``test_cfg.fast`` choose the path), in train mode :meth:`_forward`.

        Returns:
            list[LaneDataSample]: the input samples with ``pred_lanes_3d`` (points list of
            (n, 3) ground-frame arrays with increasing y, ``scores``, ``labels``) and
            ``pred_height_map`` (``height`` (1, H, W)).
        """
        options = self._inference_options()
        if options['inference_path'] == 'exact' and not self.training:
            outputs = self.forward_inference(inputs, data_samples, fast=options['fast'])
        else:
            outputs = self._forward(inputs, data_samples)
        lanes = self.post_processor(outputs)
        for sample, lanes_3d, height in zip(data_samples, lanes, outputs['height']):
            sample.pred_lanes_3d = lanes_3d
            sample.pred_height_map = PixelData(height=height.detach())
        return data_samples

    @staticmethod
    def _stack_pixel_data(data_samples: SampleList, field: str,
                          keys: Sequence[str]) -> Dict[str, Tensor]:
        """Stack ``sample.<field>.<key>`` over the batch -> {key: (B, ...) tensor}."""
        out = {}
        for key in keys:
            values = []
            for sample in data_samples:
                if field not in sample or key not in sample.get(field):
                    raise ValueError(f'HSDFLane.loss: data sample '
                                     f'{sample.metainfo.get("file_path")} has no {field}.{key}')
                values.append(sample.get(field).get(key))
            out[key] = torch.stack(values)
        return out
