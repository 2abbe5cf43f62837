# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.datasets.transforms import LaneResize
from projects.HSDF_Lane.hsdf_lane.structures.camera_frames import (openlane_ground2cam,
                                                                   project_to_image)

K = np.array([[2059.05, 0., 935.12], [0., 2059.05, 635.05], [0., 0., 1.]])


def test_resize_to_network_input_updates_intrinsic():
    img = np.random.RandomState(0).randint(0, 255, (1280, 1920, 3)).astype(np.uint8)
    results = LaneResize(size=(600, 800))(dict(img=img, intrinsic=K, img_shape=(1280, 1920)))
    assert results['img'].shape == (600, 800, 3) and results['img'].dtype == np.uint8
    assert results['img_shape'] == (600, 800)
    assert results['scale_factor'] == (800 / 1920, 600 / 1280)
    np.testing.assert_allclose(results['intrinsic'],
                               [[2059.05 * 800 / 1920, 0., 935.12 * 800 / 1920],
                                [0., 2059.05 * 600 / 1280, 635.05 * 600 / 1280], [0., 0., 1.]])
    np.testing.assert_array_equal(results['ori_intrinsic'], K)
    # a ground point lands at the scaled pixel (u * sx, v * sy)
    ground2cam = openlane_ground2cam(
        np.array([[1., 0., 0., 1.5], [0., 1., 0., 0.], [0., 0., 1., 2.1], [0., 0., 0., 1.]]))
    point = np.array([[1.2, 20., -0.3]])
    uv_full, _ = project_to_image(point, K, ground2cam)
    uv_small, _ = project_to_image(point, results['intrinsic'], ground2cam)
    np.testing.assert_allclose(uv_small[0], uv_full[0] * [800 / 1920, 600 / 1280])


def test_same_size_is_a_no_op_and_arguments_checked():
    img = np.zeros((600, 800, 3), np.uint8)
    results = LaneResize()(dict(img=img, intrinsic=K))
    assert results['img'] is img
    np.testing.assert_array_equal(results['intrinsic'], K)
    with pytest.raises(ValueError, match='size'):
        LaneResize(size=(0, 800))
    with pytest.raises(KeyError, match='intrinsic'):
        LaneResize()(dict(img=img))
