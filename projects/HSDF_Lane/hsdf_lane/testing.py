# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Builders shared by tests and benchmarks (the ``mmdet3d.testing`` pattern)."""
import math
from pathlib import Path
from typing import List, Optional, Sequence, Tuple

import numpy as np
import torch
from mmengine.config import Config
from mmengine.structures import InstanceData, PixelData

from .structures.bev_grid import BEVGrid
from .structures.lane_data_sample import LaneDataSample

REPO_ROOT = Path(__file__).resolve().parents[3]
CONFIG_DIR = REPO_ROOT / 'configs'


def get_model_cfg(model_base: str = 'hsdf-lane_r50.py', official: bool = False,
                  geometry: str = 'bev_geometry.py', pretrained: bool = False) -> Config:
    """The ``model`` config of a model base with the geometry pushed in.

    Tests and benchmarks build models offline: the backbone's ImageNet initialisation
    (torchvision's ImageNet ResNet-50 in the model bases) is removed unless ``pretrained``.

    Args:
        model_base (str): file under ``configs/_base_/models/``.
        official (bool): also apply ``official_switches`` of ``hsdf-lane_official-switches.py``.
        geometry (str): file under ``configs/_base_/`` with ``bev_grid`` and ``input_size``.
        pretrained (bool): keep the backbone's ``init_cfg``. Defaults to False.

    Returns:
        Config: the model config (a ``ConfigDict`` with ``type='HSDFLane'``).
    """
    cfg = Config.fromfile(str(CONFIG_DIR / '_base_' / 'models' / model_base))
    if official:
        switches = Config.fromfile(
            str(CONFIG_DIR / '_base_' / 'models' / 'hsdf-lane_official-switches.py'))
        cfg.merge_from_dict(dict(model=switches.official_switches.to_dict()))
    geo = Config.fromfile(str(CONFIG_DIR / '_base_' / geometry))
    cfg.model.bev_grid = geo.bev_grid
    cfg.model.input_size = geo.input_size
    if not pretrained:
        cfg.model.backbone.init_cfg = None
    return cfg.model


def tiny_model_cfg(official: bool = False) -> Config:
    """A small HSDF-Lane (ResNet-18, 40 x 16 grid, 96 x 128 input, 1 layer) for fast tests."""
    cfg = get_model_cfg(official=official)
    channels = 256  # ResNet-18 layer3
    cfg.bev_grid = dict(forward_range=(3.0, 23.0), lateral_range=(-4.0, 4.0), resolution=0.5)
    cfg.input_size = (96, 128)
    cfg.backbone.depth = 18
    cfg.view_transform.in_channels = channels
    cfg.view_transform.field.compress_channels = 32
    cfg.view_transform.field.hidden_channels = 32
    cfg.view_transform.field.last_hidden_channels = 16
    cfg.heatmap_head.in_channels = channels
    cfg.heatmap_head.feat_channels = 32
    cfg.lspe.embed_dims = channels
    cfg.transformer.embed_dims = channels
    cfg.transformer.num_layers = 1
    cfg.transformer.layer_cfg.feedforward_channels = 64
    cfg.lane_head.in_channels = channels
    cfg.aux_head_2d.in_channels = channels
    cfg.aux_head_2d.output_size = (24, 32)
    return cfg


def forward_camera(input_size: Sequence[int], height: float = 2.1,
                   pitch_deg: float = 1.0) -> Tuple[np.ndarray, np.ndarray]:
    """A Waymo-like front camera for ``input_size``: K (3, 3) and ground2cam (4, 4)."""
    pitch = math.radians(pitch_deg)
    level = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # ground -> OpenCV axes
    tilt = np.array([[1.0, 0, 0], [0, math.cos(pitch), -math.sin(pitch)],
                     [0, math.sin(pitch), math.cos(pitch)]])
    ground2cam = np.eye(4)
    ground2cam[:3, :3] = tilt @ level
    ground2cam[:3, 3] = tilt @ np.array([0.0, height, 0.0])
    in_h, in_w = input_size
    focal = 1.05 * in_w
    intrinsic = np.array([[focal, 0, in_w / 2], [0, focal, in_h / 2], [0, 0, 1.0]])
    return intrinsic, ground2cam


def create_lane_inputs(bev_grid: dict, input_size: Sequence[int], batch_size: int = 2,
                       image_target_size: Optional[Sequence[int]] = (144, 256),
                       seed: int = 0) -> Tuple[torch.Tensor, List[LaneDataSample]]:
    """Random images plus data samples with consistent straight-lane targets.

    Every sample has three straight lanes at x = -3.5 + 3.5 k (k = 0, 1, 2) on a road with a
    4 % grade; the BEV targets, heatmap, height map and (optionally) image targets are filled
    in for them.

    Returns:
        tuple[Tensor, list[LaneDataSample]]: (B, 3, H, W) float images (already normalised)
        and the samples.
    """
    gen = torch.Generator().manual_seed(seed)
    grid = BEVGrid.from_cfg(bev_grid)
    rows, cols = grid.shape
    intrinsic, ground2cam = forward_camera(input_size)
    images = torch.randn(batch_size, 3, *input_size, generator=gen)
    row_y = grid.row_centers()
    samples = []
    for index in range(batch_size):
        seg = torch.zeros(1, rows, cols)
        instance = torch.zeros(1, rows, cols, dtype=torch.long)
        offset = torch.zeros(1, rows, cols)
        points, visibility = [], []
        for lane_id, x_lane in enumerate((-3.5, 0.0, 3.5), start=1):
            _, col = grid.ground_to_grid(np.full(rows, x_lane), row_y)
            col_index = np.floor(col).astype(int)
            inside = (col_index >= 0) & (col_index < cols)
            row_index = np.arange(rows)[inside]
            seg[0, row_index, col_index[inside]] = 1.0
            instance[0, row_index, col_index[inside]] = lane_id
            offset[0, row_index, col_index[inside]] = torch.from_numpy(
                (col - col_index)[inside]).float()
            ys = np.linspace(grid.forward_range[0], grid.forward_range[1], 20)
            points.append(np.stack((np.full(20, x_lane), ys, 0.04 * ys), 1).astype(np.float32))
            visibility.append(np.ones(20, dtype=np.float32))
        heatmap = seg.clone()
        _, y = grid.cell_centers()
        height = torch.from_numpy(0.04 * y).float()[None]
        sample = LaneDataSample(metainfo=dict(
            intrinsic=intrinsic, ground2cam=ground2cam, img_shape=tuple(input_size),
            file_path=f'validation/segment-test_with_camera_labels/{index}.jpg',
            sample_idx=index))
        sample.gt_bev_targets = PixelData(seg=seg, instance=instance, offset=offset,
                                          heatmap=heatmap)
        sample.gt_height_map = PixelData(height=height, mask=torch.ones(1, rows, cols))
        sample.gt_lanes_3d = InstanceData(points=points, visibility=visibility,
                                          labels=torch.ones(3, dtype=torch.long))
        if image_target_size is not None:
            img_seg = torch.zeros(1, *image_target_size)
            img_instance = torch.zeros(1, *image_target_size, dtype=torch.long)
            height_2d, width_2d = image_target_size
            for lane_id in (1, 2, 3):
                column = int(width_2d * lane_id / 4)
                img_seg[0, height_2d // 2:, column] = 1.0
                img_instance[0, height_2d // 2:, column] = lane_id
            sample.gt_image_targets = PixelData(seg=img_seg, instance=img_instance)
        samples.append(sample)
    return images, samples
