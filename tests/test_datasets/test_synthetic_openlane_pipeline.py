# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Dataset, converter and full pipeline on frames of the synthetic OpenLane generator."""
import cv2
import numpy as np
import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.datasets import OpenLaneDataset
from projects.HSDF_Lane.hsdf_lane.datasets.converters import create_openlane_infos
from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane
from projects.HSDF_Lane.hsdf_lane.datasets.transforms import (GenerateImageLaneTargets,
                                                              LoadLaneImageFromFile)
from projects.HSDF_Lane.hsdf_lane.structures.bev_grid import BEVGrid

BEV_GRID = dict(forward_range=(3., 103.), lateral_range=(-12., 12.), resolution=0.5)
WHITE_SOLID = 2


def _pipeline():
    return [
        dict(type='LoadLaneImageFromFile'),
        dict(type='LoadLaneHeightMap', bev_grid=BEV_GRID),
        dict(type='LaneResize', size=(600, 800)),
        dict(type='LanePhotoMetricAug'),
        dict(type='GenerateBEVLaneTargets', bev_grid=BEV_GRID),
        dict(type='GenerateImageLaneTargets', output_size=(144, 256), thickness=3),
        dict(type='PackLaneInputs'),
    ]


@pytest.fixture(scope='module')
def synthetic_root(tmp_path_factory):
    root = str(tmp_path_factory.mktemp('synthetic_openlane'))
    generate_synthetic_openlane(root,
                                num_train=3,
                                num_val=1,
                                seed=3,
                                image_size=(480, 320),
                                progress=False)
    return root


def test_pipeline_produces_every_target(synthetic_root):
    dataset = OpenLaneDataset(data_root=synthetic_root,
                              split='training',
                              bev_grid=BEV_GRID,
                              pipeline=_pipeline())
    assert len(dataset) == 3
    for index in range(3):
        packed = dataset[index]
        assert packed['inputs']['img'].shape == (3, 600, 800)
        sample = packed['data_samples']
        assert sample.metainfo['ori_shape'] == (320, 480)
        bev = sample.gt_bev_targets
        num_lanes = len(sample.gt_lanes_3d)
        ids = bev.instance.unique().tolist()
        assert 2 <= len(ids) - 1 <= num_lanes and ids == list(range(len(ids)))
        assert bool((bev.heatmap[bev.seg > 0] == 1).all())
        assert bev.offset.min() >= 0 and bev.offset.max() < 1
        image_ids = sample.gt_image_targets.instance.unique().tolist()
        assert image_ids == list(range(len(image_ids))) and len(image_ids) > 1
        assert sample.gt_height_map.mask.sum() > 0
        assert sample.gt_image_targets.instance.dtype == torch.int64


def test_ground_frame_lanes_lie_on_the_height_map(synthetic_root):
    grid = BEVGrid.from_cfg(BEV_GRID)
    dataset = OpenLaneDataset(data_root=synthetic_root, split='training')
    for index in range(len(dataset)):
        info = dataset.get_data_info(index)
        heights = np.load(info['height_map_path'])
        checked = 0
        for points, visibility in zip(info['lanes_3d'], info['lane_visibility']):
            points = points[visibility > 0.5]
            rows, cols = grid.ground_to_grid(points[:, 0], points[:, 1])
            rows, cols = np.floor(rows).astype(int), np.floor(cols).astype(int)
            inside = (rows >= 0) & (rows < 200) & (cols >= 0) & (cols < 48)
            rows, cols, z = rows[inside], cols[inside], points[inside, 2]
            valid = heights[1, rows, cols] > 0.5
            np.testing.assert_allclose(z[valid], heights[0, rows[valid], cols[valid]], atol=0.05)
            checked += int(valid.sum())
        assert checked > 100


def test_projected_lanes_cover_the_painted_markings(synthetic_root):
    dataset = OpenLaneDataset(data_root=synthetic_root, split='training')
    contrasts = []
    for index in range(len(dataset)):
        results = LoadLaneImageFromFile()(dataset.get_data_info(index))
        gray = cv2.cvtColor(results['img'], cv2.COLOR_BGR2GRAY).astype(np.float64)
        height, width = gray.shape
        # draw 1 px wide at the image resolution; ids follow the lanes (all have visible points)
        instance = GenerateImageLaneTargets(output_size=(height, width),
                                            thickness=1)(results)['gt_image_targets']['instance'][0]
        assert instance.max() == len(results['lanes_3d'])
        for lane_id, label in enumerate(results['lane_labels'], 1):
            if label != WHITE_SOLID:
                continue
            v, u = np.nonzero(instance == lane_id)
            beside = np.mean(
                [gray[v, np.clip(u + shift, 0, width - 1)].mean() for shift in (-6, 6)])
            contrasts.append(gray[v, u].mean() - beside)
    # white solid paint is much brighter than the asphalt 6 px beside the projected line
    assert len(contrasts) >= 3 and min(contrasts) > 20


def test_info_file_matches_scan(synthetic_root, tmp_path):
    create_openlane_infos(synthetic_root, str(tmp_path), workers=0)
    scan = OpenLaneDataset(data_root=synthetic_root, split='validation')
    loaded = OpenLaneDataset(data_root=synthetic_root,
                             split='validation',
                             ann_file=str(tmp_path / 'openlane_lane3d_1000_infos_validation.pkl'))
    assert len(scan) == len(loaded) == 1
    for got, ref in zip(loaded.get_data_info(0)['lanes_3d'], scan.get_data_info(0)['lanes_3d']):
        np.testing.assert_array_equal(got, ref)
