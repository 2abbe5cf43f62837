# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``PackLaneInputs``: results -> ``dict(inputs=dict(img=...), data_samples=LaneDataSample)``."""
from typing import Optional, Sequence

import numpy as np
import torch
from mmcv.transforms import BaseTransform
from mmengine.structures import InstanceData, PixelData

from ...registry import TRANSFORMS
from ...structures.lane_data_sample import LaneDataSample

#: Metainfo keys the models and the metric need; packing fails without them.
REQUIRED_META_KEYS = ('intrinsic', 'ground2cam', 'img_shape')
#: Camera matrices, packed as float32 arrays.
MATRIX_META_KEYS = ('intrinsic', 'ori_intrinsic', 'ground2cam', 'extrinsic')


def _pixel_data(fields: dict, int_keys: Sequence[str] = ()) -> PixelData:
    """PixelData of (1, H, W) tensors: float32, int64 for ``int_keys``."""
    return PixelData(
        **{
            key:
            torch.from_numpy(
                np.ascontiguousarray(value, np.int64 if key in int_keys else np.float32))
            for key, value in fields.items()
        })


@TRANSFORMS.register_module()
class PackLaneInputs(BaseTransform):
    """Pack a lane frame for the detector, as mmdet packs images (uint8 BGR, CHW tensor).

    Output ``inputs['img']`` is a (3, H, W) uint8 tensor in BGR order (the data preprocessor
    converts to RGB and normalises). ``data_samples`` is a :class:`LaneDataSample` with

    * ``gt_lanes_3d`` (InstanceData): ``points`` list of (n_i, 3) float32 ground-frame arrays,
      ``visibility`` list of (n_i,) float32, ``labels`` (N,) int64 tensor;
    * ``gt_height_map`` (PixelData): ``height``, ``mask`` (1, H, W) float32;
    * ``gt_bev_targets`` (PixelData): ``seg``, ``offset``, ``heatmap`` (1, H, W) float32,
      ``instance`` (1, H, W) int64;
    * ``gt_image_targets`` (PixelData): ``seg`` float32, ``instance`` int64, (1, h, w);
    * metainfo: the ``meta_keys`` present in the results (camera matrices as float32 arrays);
      ``intrinsic`` (for the network input image), ``ground2cam`` and ``img_shape`` are required.

    Args:
        meta_keys (Sequence[str]): results keys copied into the metainfo when present.
    """

    def __init__(
        self,
        meta_keys: Sequence[str] = ('sample_idx', 'file_path', 'img_path', 'img_shape', 'ori_shape',
                                    'scale_factor', 'intrinsic', 'ori_intrinsic', 'ground2cam',
                                    'extrinsic', 'height_map_path', 'segment', 'timestamp')
    ) -> None:
        self.meta_keys = tuple(meta_keys)
        missing = [key for key in REQUIRED_META_KEYS if key not in self.meta_keys]
        if missing:
            raise ValueError(f'PackLaneInputs: meta_keys must contain {missing}')

    def transform(self, results: dict) -> Optional[dict]:
        """Pack ``results`` (see the class docstring)."""
        img = results.get('img')
        if img is None:
            raise KeyError('PackLaneInputs needs results["img"]')
        if img.ndim == 2:
            img = img[..., None]
        img_tensor = torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1)))
        sample = LaneDataSample()
        if 'lanes_3d' in results:
            lanes = [
                np.asarray(points, np.float32).reshape(-1, 3) for points in results['lanes_3d']
            ]
            visibility = [
                np.asarray(vis, np.float32).reshape(-1) for vis in results['lane_visibility']
            ]
            labels = torch.as_tensor(np.asarray(results['lane_labels'], np.int64).reshape(-1))
            if not len(lanes) == len(visibility) == len(labels):
                raise ValueError(f'PackLaneInputs: {len(lanes)} lanes, {len(visibility)} '
                                 f'visibility arrays and {len(labels)} labels')
            sample.gt_lanes_3d = InstanceData(points=lanes, visibility=visibility, labels=labels)
        if 'gt_height_map' in results:
            sample.gt_height_map = _pixel_data(results['gt_height_map'])
        if 'gt_bev_targets' in results:
            sample.gt_bev_targets = _pixel_data(results['gt_bev_targets'], ('instance', ))
        if 'gt_image_targets' in results:
            sample.gt_image_targets = _pixel_data(results['gt_image_targets'], ('instance', ))
        metainfo = {}
        for key in self.meta_keys:
            if key in results:
                value = results[key]
                if key in MATRIX_META_KEYS and value is not None:
                    value = np.asarray(value, np.float32)
                metainfo[key] = value
            elif key in REQUIRED_META_KEYS:
                raise KeyError(f'PackLaneInputs needs results["{key}"]')
        sample.set_metainfo(metainfo)
        return dict(inputs=dict(img=img_tensor), data_samples=sample)

    def __repr__(self) -> str:
        return f'{type(self).__name__}(meta_keys={self.meta_keys})'
