# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""LaneRandomCameraRotation: H = K R K^-1 moves the projections, by hand."""
import math

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.datasets.transforms import (LaneRandomCameraRotation, LaneResize)
from projects.HSDF_Lane.hsdf_lane.datasets.transforms.geometric_aug_utils import \
    pixel_centre_resize
from projects.HSDF_Lane.hsdf_lane.structures.camera_frames import (apollo_ground2cam,
                                                                   openlane_ground2cam,
                                                                   project_to_image)

K = np.array([[100., 0., 140.], [0., 100., 96.], [0., 0., 1.]])
SHAPE = (192, 288)
WARP_TOL = 1.0 / 32 + 1e-3  # OpenCV warps quantise sample positions to 1/32 pixel


def _apply_h(warp, uv):
    points = warp @ np.c_[uv, np.ones(len(uv))].T
    return (points[:2] / points[2]).T


def _results(**extra):
    results = dict(img=np.zeros((*SHAPE, 3), np.uint8),
                   intrinsic=K.copy(),
                   ground2cam=apollo_ground2cam(1.5, 0.0))
    results.update(extra)
    return results


def test_pitch_and_roll_by_hand():
    rotate = LaneRandomCameraRotation()
    # pitch 2 deg down: the old optical axis (0, 0, 1) -> (0, -sin, cos): the principal point
    # moves up by f tan(2 deg) = 3.4920769 px
    out = rotate.apply(_results(), 2.0, 0.0)
    warp = rotate.homography(K, out['ground2cam'][:3, :3] @ apollo_ground2cam(1.5, 0.0)[:3, :3].T)
    np.testing.assert_allclose(_apply_h(warp, [[140., 96.]]), [[140., 96. - 3.4920769]], atol=1e-6)
    np.testing.assert_array_equal(out['intrinsic'], K)
    # the 2 deg pitch of a level Apollo camera has the rotation of an Apollo camera pitched by
    # 2 deg, and its centre stays 1.5 m above the origin
    np.testing.assert_allclose(out['ground2cam'][:3, :3],
                               apollo_ground2cam(1.5, math.radians(2.0))[:3, :3],
                               atol=1e-12)
    centre = -out['ground2cam'][:3, :3].T @ out['ground2cam'][:3, 3]
    np.testing.assert_allclose(centre, [0., 0., 1.5], atol=1e-12)
    # roll 3 deg: a pixel 10 px right of the principal point turns clockwise on screen
    out = LaneRandomCameraRotation().apply(_results(), 0.0, 3.0)
    rotation = out['ground2cam'][:3, :3] @ apollo_ground2cam(1.5, 0.0)[:3, :3].T
    np.testing.assert_allclose(
        _apply_h(rotate.homography(K, rotation), [[150., 96.]]),
        [[140. + 10 * math.cos(math.radians(3)), 96. + 10 * math.sin(math.radians(3))]],
        atol=1e-9)
    assert out['camera_rotation_deg'] == (0.0, 3.0)


def test_new_projection_is_h_of_old_projection_and_image_follows():
    v, u = np.mgrid[0:SHAPE[0], 0:SHAPE[1]].astype(np.float32)
    img = np.stack([u, v], axis=2)
    ground2cam = apollo_ground2cam(1.6, 0.01)
    points = np.array([[-4., 7., 0.], [0.5, 15., 0.2], [3., 40., 0.6], [-8., 80., 1.0]])
    uv, _ = project_to_image(points, K, ground2cam)
    rotate = LaneRandomCameraRotation(pad_val=-1.0)
    out = rotate.apply(dict(img=img, intrinsic=K.copy(), ground2cam=ground2cam), -2.5, 1.5)
    rotation = out['ground2cam'][:3, :3] @ ground2cam[:3, :3].T
    warp = rotate.homography(K, rotation)
    np.testing.assert_allclose(warp, K @ rotation @ np.linalg.inv(K), atol=1e-12)
    uv_new, _ = project_to_image(points, out['intrinsic'], out['ground2cam'])
    np.testing.assert_allclose(uv_new, _apply_h(warp, uv), atol=1e-9)
    assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-12)
    # the new pixel (u', v') shows the old pixel H^-1 (u', v') (bilinear reproduces u and v)
    v_new, u_new = np.mgrid[0:SHAPE[0], 0:SHAPE[1]].astype(np.float64)
    old = _apply_h(np.linalg.inv(warp), np.stack([u_new.ravel(), v_new.ravel()], 1))
    old = old.reshape(*SHAPE, 2)
    inside = ((old[..., 0] >= 0) & (old[..., 0] <= SHAPE[1] - 1) & (old[..., 1] >= 0)
              & (old[..., 1] <= SHAPE[0] - 1))
    assert 0.85 < inside.mean() < 1.0
    np.testing.assert_allclose(out['img'][inside], old[inside], atol=WARP_TOL)
    far = (old[..., 0] < -1) | (old[..., 1] < -1) | (old[..., 1] > SHAPE[0])
    assert far.any() and (out['img'][far] == -1.0).all()


def test_extrinsic_follows():
    extrinsic = np.eye(4)
    cos, sin = math.cos(0.05), math.sin(0.05)
    extrinsic[:3, :3] = [[cos, -sin, 0.], [sin, cos, 0.], [0., 0., 1.]]
    extrinsic[:3, 3] = (1.4, -0.1, 1.7)
    out = LaneRandomCameraRotation().apply(
        _results(ground2cam=openlane_ground2cam(extrinsic), extrinsic=extrinsic), 1.7, -2.2)
    np.testing.assert_allclose(openlane_ground2cam(out['extrinsic']), out['ground2cam'], atol=1e-12)
    np.testing.assert_allclose(out['extrinsic'][:3, 3], extrinsic[:3, 3], atol=1e-12)


def test_points_leaving_the_image_become_invisible():
    # level camera at 1.5 m: ground (0, y, 0) -> v = 96 + 150 / y; y = 40 -> v = 99.75,
    # y = 8 -> v = 114.75. Pitching 3 deg UP moves the content down by about 5.2 px, so a
    # point at v = 189 (y = 150 / 93) leaves the 192-high image, the others stay.
    lanes = [np.array([[0., 40., 0.], [0., 8., 0.], [0., 150. / 93., 0.]])]
    out = LaneRandomCameraRotation().apply(
        _results(lanes_3d=lanes, lane_visibility=[np.ones(3, np.float32)]), -3.0, 0.0)
    np.testing.assert_array_equal(out['lane_visibility'][0], [1., 1., 0.])
    kept = LaneRandomCameraRotation(update_visibility=False).apply(
        _results(lanes_3d=lanes, lane_visibility=[np.ones(3, np.float32)]), -3.0, 0.0)
    np.testing.assert_array_equal(kept['lane_visibility'][0], [1., 1., 1.])


@pytest.mark.parametrize('after_resize', [False, True])
def test_2d_targets_follow_the_content(after_resize):
    """Placed before LaneResize the 2D-target camera is exact; after it, within 0.05 px."""
    file_k = np.array([[170., 0., 231.4], [0., 170., 160.9], [0., 0., 1.]])
    ground2cam = apollo_ground2cam(1.5, 0.01)
    results = dict(img=np.zeros((320, 480, 3), np.uint8),
                   intrinsic=file_k,
                   ground2cam=ground2cam,
                   img_shape=(320, 480),
                   ori_shape=(320, 480))
    rotate = LaneRandomCameraRotation(update_visibility=False)
    xs, ys = np.meshgrid(np.linspace(-10, 10, 9), np.linspace(4, 100, 25))
    points = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], 1)
    for pitch, roll in ((3., 3.), (-3., 3.), (3., -3.), (-3., -3.)):
        res = dict(results)
        if after_resize:
            res = LaneResize(size=SHAPE)(res)
            before = pixel_centre_resize((320, 480), SHAPE)  # the content of the input image
        else:
            before = np.eye(3)
        ori_k = res.get('ori_intrinsic', res['intrinsic'])
        uv, _ = project_to_image(points, ori_k, ground2cam)
        content = _apply_h(before, uv)
        out = rotate.apply(res, pitch, roll)
        rotation = out['ground2cam'][:3, :3] @ ground2cam[:3, :3].T
        content = _apply_h(rotate.homography(res['intrinsic'], rotation), content)
        if not after_resize:
            out = LaneResize(size=SHAPE)(out)
            content = _apply_h(pixel_centre_resize((320, 480), SHAPE), content)
        uv_new, _ = project_to_image(points, out['ori_intrinsic'], out['ground2cam'])
        predicted = _apply_h(pixel_centre_resize((320, 480), SHAPE), uv_new)
        inside = ((content[:, 0] >= 0) & (content[:, 0] <= SHAPE[1] - 1)
                  & (content[:, 1] >= 0) & (content[:, 1] <= SHAPE[0] - 1))
        assert inside.sum() > 50
        error = np.abs(predicted - content)[inside].max()
        assert error < (1e-9 if not after_resize else 0.05), (pitch, roll, error)


def test_random_draws_and_bad_arguments():
    np.random.seed(0)
    rotate = LaneRandomCameraRotation(max_pitch_deg=1.0, max_roll_deg=2.0, prob=1.0)
    angles = np.array([rotate(_results())['camera_rotation_deg'] for _ in range(50)])
    assert np.abs(angles[:, 0]).max() <= 1.0 and np.abs(angles[:, 1]).max() <= 2.0
    assert np.abs(angles[:, 1]).max() > 1.0
    assert LaneRandomCameraRotation(prob=0.0)(_results())['camera_rotation_deg'] is None
    with pytest.raises(ValueError, match='max_pitch_deg'):
        LaneRandomCameraRotation(max_pitch_deg=25.0)
    with pytest.raises(ValueError, match='max_roll_deg'):
        LaneRandomCameraRotation(max_roll_deg=-1.0)
    with pytest.raises(RuntimeError, match='before the target generators'):
        LaneRandomCameraRotation().apply(_results(gt_bev_targets={}), 1.0, 1.0)
