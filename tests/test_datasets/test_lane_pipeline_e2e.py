# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Dataset + full training pipeline on fixture frames, checked against the detector's losses."""
import numpy as np
import pytest
import torch
from lane_fixture_writer import BEV_GRID, IMAGE_SIZE, write_openlane_frame

from projects.HSDF_Lane.hsdf_lane import datasets  # noqa: F401  (registers the classes)
from projects.HSDF_Lane.hsdf_lane.models import heads, losses
from projects.HSDF_Lane.hsdf_lane.registry import DATASETS

SEGMENT = 'segment-7_with_camera_labels'


def train_pipeline(bev_grid):
    return [
        dict(type='LoadLaneImageFromFile'),
        dict(type='LoadLaneHeightMap', bev_grid=bev_grid),
        dict(type='LaneResize', size=(600, 800)),
        dict(type='LanePhotoMetricAug'),
        dict(type='GenerateBEVLaneTargets',
             bev_grid=bev_grid,
             heatmap_sigma=2.0,
             heatmap_radius=6,
             min_lane_length=3.0),
        dict(type='GenerateImageLaneTargets', output_size=(144, 256), thickness=3),
        dict(type='PackLaneInputs'),
    ]


def _dataset(root, **kwargs):
    for timestamp in ('100', '200'):
        write_openlane_frame(root, 'training', SEGMENT, timestamp)
    return DATASETS.build(
        dict(type='OpenLaneDataset',
             data_root=root,
             split='training',
             bev_grid=BEV_GRID,
             pipeline=train_pipeline(BEV_GRID),
             **kwargs))


def test_every_target_has_the_detector_shapes_and_dtypes(tmp_path):
    dataset = _dataset(str(tmp_path))
    packed = dataset[1]
    img = packed['inputs']['img']
    assert img.shape == (3, 600, 800) and img.dtype == torch.uint8
    sample = packed['data_samples']
    meta = sample.metainfo
    assert meta['img_shape'] == (600, 800) and meta['ori_shape'] == IMAGE_SIZE
    assert meta['file_path'] == f'training/{SEGMENT}/200.jpg' and meta['sample_idx'] == 1
    # the network-input K is the fixture K scaled by 800/48 and 600/32
    np.testing.assert_allclose(meta['intrinsic'][0], [40. * 800 / 48, 0., 24. * 800 / 48],
                               rtol=1e-6)
    np.testing.assert_allclose(meta['intrinsic'][1], [0., 40. * 600 / 32, 16. * 600 / 32],
                               rtol=1e-6)
    assert meta['ground2cam'].shape == (4, 4)
    for field, name, shape, dtype in (('gt_bev_targets', 'seg', (1, 200, 48), torch.float32),
                                      ('gt_bev_targets', 'instance', (1, 200, 48),
                                       torch.int64), ('gt_bev_targets', 'offset', (1, 200, 48),
                                                      torch.float32), ('gt_bev_targets', 'heatmap',
                                                                       (1, 200, 48), torch.float32),
                                      ('gt_image_targets', 'seg', (1, 144, 256), torch.float32),
                                      ('gt_image_targets', 'instance', (1, 144, 256), torch.int64),
                                      ('gt_height_map', 'height', (1, 200, 48), torch.float32),
                                      ('gt_height_map', 'mask', (1, 200, 48), torch.float32)):
        value = getattr(getattr(sample, field), name)
        assert tuple(value.shape) == shape and value.dtype == dtype, (field, name)
    # both fixture lanes are long enough: ids 1 and 2 in the BEV, the curb's tail is invisible
    assert sample.gt_bev_targets.instance.unique().tolist() == [0, 1, 2]
    assert sample.gt_lanes_3d.labels.tolist() == [1, 20]
    assert float(sample.gt_height_map.mask.sum()) == 100 * 48


def test_targets_feed_the_detector_losses(tmp_path):
    dataset = _dataset(str(tmp_path), test_mode=False)
    samples = [dataset[i]['data_samples'] for i in range(2)]

    def stack(field, name):
        return torch.stack([getattr(getattr(s, field), name) for s in samples])

    torch.manual_seed(0)
    bev = dict(seg=torch.randn(2, 1, 200, 48),
               embedding=torch.randn(2, 2, 200, 48),
               offset=torch.randn(2, 1, 200, 48))
    bev_losses = heads.BEVLaneHead(in_channels=8).loss(
        bev, {key: stack('gt_bev_targets', key)
              for key in ('seg', 'instance', 'offset')})
    image = dict(seg=torch.randn(2, 1, 144, 256), embedding=torch.randn(2, 2, 144, 256))
    image_losses = heads.ImageLaneAuxHead(in_channels=8).loss(
        image, {key: stack('gt_image_targets', key)
                for key in ('seg', 'instance')})
    heatmap_loss = heads.LaneHeatmapHead(in_channels=8).loss(torch.rand(2, 1, 200, 48),
                                                             stack('gt_bev_targets', 'heatmap'))
    render_loss = losses.HSDFRenderLoss()(torch.randn(2, 1, 200, 48),
                                          stack('gt_height_map', 'height'),
                                          stack('gt_height_map', 'mask'))
    values = {**bev_losses, **image_losses, **heatmap_loss, 'loss_render': render_loss}
    assert len(values) == 7
    for name, value in values.items():
        assert value.dim() == 0 and torch.isfinite(value) and float(value) > 0, name
