# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""init_lane_model / inference_lane3d, and mmdet3d's own init_model on our configs."""
import json
from pathlib import Path

import mmcv
import numpy as np
import pytest
import torch
from lane_api_fixtures import TINY_INPUT, synthetic_frame, write_tiny_config

from projects.HSDF_Lane.hsdf_lane.apis import inference_lane3d, init_lane_model
from projects.HSDF_Lane.hsdf_lane.models.detectors import HSDFLane
from projects.HSDF_Lane.hsdf_lane.structures import openlane_ground2cam

DEMO_CONFIG = str(Path(__file__).resolve().parents[2] / 'configs' / 'hsdf_lane' /
                  'hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py')
K = np.array([[500.0, 0.0, 240.0], [0.0, 505.0, 160.0], [0.0, 0.0, 1.0]])


@pytest.fixture(scope='module')
def config(tmp_path_factory):
    return write_tiny_config(tmp_path_factory.mktemp('config'))


@pytest.fixture(scope='module')
def model(config):
    torch.manual_seed(0)
    return init_lane_model(config, device='cpu')


@pytest.fixture(scope='module')
def frame(tmp_path_factory):
    return synthetic_frame(tmp_path_factory.mktemp('synthetic'))


@pytest.fixture(scope='module')
def camera(frame):
    with open(frame['json']) as handle:
        content = json.load(handle)
    return np.asarray(content['intrinsic']), np.asarray(content['extrinsic'])


def _image(height=320, width=480, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)


def test_intrinsic_is_resized_like_the_test_pipeline(model, camera):
    sample = inference_lane3d(model, _image(), K, camera[1])
    scale_x, scale_y = TINY_INPUT[1] / 480, TINY_INPUT[0] / 320  # 128 / 480, 96 / 320
    expected = np.array([[500.0 * scale_x, 0.0, 240.0 * scale_x],
                         [0.0, 505.0 * scale_y, 160.0 * scale_y], [0.0, 0.0, 1.0]])
    assert np.allclose(sample.metainfo['intrinsic'], expected, atol=1e-4)
    assert np.allclose(sample.metainfo['ori_intrinsic'], K)
    assert tuple(sample.metainfo['img_shape']) == TINY_INPUT
    assert tuple(sample.metainfo['ori_shape']) == (320, 480)


def test_outputs(model, camera):
    sample = inference_lane3d(model, _image(), K, camera[1])
    rows, cols = 40, 16
    assert sample.pred_height_map.height.shape == (1, rows, cols)
    maps = sample.pred_bev_maps
    assert maps.seg.shape == (1, rows, cols) and maps.offset.shape == (1, rows, cols)
    assert maps.embedding.shape[-2:] == (rows, cols)
    assert maps.heatmap.shape == (1, rows, cols)
    assert 0.0 <= float(maps.heatmap.min()) and float(maps.heatmap.max()) <= 1.0
    lanes = sample.pred_lanes_3d
    assert len(lanes.points) == len(lanes.scores) == len(lanes.labels)
    for points in lanes.points:
        assert np.asarray(points).shape[1] == 3


def test_camera_conventions_agree(model, camera):
    intrinsic, extrinsic = camera
    image = _image(224, 320)
    openlane = inference_lane3d(model, image, intrinsic, extrinsic)
    ground2cam = openlane_ground2cam(extrinsic)
    direct = inference_lane3d(model, image, intrinsic, ground2cam, camera_convention='ground2cam')
    assert np.allclose(openlane.metainfo['ground2cam'], ground2cam.astype(np.float32))
    assert torch.equal(openlane.pred_height_map.height, direct.pred_height_map.height)
    assert torch.equal(openlane.pred_bev_maps.seg, direct.pred_bev_maps.seg)


def test_path_array_and_batch_agree(model, frame, camera):
    intrinsic, extrinsic = camera
    single = inference_lane3d(model, frame['image'], intrinsic, extrinsic,
                              file_path=frame['file_path'])
    assert single.metainfo['file_path'] == frame['file_path']
    array = mmcv.imread(frame['image'])  # BGR, as the pipeline loads it
    other = _image(224, 320, seed=1)
    batch = inference_lane3d(model, [array, other], [intrinsic, intrinsic], extrinsic)
    assert isinstance(batch, list) and len(batch) == 2
    assert torch.allclose(batch[0].pred_height_map.height, single.pred_height_map.height,
                          atol=1e-5)
    alone = inference_lane3d(model, other, intrinsic, extrinsic)
    assert torch.allclose(batch[1].pred_height_map.height, alone.pred_height_map.height,
                          atol=1e-5)


def test_bad_input(model, camera, tmp_path):
    intrinsic, extrinsic = camera
    image = _image()
    with pytest.raises(FileNotFoundError, match='missing.jpg'):
        inference_lane3d(model, str(tmp_path / 'missing.jpg'), intrinsic, extrinsic)
    with pytest.raises(ValueError, match='intrinsic'):
        inference_lane3d(model, image, np.eye(3)[:2], extrinsic)
    with pytest.raises(ValueError, match='singular'):
        inference_lane3d(model, image, np.diag([500.0, 500.0, 0.0]), extrinsic)
    scaled = extrinsic.copy()
    scaled[:3, :3] *= 2.0
    with pytest.raises(ValueError, match='rigid'):
        inference_lane3d(model, image, intrinsic, scaled)
    with pytest.raises(ValueError, match='4, 4'):
        inference_lane3d(model, image, intrinsic, extrinsic[:3])
    with pytest.raises(TypeError, match='uint8'):
        inference_lane3d(model, image.astype(np.float32), intrinsic, extrinsic)
    with pytest.raises(ValueError, match=r'\(H, W, 3\)'):
        inference_lane3d(model, image[..., 0], intrinsic, extrinsic)
    with pytest.raises(ValueError, match='camera_convention'):
        inference_lane3d(model, image, intrinsic, extrinsic, camera_convention='waymo')
    with pytest.raises(ValueError, match='2 images but 3'):
        inference_lane3d(model, [image, image], [intrinsic] * 3, extrinsic)
    with pytest.raises(FileNotFoundError, match='nothing.py'):
        init_lane_model(str(tmp_path / 'nothing.py'))


def test_checkpoint_round_trip_and_mmdet3d_init_model(tmp_path):
    """mmdet3d.apis.init_model(CONFIG, CKPT, device='cpu') builds our detector (it passes
    train_cfg=None) and loads the same weights as init_lane_model."""
    from mmdet3d.apis import init_model
    torch.manual_seed(1)
    model = init_lane_model(DEMO_CONFIG)
    checkpoint = str(tmp_path / 'demo.pth')
    dataset_meta = dict(classes=('white-dash', ), category_ids=(1, ))
    torch.save(dict(state_dict=model.state_dict(), meta=dict(dataset_meta=dataset_meta)),
               checkpoint)
    ours = init_lane_model(DEMO_CONFIG, checkpoint)
    theirs = init_model(DEMO_CONFIG, checkpoint, device='cpu')
    assert isinstance(theirs, HSDFLane) and theirs.train_cfg is None
    assert ours.dataset_meta == dataset_meta
    for key, value in model.state_dict().items():
        assert torch.equal(ours.state_dict()[key], value), key
        assert torch.equal(theirs.state_dict()[key], value), key
