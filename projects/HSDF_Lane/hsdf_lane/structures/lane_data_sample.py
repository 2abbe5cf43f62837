# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``LaneDataSample``: the data sample that carries one frame through the lane pipeline.

mmdet3d's ``Det3DDataSample`` and ``Pack3DDetInputs`` are built around boxes and points (their
fixed key lists reject anything else), so lanes get their own typed sample, the pattern of
mmdet3d's NeRF-Det project.

Fields (all optional):

* ``gt_lanes_3d`` / ``pred_lanes_3d`` (:class:`InstanceData`), one entry per lane:
  ``points`` list of (n_i, 3) ground-frame arrays (x right, y forward, z up; predictions in
  increasing y), ``labels`` (N,) OpenLane category ids, and for GT ``visibility`` list of (n_i,)
  arrays, for predictions ``scores`` (N,).
* ``gt_height_map`` (:class:`PixelData`): ``height`` (1, H, W) metres and ``mask`` (1, H, W).
* ``pred_height_map`` (:class:`PixelData`): ``height`` (1, H, W).
* ``gt_bev_targets`` (:class:`PixelData`, (1, H, W) each): ``seg``, ``instance``, ``offset``,
  ``heatmap``.
* ``gt_image_targets`` (:class:`PixelData`, (1, h2d, w2d) each): ``seg``, ``instance``.

Metainfo keys used by the models: ``intrinsic`` (3, 3) for the network input, ``ground2cam``
(4, 4) ground -> OpenCV camera, ``img_shape``, ``ori_shape``, ``file_path`` (OpenLane-relative
``<split>/<segment>/<timestamp>.jpg``, the evaluation join key), ``sample_idx``.
"""
from typing import List

from mmengine.structures import BaseDataElement, InstanceData, PixelData


class LaneDataSample(BaseDataElement):
    """Data sample for monocular 3D lane detection (see the module docstring for fields)."""

    @property
    def gt_lanes_3d(self) -> InstanceData:
        return self._gt_lanes_3d

    @gt_lanes_3d.setter
    def gt_lanes_3d(self, value: InstanceData) -> None:
        self.set_field(value, '_gt_lanes_3d', dtype=InstanceData)

    @gt_lanes_3d.deleter
    def gt_lanes_3d(self) -> None:
        del self._gt_lanes_3d

    @property
    def pred_lanes_3d(self) -> InstanceData:
        return self._pred_lanes_3d

    @pred_lanes_3d.setter
    def pred_lanes_3d(self, value: InstanceData) -> None:
        self.set_field(value, '_pred_lanes_3d', dtype=InstanceData)

    @pred_lanes_3d.deleter
    def pred_lanes_3d(self) -> None:
        del self._pred_lanes_3d

    @property
    def gt_height_map(self) -> PixelData:
        return self._gt_height_map

    @gt_height_map.setter
    def gt_height_map(self, value: PixelData) -> None:
        self.set_field(value, '_gt_height_map', dtype=PixelData)

    @gt_height_map.deleter
    def gt_height_map(self) -> None:
        del self._gt_height_map

    @property
    def pred_height_map(self) -> PixelData:
        return self._pred_height_map

    @pred_height_map.setter
    def pred_height_map(self, value: PixelData) -> None:
        self.set_field(value, '_pred_height_map', dtype=PixelData)

    @pred_height_map.deleter
    def pred_height_map(self) -> None:
        del self._pred_height_map

    @property
    def gt_bev_targets(self) -> PixelData:
        return self._gt_bev_targets

    @gt_bev_targets.setter
    def gt_bev_targets(self, value: PixelData) -> None:
        self.set_field(value, '_gt_bev_targets', dtype=PixelData)

    @gt_bev_targets.deleter
    def gt_bev_targets(self) -> None:
        del self._gt_bev_targets

    @property
    def gt_image_targets(self) -> PixelData:
        return self._gt_image_targets

    @gt_image_targets.setter
    def gt_image_targets(self, value: PixelData) -> None:
        self.set_field(value, '_gt_image_targets', dtype=PixelData)

    @gt_image_targets.deleter
    def gt_image_targets(self) -> None:
        del self._gt_image_targets


LaneSampleList = List[LaneDataSample]
