# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""LaneRandomFlip: image, lanes, labels, height map and camera mirrored, by hand."""
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.datasets.transforms import (GenerateBEVLaneTargets,
                                                              GenerateImageLaneTargets,
                                                              LaneRandomFlip, LaneResize)
from projects.HSDF_Lane.hsdf_lane.structures.camera_frames import (apollo_ground2cam,
                                                                   openlane_ground2cam,
                                                                   project_to_image)

GRID = dict(forward_range=(3.0, 103.0), lateral_range=(-12.0, 12.0), resolution=1.0)
K = np.array([[100., 0., 140.3], [0., 100., 95.7], [0., 0., 1.]])
SHAPE = (192, 288)


def _rot(axis: int, angle: float) -> np.ndarray:
    cos, sin = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    matrix = np.eye(3)
    matrix[i, i], matrix[i, j], matrix[j, i], matrix[j, j] = cos, -sin, sin, cos
    return matrix


def _extrinsic() -> np.ndarray:
    """A Waymo camera -> vehicle matrix with yaw, pitch and roll, 1.6 m high."""
    extrinsic = np.eye(4)
    extrinsic[:3, :3] = _rot(2, 0.03) @ _rot(1, 0.04) @ _rot(0, -0.02)
    extrinsic[:3, 3] = (1.5, 0.2, 1.6)
    return extrinsic


def _results(ori: bool = False) -> dict:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (*SHAPE, 3), dtype=np.uint8)
    height = np.tile(np.arange(24, dtype=np.float32), (100, 1))[None]  # column index
    mask = np.zeros((1, 100, 24), np.float32)
    mask[0, :, :5] = 1  # the five leftmost columns
    results = dict(
        img=img,
        img_shape=SHAPE,
        ori_shape=SHAPE,
        intrinsic=K.copy(),
        ground2cam=openlane_ground2cam(_extrinsic()),
        extrinsic=_extrinsic(),
        lanes_3d=[
            np.array([[-1.8, 5., 0.1], [-1.7, 30., 0.3]], np.float32),
            np.array([[2.0, 6., 0.], [2.4, 40., 0.5], [2.6, 60., 1.]], np.float32)
        ],
        lane_visibility=[np.array([1., 1.], np.float32),
                         np.array([1., 0., 1.], np.float32)],
        lane_labels=np.array([5, 20], np.int64),
        height_map_path='x.npy',
        gt_height_map=dict(height=height, mask=mask))
    if ori:  # a 480 x 320 file image resized to the input first
        results.update(img=rng.integers(0, 256, (320, 480, 3), dtype=np.uint8),
                       img_shape=(320, 480),
                       ori_shape=(320, 480),
                       intrinsic=np.array([[170., 0., 231.4], [0., 170., 160.9], [0., 0., 1.]]))
        results = LaneResize(size=SHAPE)(results)
    return results


def test_camera_by_hand_level_camera():
    # level camera 1.5 m high: ground (2, 10, 0) -> camera (2, 1.5, 10) -> u = 20 + 140.3
    results = dict(img=np.zeros((*SHAPE, 3), np.uint8),
                   intrinsic=K.copy(),
                   ground2cam=apollo_ground2cam(1.5, 0.0))
    flipped = LaneRandomFlip(GRID).apply(results)
    np.testing.assert_allclose(flipped['intrinsic'],
                               [[100., 0., 146.7], [0., 100., 95.7], [0., 0., 1.]],
                               atol=1e-12)
    uv, _ = project_to_image([[-2., 10., 0.]], flipped['intrinsic'], flipped['ground2cam'])
    np.testing.assert_allclose(uv, [[126.7, 110.7]], atol=1e-9)  # 287 - 160.3, 95.7 + 15


def test_projection_is_mirrored_and_camera_is_rigid():
    results = _results()
    points = np.array([[-5., 8., 0.2], [0.3, 20., -0.4], [7., 60., 1.5], [-11., 90., 0.]])
    uv, depth = project_to_image(points, results['intrinsic'], results['ground2cam'])
    flipped = LaneRandomFlip(GRID).apply(_results())
    mirrored = points * [-1., 1., 1.]
    uv_new, depth_new = project_to_image(mirrored, flipped['intrinsic'], flipped['ground2cam'])
    np.testing.assert_allclose(uv_new[:, 0], SHAPE[1] - 1 - uv[:, 0], atol=1e-9)
    np.testing.assert_allclose(uv_new[:, 1], uv[:, 1], atol=1e-9)
    np.testing.assert_allclose(depth_new, depth, atol=1e-12)
    rotation = flipped['ground2cam'][:3, :3]
    assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
    # the flipped OpenLane extrinsic gives the flipped ground2cam
    np.testing.assert_allclose(openlane_ground2cam(flipped['extrinsic']),
                               flipped['ground2cam'],
                               atol=1e-12)


def test_image_lanes_labels_and_height_map_by_hand():
    results = _results()
    img = results['img'].copy()
    flipped = LaneRandomFlip(GRID).apply(results)
    np.testing.assert_array_equal(flipped['img'][:, 0], img[:, 287])
    np.testing.assert_array_equal(flipped['img'][:, 100], img[:, 187])
    np.testing.assert_array_equal(flipped['lanes_3d'][0],
                                  np.float32([[1.8, 5., 0.1], [1.7, 30., 0.3]]))
    np.testing.assert_array_equal(flipped['lanes_3d'][1],
                                  np.float32([[-2.0, 6., 0.], [-2.4, 40., 0.5], [-2.6, 60., 1.]]))
    assert flipped['lanes_3d'][1].dtype == np.float32
    np.testing.assert_array_equal(flipped['lane_visibility'][1], [1., 0., 1.])
    np.testing.assert_array_equal(flipped['lane_labels'], [6, 20])  # curbs merged: 20 stays
    height, mask = flipped['gt_height_map']['height'], flipped['gt_height_map']['mask']
    # column j is centred at x = -11.5 + j; after the flip it holds the old column of -x
    np.testing.assert_array_equal(height[0, 7], 23 - np.arange(24))
    assert mask.sum() == 500 and mask[0, :, 19:].all()  # now the five rightmost columns


def test_labels_swap_and_curbs():
    flip = LaneRandomFlip(GRID)
    np.testing.assert_array_equal(flip.flip_labels([0, 1, 2, 5, 6, 11, 12, 20]),
                                  [0, 1, 2, 6, 5, 12, 11, 20])
    with pytest.raises(ValueError, match='merge_curb_categories=False'):
        flip.flip_labels([21])
    unmerged = LaneRandomFlip(GRID, merge_curb_categories=False)
    np.testing.assert_array_equal(unmerged.flip_labels([20, 21, 7]), [21, 20, 7])


def test_twice_is_identity_with_ori_intrinsic():
    results = _results(ori=True)
    before = {
        key: (value.copy() if isinstance(value, np.ndarray) else value)
        for key, value in results.items()
    }
    flip = LaneRandomFlip(GRID)
    once = flip.apply(dict(results))
    # ori_intrinsic mirrors about its own image width (480): cx' = 479 - cx
    assert once['ori_intrinsic'][0, 2] == pytest.approx(479 - 231.4, abs=1e-12)
    assert once['intrinsic'][0, 2] == pytest.approx(287 - 231.4 * 0.6, abs=1e-12)
    twice = flip.apply(once)
    for key in ('img', 'intrinsic', 'ori_intrinsic', 'ground2cam', 'extrinsic', 'lane_labels'):
        np.testing.assert_allclose(twice[key], before[key], atol=1e-12, err_msg=key)
    for new, old in zip(twice['lanes_3d'], before['lanes_3d']):
        np.testing.assert_array_equal(new, old)
    for key in ('height', 'mask'):
        np.testing.assert_array_equal(twice['gt_height_map'][key], before['gt_height_map'][key])


def test_targets_after_the_flip_are_mirrored():
    results = _results(ori=True)
    image_targets = GenerateImageLaneTargets(output_size=(48, 72), thickness=2)
    bev_targets = GenerateBEVLaneTargets(bev_grid=GRID,
                                         heatmap_sigma=1.0,
                                         heatmap_radius=3,
                                         min_lane_length=3.0)

    def polylines(res):
        return image_targets.project_lanes(res['lanes_3d'], res['lane_visibility'],
                                           res['ori_intrinsic'], res['ground2cam'],
                                           res['ori_shape'])

    plain = polylines(results)
    plain_bev, _ = bev_targets.generate(results['lanes_3d'], results['lane_visibility'])
    flipped = LaneRandomFlip(GRID).apply(results)
    mirrored = polylines(flipped)
    assert len(plain) == len(mirrored) == 2
    for old, new in zip(plain, mirrored):  # the 2D targets are mirrored on their 72-wide map
        np.testing.assert_allclose(new[:, 0], 71 - old[:, 0], atol=1e-9)
        np.testing.assert_allclose(new[:, 1], old[:, 1], atol=1e-9)
    bev, _ = bev_targets.generate(flipped['lanes_3d'], flipped['lane_visibility'])
    np.testing.assert_array_equal(bev['seg'], plain_bev['seg'][..., ::-1])
    lane = bev['seg'] > 0
    np.testing.assert_allclose(bev['offset'][lane],
                               1 - plain_bev['offset'][..., ::-1][lane],
                               atol=1e-6)


def test_probability_and_keys():
    np.random.seed(0)
    never = LaneRandomFlip(GRID, prob=0.0)(_results())
    assert never['flip'] is False and never['flip_direction'] is None
    np.testing.assert_array_equal(never['intrinsic'], K)
    always = LaneRandomFlip(GRID, prob=1.0)(_results())
    assert always['flip'] is True and always['flip_direction'] == 'horizontal'
    flips = [LaneRandomFlip(GRID, prob=0.5)(_results())['flip'] for _ in range(200)]
    assert 70 < sum(flips) < 130


def test_bad_grid_and_wrong_place():
    with pytest.raises(ValueError, match='not symmetric'):
        LaneRandomFlip(dict(forward_range=(3., 103.), lateral_range=(-10., 12.), resolution=1.))
    with pytest.raises(ValueError, match='prob'):
        LaneRandomFlip(GRID, prob=1.5)
    flip = LaneRandomFlip(GRID)
    results = _results()
    results['gt_bev_targets'] = {}
    with pytest.raises(RuntimeError, match='before the target generators'):
        flip.apply(results)
    results = _results()
    del results['gt_height_map']
    with pytest.raises(RuntimeError, match='after LoadLaneHeightMap'):
        flip.apply(results)
    results = _results()
    results['gt_height_map']['mask'] = np.zeros((1, 200, 48), np.float32)
    with pytest.raises(ValueError, match=r'gt_height_map"\]\["mask"\] has shape'):
        flip.apply(results)
    with pytest.raises(KeyError, match='ground2cam'):
        flip.apply(dict(img=np.zeros((4, 4, 3), np.uint8), intrinsic=K))
