# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Dense height-map ground truth of synthetic frames."""
from dataclasses import replace

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane_core.bev_grid import BEVGrid
from projects.HSDF_Lane.synthetic_openlane import (RoadModel, SyntheticSceneConfig,
                                                   compute_height_map, frame_geometry,
                                                   render_frame, sample_segment)

PAPER_GRID = dict(forward_range=(3., 103.), lateral_range=(-12., 12.), resolution=0.5)


@pytest.fixture(scope='module')
def sampled_frames():
    config = SyntheticSceneConfig(tight_curve_probability=0.5,
                                  vertical_curve_probability=1.0,
                                  merge_split_probability=0.5)
    return [
        render_frame(sample_segment(7, 'training', index, config, (480, 320)),
                     3,
                     bev_grid=PAPER_GRID) for index in range(4)
    ]


def test_height_map_layout(sampled_frames):
    for frame in sampled_frames:
        height_map = frame.height_map
        assert height_map.shape == (2, 200, 48) and height_map.dtype == np.float32
        mask = height_map[1]
        assert set(np.unique(mask)) <= {0.0, 1.0} and 0.2 < mask.mean() <= 1.0
        assert (height_map[0][mask == 0] == 0).all()


def test_cells_lie_on_the_analytic_surface(sampled_frames):
    x, y = BEVGrid.from_cfg(PAPER_GRID).cell_centers()
    counts = np.zeros(2, dtype=int)
    for frame in sampled_frames:
        scene, geom, height_map = frame.scene, frame.geom, frame.height_map
        valid = height_map[1] > 0
        # Back to the map frame: the cell point must be on z(s, d) and above the cell centre.
        cells = np.stack([x.ravel(), y.ravel(), height_map[0].ravel()], axis=1).astype(np.float64)
        points = geom.ground_to_map(cells)
        s, d = scene.road.locate(points[:, 0], points[:, 1], geom.station - 30, geom.station + 400,
                                 2.0)
        error = scene.road.surface_height(s, d) - points[:, 2]
        assert np.abs(error[valid.ravel()]).max() < 1e-4
        assert scene.road.in_corridor(s, d)[valid.ravel()].all()
        # Invalid cells (height 0) are off the surface; away from the corridor edges (the ground
        # vertical is tilted by a few degrees) the mask must still follow the corridor.
        road = scene.road
        left, right = road.sample(road.corridor_left, s), road.sample(road.corridor_right, s)
        clear_inside = (d < left - 0.5) & (d > right + 0.5)
        clear_outside = (d > left + 0.5) | (d < right - 0.5)
        assert valid.ravel()[clear_inside].all() and not valid.ravel()[clear_outside].any()
        counts += (clear_inside.sum(), clear_outside.sum())
    assert counts[0] > 4000 and counts[1] > 500


def _bilinear(height_map, grid, points):
    row, col = grid.ground_to_grid(points[:, 0], points[:, 1])
    row, col = row - 0.5, col - 0.5
    r0, c0 = np.floor(row).astype(int), np.floor(col).astype(int)
    inside = (r0 >= 0) & (r0 < grid.num_rows - 1) & (c0 >= 0) & (c0 < grid.num_cols - 1)
    r0, c0, fr, fc = r0[inside], c0[inside], (row - np.floor(row))[inside], \
        (col - np.floor(col))[inside]
    corners = [(r0, c0, (1 - fr) * (1 - fc)), (r0 + 1, c0, fr * (1 - fc)),
               (r0, c0 + 1, (1 - fr) * fc), (r0 + 1, c0 + 1, fr * fc)]
    valid = np.all([height_map[1][r, c] > 0 for r, c, _ in corners], axis=0)
    value = sum(height_map[0][r, c] * w for r, c, w in corners)
    return value[valid], points[inside][valid]


def test_lane_heights_match_the_height_map(sampled_frames):
    grid = BEVGrid.from_cfg(PAPER_GRID)
    checked = 0
    for frame in sampled_frames:
        for lane in frame.lanes:
            interpolated, points = _bilinear(frame.height_map, grid, lane.ground)
            assert np.abs(interpolated - points[:, 2]).max() < 0.005
            checked += len(points)
    assert checked > 1000
    heights = np.concatenate([f.height_map[0][f.height_map[1] > 0] for f in sampled_frames])
    assert np.abs(heights).max() > 0.5


def test_vertical_curve_ahead_has_the_hand_computed_heights():
    config = SyntheticSceneConfig(merge_split_probability=0.0)
    scene = sample_segment(3, 'training', 0, config, (480, 320))
    road = scene.road
    s = road.s_start + road.step * np.arange(road.size)
    zero = np.zeros_like(s)
    # Level road, then a 40 m vertical curve from 0 to 8 % starting 40 m ahead of the car.
    grade = np.interp(s, [s[0], 40.0, 80.0, s[-1]], [0.0, 0.0, 0.08, 0.08])
    profile = replace(road.profile,
                      curvature=zero,
                      grade=grade,
                      unevenness=zero,
                      bank=zero,
                      crown=0.0)
    drive = dict(scene.drive, wander_amplitude=0.0, body_pitch=0.0, body_roll=0.0)
    scene = replace(scene, road=RoadModel(profile), drive=drive, assets={})
    geom = frame_geometry(scene, 0)
    height_map = compute_height_map(scene, geom, PAPER_GRID)
    grid = BEVGrid.from_cfg(PAPER_GRID)
    x, y = grid.cell_centers()
    station = y + scene.extrinsic[0, 3]
    expected = np.where(
        station < 40.0, 0.0,
        np.where(station < 80.0, 0.001 * (station - 40.0)**2, 1.6 + 0.08 * (station - 80.0)))
    lateral = geom.lateral + scene.extrinsic[1, 3] - x
    corridor = ((lateral <= scene.layout.corridor_left[0]) &
                (lateral >= scene.layout.corridor_right[0]))
    assert ((height_map[1] > 0) == corridor).all()
    np.testing.assert_allclose(height_map[0][corridor], expected[corridor], atol=1e-3)
    # Farthest row (102.75 m ahead of the camera, which is tx ahead of the vehicle origin).
    far = 1.6 + 0.08 * (102.75 + scene.extrinsic[0, 3] - 80.0)
    np.testing.assert_allclose(height_map[0, 0][corridor[0]], far, atol=1e-3)


def test_custom_grid():
    scene = sample_segment(0, 'training', 0, SyntheticSceneConfig(), (480, 320))
    grid = dict(forward_range=(5., 45.), lateral_range=(-8., 8.), resolution=0.25)
    height_map = compute_height_map(scene, frame_geometry(scene, 0), grid)
    assert height_map.shape == (2, 160, 64)
    with pytest.raises(ValueError, match='unknown keys'):
        compute_height_map(scene, frame_geometry(scene, 0), dict(size=3))
