# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import cv2
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.datasets.transforms import (GenerateImageLaneTargets, LaneResize)
from projects.HSDF_Lane.hsdf_lane.datasets.transforms.lane_target_utils import clip_segments
from projects.HSDF_Lane.hsdf_lane.structures.camera_frames import apollo_ground2cam

FULL = (1280, 1920)
K = np.array([[1000., 0., 960.], [0., 1000., 640.], [0., 0., 1.]])
CAM_HEIGHT = 1.5
GROUND2CAM = apollo_ground2cam(CAM_HEIGHT, 0.0)  # level camera 1.5 m above flat ground z = 0
LANE_X = (1.1, -1.9)
Y_RANGE = (15.0, 40.0)
HALF_WIDTH = 0.05  # 10 cm painted markings


def _lanes():
    y = np.arange(Y_RANGE[0], Y_RANGE[1] + 0.5, 1.0)
    return [np.stack([np.full_like(y, x), y, np.zeros_like(y)], 1) for x in LANE_X]


def _painted_image():
    """Paint the markings by intersecting every pixel ray with the ground (no projection code)."""
    v, u = np.mgrid[0:FULL[0], 0:FULL[1]].astype(np.float64)
    ray_x, ray_y = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
    with np.errstate(divide='ignore', invalid='ignore'):
        depth = np.where(ray_y > 0, CAM_HEIGHT / ray_y, np.inf)  # forward distance
        ground_x = depth * ray_x
    labels = np.zeros(FULL, np.int64)
    for lane_id, x in enumerate(LANE_X, 1):
        paint = ((np.abs(ground_x - x) <= HALF_WIDTH) & (depth >= Y_RANGE[0])
                 & (depth <= Y_RANGE[1]))
        labels[paint] = lane_id
    return labels


def test_projection_covers_painted_pixels():
    results = dict(lanes_3d=_lanes(),
                   lane_visibility=[np.ones(26), np.ones(26)],
                   intrinsic=K,
                   ground2cam=GROUND2CAM,
                   ori_shape=FULL,
                   img_shape=FULL)
    targets = GenerateImageLaneTargets(output_size=(144, 256), thickness=3)(results)
    instance = targets['gt_image_targets']['instance'][0]
    assert instance.shape == (144, 256) and instance.dtype == np.int64
    painted = _painted_image()
    for lane_id in (1, 2):
        v, u = np.nonzero(painted == lane_id)
        assert len(v) > 250  # about 63 image rows x 4-7 pixels
        rows, cols = v * 144 // FULL[0], u * 256 // FULL[1]
        # every painted full-resolution pixel lands on a target pixel of its lane
        assert np.all(instance[rows, cols] == lane_id), lane_id
        # and the target stays within half the thickness (1.5 px) plus one pixel of
        # quantisation of the painted marking (the round caps reach past its ends)
        painted_small = np.zeros((144, 256), np.uint8)
        painted_small[rows, cols] = 1
        distance = cv2.distanceTransform(1 - painted_small, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        assert distance[instance == lane_id].max() <= 2.5
    np.testing.assert_array_equal(targets['gt_image_targets']['seg'][0], (instance
                                                                          > 0).astype(np.float32))


def test_uses_original_intrinsic_after_resize():
    image = np.zeros((*FULL, 3), np.uint8)
    base = dict(lanes_3d=_lanes(),
                lane_visibility=[np.ones(26), np.ones(26)],
                intrinsic=K,
                ground2cam=GROUND2CAM,
                ori_shape=FULL,
                img_shape=FULL,
                img=image)
    direct = GenerateImageLaneTargets()(dict(base))['gt_image_targets']['instance']
    resized = LaneResize(size=(600, 800))(dict(base))
    assert resized['intrinsic'][0, 0] == pytest.approx(1000 * 800 / 1920)
    after = GenerateImageLaneTargets()(resized)['gt_image_targets']['instance']
    np.testing.assert_array_equal(direct, after)


def test_invisible_behind_camera_and_empty_lanes_are_skipped():
    lanes = _lanes() + [np.array([[0., -5., 0.], [0., -20., 0.]]), np.zeros((0, 3))]
    visibility = [np.zeros(26), np.ones(26), np.ones(2), np.zeros(0)]
    results = dict(lanes_3d=lanes,
                   lane_visibility=visibility,
                   intrinsic=K,
                   ground2cam=GROUND2CAM,
                   ori_shape=FULL)
    instance = GenerateImageLaneTargets()(results)['gt_image_targets']['instance']
    # only the second lane is drawn, with the contiguous id 1
    assert np.unique(instance).tolist() == [0, 1]


def test_lane_leaving_the_image_is_clipped_not_lost():
    # a lane from 5 m to 200 m at x = 30 m leaves the image on the right
    y = np.linspace(5., 200., 40)
    lane = np.stack([np.full_like(y, 3.0), y, np.zeros_like(y)], 1)
    lane[:, 0] = 3.0 + 0.4 * y  # diverging to the right
    results = dict(lanes_3d=[lane],
                   lane_visibility=[np.ones(40)],
                   intrinsic=K,
                   ground2cam=GROUND2CAM,
                   ori_shape=FULL)
    instance = GenerateImageLaneTargets()(results)['gt_image_targets']['instance'][0]
    assert instance.sum() > 0
    assert instance[:, -1].max() == 1  # reaches the right border


def test_clip_segments_geometry():
    segments = clip_segments(np.array([[-10., 5.], [10., 5.], [10., 30.], [20., 40.]]),
                             (0., 0., 8., 8.))
    np.testing.assert_allclose(segments, [[[0., 5.], [8., 5.]]])


def test_missing_keys_and_bad_camera():
    with pytest.raises(KeyError, match='ground2cam'):
        GenerateImageLaneTargets()(dict(lanes_3d=[], lane_visibility=[]))
    results = dict(lanes_3d=_lanes(),
                   lane_visibility=[np.ones(26)] * 2,
                   intrinsic=np.full((3, 3), np.nan),
                   ground2cam=GROUND2CAM,
                   ori_shape=FULL)
    with pytest.raises(ValueError, match='intrinsic contains NaN'):
        GenerateImageLaneTargets()(results)
    with pytest.raises(ValueError, match='thickness'):
        GenerateImageLaneTargets(thickness=0)
