# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""LaneRandomScaleCrop: the pixel map, K, ori_intrinsic and visibility, by hand."""
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.datasets.transforms import (GenerateImageLaneTargets,
                                                              LaneRandomScaleCrop, LaneResize)
from projects.HSDF_Lane.hsdf_lane.datasets.transforms.geometric_aug_utils import \
    pixel_centre_resize
from projects.HSDF_Lane.hsdf_lane.structures.camera_frames import (apollo_ground2cam,
                                                                   project_to_image)

K = np.array([[100., 0., 140.], [0., 100., 96.], [0., 0., 1.]])
SHAPE = (192, 288)
G2C = apollo_ground2cam(1.5, 0.02)
#: OpenCV warps quantise sample positions to 1/32 pixel
WARP_TOL = 1.0 / 32 + 1e-4


def _gradient_image(shape, channels=3):
    """float32 image whose channels hold u, v and a constant: bilinear sampling reproduces it."""
    v, u = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float32)
    return np.stack([u, v, np.full_like(u, 7.0)][:channels], axis=2)


def test_intrinsic_by_hand():
    results = dict(img=np.zeros((*SHAPE, 3), np.uint8), intrinsic=K.copy(), ground2cam=G2C)
    out = LaneRandomScaleCrop().apply(results, 1.25, (10., 6.))
    # fx' = 1.25 * 100; cx' = 1.25 * 140 + 0.125 - 10; cy' = 1.25 * 96 + 0.125 - 6
    np.testing.assert_allclose(out['intrinsic'],
                               [[125., 0., 165.125], [0., 125., 114.125], [0., 0., 1.]],
                               atol=1e-12)
    assert out['scale_crop'] == (1.25, 10., 6.)
    np.testing.assert_array_equal(out['ground2cam'], G2C)


@pytest.mark.parametrize('scale, offset', [(1.25, (10., 6.)), (0.8, (-20., -9.))])
def test_image_content_follows_the_pixel_map(scale, offset):
    results = dict(img=_gradient_image(SHAPE), intrinsic=K.copy(), ground2cam=G2C)
    out = LaneRandomScaleCrop(pad_val=-1.0).apply(results, scale, offset)
    img = out['img']
    assert img.shape == (*SHAPE, 3) and img.dtype == np.float32
    v_new, u_new = np.mgrid[0:SHAPE[0], 0:SHAPE[1]].astype(np.float64)
    shift = 0.5 * (scale - 1)
    u_old = (u_new - shift + offset[0]) / scale  # inverse of u' = s u + (s - 1) / 2 - o
    v_old = (v_new - shift + offset[1]) / scale
    inside = (u_old >= 0) & (u_old <= SHAPE[1] - 1) & (v_old >= 0) & (v_old <= SHAPE[0] - 1)
    assert inside.mean() > 0.6
    np.testing.assert_allclose(img[..., 0][inside], u_old[inside], atol=WARP_TOL)
    np.testing.assert_allclose(img[..., 1][inside], v_old[inside], atol=WARP_TOL)
    outside = (u_old < -1) | (u_old > SHAPE[1]) | (v_old < -1) | (v_old > SHAPE[0])
    if scale < 1:  # padded border: 0.8 * 288 = 230.4 columns placed at 20
        assert outside[:, :19].all() and outside[:, 252:].all()
        assert (img[outside] == -1.0).all()
    else:
        assert not outside.any()


def test_projection_follows_and_identity_is_exact():
    points = np.array([[-3., 8., 0.], [1., 20., 0.3], [4., 50., 0.8]])
    uv, _ = project_to_image(points, K, G2C)
    out = LaneRandomScaleCrop().apply(
        dict(img=np.zeros((*SHAPE, 3), np.uint8), intrinsic=K.copy(), ground2cam=G2C), 1.1,
        (5., 2.))
    uv_new, _ = project_to_image(points, out['intrinsic'], out['ground2cam'])
    np.testing.assert_allclose(uv_new, 1.1 * uv + 0.05 - [5., 2.], atol=1e-9)
    img = np.random.default_rng(1).integers(0, 256, (*SHAPE, 3), dtype=np.uint8)
    same = LaneRandomScaleCrop().apply(dict(img=img.copy(), intrinsic=K.copy(), ground2cam=G2C),
                                       1.0, (0., 0.))
    np.testing.assert_array_equal(same['img'], img)
    np.testing.assert_array_equal(same['intrinsic'], K)


def test_ori_intrinsic_after_lane_resize_keeps_2d_targets_on_the_content():
    file_k = np.array([[170., 0., 231.4], [0., 170., 160.9], [0., 0., 1.]])
    results = dict(img=np.zeros((320, 480, 3), np.uint8),
                   intrinsic=file_k,
                   ground2cam=G2C,
                   img_shape=(320, 480),
                   ori_shape=(320, 480),
                   lanes_3d=[np.array([[-1.8, 6., 0.], [-1.6, 30., 0.2], [-1.2, 70., 0.6]])],
                   lane_visibility=[np.ones(3)])
    results = LaneResize(size=SHAPE)(results)
    targets = GenerateImageLaneTargets(output_size=(48, 72))
    plain = targets.project_lanes(results['lanes_3d'], results['lane_visibility'],
                                  results['ori_intrinsic'], G2C, (320, 480))[0]
    out = LaneRandomScaleCrop(update_visibility=False).apply(results, 1.25, (10., 6.))
    # in the 480 x 320 pixels (r = 0.6): u -> ((1.25 (0.6 u - 0.2) - 9.875) + 0.2) / 0.6
    #                                      = 1.25 u - 16.541666...
    np.testing.assert_allclose(out['ori_intrinsic'][0], [212.5, 0., 1.25 * 231.4 - 9.925 / 0.6],
                               atol=1e-9)
    np.testing.assert_allclose(out['ori_intrinsic'][1, 2], 1.25 * 160.9 - 5.925 / 0.6, atol=1e-9)
    moved = targets.project_lanes(out['lanes_3d'], out['lane_visibility'], out['ori_intrinsic'],
                                  G2C, (320, 480))[0]
    # the image content moved by u' = 1.25 u + 0.125 - 10 in the 288-wide input; on the
    # 72-wide target map (pixel centres, ratio 1/4) that is t' = 1.25 t + 0.125 - 10 / 4
    to_input = pixel_centre_resize((48, 72), SHAPE)
    content_map = np.linalg.inv(to_input) @ np.array(
        [[1.25, 0., 0.125 - 10.], [0., 1.25, 0.125 - 6.], [0., 0., 1.]]) @ to_input
    expected = (content_map[:2, :2] @ plain.T + content_map[:2, 2:]).T
    np.testing.assert_allclose(moved, expected, atol=1e-9)
    np.testing.assert_allclose(content_map[0], [1.25, 0., 0.125 - 2.5], atol=1e-12)


def test_points_leaving_the_image_become_invisible():
    # level camera at 1.5 m, K above: ground (x, y, 0) -> u = 140 + 100 x / y, v = 96 + 150 / y
    lanes = [
        np.array([[0.5, 10., 0.], [14., 10., 0.], [-13., 10., 0.]]),
        np.array([[0.1, 20., 0.], [0.2, 30., 0.]])
    ]
    results = dict(
        img=np.zeros((*SHAPE, 3), np.uint8),
        intrinsic=K.copy(),
        ground2cam=apollo_ground2cam(1.5, 0.0),
        lanes_3d=lanes,
        lane_visibility=[np.array([1., 1., 1.], np.float32),
                         np.array([0., 1.], np.float32)])
    # u = 145, 280, 10: after 1.25 x + 0.125 - 10: 171.4 (in), 340.1 (out), 2.6 (in)
    out = LaneRandomScaleCrop().apply(results, 1.25, (10., 6.))
    np.testing.assert_array_equal(out['lane_visibility'][0], [1., 0., 1.])
    np.testing.assert_array_equal(out['lane_visibility'][1], [0., 1.])  # invisible stays
    assert out['lane_visibility'][0].dtype == np.float32
    np.testing.assert_array_equal(out['lanes_3d'][0], lanes[0])  # ground frame unchanged


def test_random_draws_stay_in_range():
    np.random.seed(3)
    crop = LaneRandomScaleCrop(scale_range=(0.8, 1.25), prob=1.0)
    assert crop.offset_range(1.25, 288) == (0, 72) and crop.offset_range(0.9, 288) == (-28, 0)
    for _ in range(30):
        out = crop(dict(img=np.zeros((*SHAPE, 3), np.uint8), intrinsic=K.copy(), ground2cam=G2C))
        scale, off_x, off_y = out['scale_crop']
        assert 0.8 <= scale <= 1.25
        for offset, size in ((off_x, 288), (off_y, 192)):
            low, high = crop.offset_range(scale, size)
            assert low <= offset <= high and offset == int(offset)
    skipped = LaneRandomScaleCrop(prob=0.0)(dict(img=np.zeros((*SHAPE, 3), np.uint8),
                                                 intrinsic=K.copy(),
                                                 ground2cam=G2C))
    assert skipped['scale_crop'] is None and (skipped['intrinsic'] == K).all()


def test_bad_arguments_and_wrong_place():
    for scale_range in ((0., 1.), (1.2, 1.1), (1.0, float('nan'))):
        with pytest.raises(ValueError, match='scale_range'):
            LaneRandomScaleCrop(scale_range=scale_range)
    with pytest.raises(ValueError, match='interpolation'):
        LaneRandomScaleCrop(interpolation='area')
    results = dict(img=np.zeros((*SHAPE, 3), np.uint8),
                   intrinsic=K.copy(),
                   ground2cam=G2C,
                   gt_image_targets={})
    with pytest.raises(RuntimeError, match='before the target generators'):
        LaneRandomScaleCrop().apply(results, 1.1, (0., 0.))
    with pytest.raises(KeyError, match='img'):
        LaneRandomScaleCrop(prob=1.0)(dict(intrinsic=K))
