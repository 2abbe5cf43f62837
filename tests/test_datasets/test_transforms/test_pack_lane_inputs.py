# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import numpy as np
import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.datasets.transforms import PackLaneInputs
from projects.HSDF_Lane.hsdf_lane.structures.lane_data_sample import LaneDataSample


def _results():
    img = np.zeros((6, 8, 3), np.uint8)
    img[..., 0], img[..., 1], img[..., 2] = 1, 2, 3
    return dict(img=img,
                img_shape=(6, 8),
                ori_shape=(12, 16),
                sample_idx=4,
                file_path='a/b/c.jpg',
                img_path='/x/a/b/c.jpg',
                intrinsic=np.eye(3) * 2,
                ori_intrinsic=np.eye(3) * 4,
                ground2cam=np.eye(4),
                lanes_3d=[np.ones((3, 3)), np.zeros((0, 3))],
                lane_visibility=[np.ones(3), np.zeros(0)],
                lane_labels=np.array([1, 20]),
                gt_height_map=dict(height=np.full((1, 4, 2), 0.5), mask=np.ones((1, 4, 2))),
                gt_bev_targets=dict(seg=np.ones((1, 4, 2)),
                                    instance=np.ones((1, 4, 2)),
                                    offset=np.full((1, 4, 2), 0.25),
                                    heatmap=np.ones((1, 4, 2))),
                gt_image_targets=dict(seg=np.zeros((1, 3, 5)), instance=np.zeros((1, 3, 5))))


def test_pack_fields_shapes_and_dtypes():
    packed = PackLaneInputs()(_results())
    img = packed['inputs']['img']
    assert img.dtype == torch.uint8 and img.shape == (3, 6, 8)
    assert img[:, 0, 0].tolist() == [1, 2, 3]  # BGR kept, channel first
    sample = packed['data_samples']
    assert isinstance(sample, LaneDataSample)
    lanes = sample.gt_lanes_3d
    assert len(lanes) == 2 and lanes.labels.dtype == torch.int64
    assert lanes.labels.tolist() == [1, 20]
    assert lanes.points[0].dtype == np.float32 and lanes.points[1].shape == (0, 3)
    assert lanes.visibility[0].dtype == np.float32
    bev = sample.gt_bev_targets
    assert bev.instance.dtype == torch.int64 and bev.seg.dtype == torch.float32
    assert bev.offset.shape == (1, 4, 2) and float(bev.offset[0, 0, 0]) == 0.25
    assert sample.gt_image_targets.instance.dtype == torch.int64
    assert sample.gt_height_map.height.dtype == torch.float32
    assert sample.metainfo['intrinsic'].dtype == np.float32
    np.testing.assert_array_equal(sample.metainfo['intrinsic'], np.eye(3) * 2)
    assert sample.metainfo['ori_shape'] == (12, 16) and sample.metainfo['sample_idx'] == 4
    assert sample.metainfo['file_path'] == 'a/b/c.jpg'


def test_required_meta_and_consistency():
    results = _results()
    del results['ground2cam']
    with pytest.raises(KeyError, match='ground2cam'):
        PackLaneInputs()(results)
    results = _results()
    results['lane_labels'] = np.array([1])
    with pytest.raises(ValueError, match='2 lanes, 2 visibility arrays and 1 labels'):
        PackLaneInputs()(results)
    with pytest.raises(ValueError, match='meta_keys must contain'):
        PackLaneInputs(meta_keys=('img_shape', ))
