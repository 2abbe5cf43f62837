# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/dataset_converters/make_pseudo_height_maps.py (hsdf_lane/datasets/converters/
pseudo_height_maps.py): geometry by hand, then E and F end to end
on the synthetic set against its exact height maps.

The synthetic generator renders no LiDAR: :func:`synthesize_lidar` samples a point cloud on the
exact road surface of a frame (its dense height map, i.e. the surface at the cell centres),
with range-dependent density, 2 cm noise, 10 % returns 0.5-2 m above the road (vehicles, poles)
and off-road returns 3 m up, and writes it in the Waymo vehicle frame.
"""
import os
import os.path as osp
import runpy
from pathlib import Path

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.datasets.converters import pseudo_height_maps as tool
from projects.HSDF_Lane.hsdf_lane.datasets.lane_parsing import load_openlane_json
from projects.HSDF_Lane.hsdf_lane.datasets.openlane_dataset import scan_openlane_annotations
from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane
from projects.HSDF_Lane.hsdf_lane.structures.bev_grid import BEVGrid
from projects.HSDF_Lane.hsdf_lane.structures.camera_frames import openlane_lane_to_ground

REPO_ROOT = Path(__file__).resolve().parents[2]
TOOL_MAIN = runpy.run_path(
    str(REPO_ROOT / 'tools' / 'dataset_converters' / 'make_pseudo_height_maps.py'),
    run_name='make_pseudo_height_maps')['main']

GRID = BEVGrid.from_cfg(dict(forward_range=(3., 13.), lateral_range=(-4., 4.), resolution=0.5))
PAPER_GRID = BEVGrid()


def _plane(x, y):
    return 0.05 * y + 0.02 * x


def test_lane_surface_is_exact_for_a_plane_and_nearest_within_the_margin():
    ys = np.linspace(3.0, 13.0, 11)
    lanes = [np.stack([np.full(11, x), ys, _plane(x, ys)], 1) for x in (-2.0, 2.0)]
    points = tool.resample_lane_points(lanes, [np.ones(11), np.ones(11)], spacing=0.25)
    result = tool.lane_height_map(points, GRID, lateral_margin=0.3)
    x, y = GRID.cell_centers()
    inside = np.abs(x) < 2.0
    np.testing.assert_allclose(result[0][inside], _plane(x, y)[inside], atol=1e-6)
    edge = np.isclose(np.abs(x), 2.25)  # 0.25 m from the lanes: nearest lane point
    np.testing.assert_allclose(result[0][edge], _plane(np.sign(x) * 2.0, y)[edge], atol=1e-6)
    assert np.all(result[1][inside | edge] == 1)
    assert np.all(result[1][np.abs(x) > 2.5] == 0) and np.all(result[0][result[1] == 0] == 0)


def test_single_straight_lane_and_invisible_points():
    ys = np.linspace(3.0, 13.0, 21)
    lane = np.stack([np.zeros(21), ys, np.full(21, 0.4)], 1)
    visibility = np.ones(21)
    visibility[10:] = 0  # only y <= 7.5 m visible
    points = tool.resample_lane_points([lane], [visibility], spacing=0.5)
    assert points[:, 1].max() == pytest.approx(7.5)
    result = tool.lane_height_map(points, GRID, lateral_margin=1.0)  # collinear: no hull
    x, y = GRID.cell_centers()
    near = (np.abs(x) <= 0.75) & (y <= 7.5)
    assert np.all(result[1][near] == 1) and np.allclose(result[0][near], 0.4)
    assert np.all(result[1][(y > 8.5) | (np.abs(x) > 1.0)] == 0)
    assert tool.lane_height_map(np.zeros((0, 3)), GRID, 1.0).sum() == 0


def test_vehicle_to_ground_by_hand_and_against_the_lane_conversion():
    extrinsic = np.array([[1., 0., 0., 1.5], [0., 1., 0., 0.1], [0., 0., 1., 2.0],
                          [0., 0., 0., 1.]])
    # x_g = -(y_v - 0.1), y_g = x_v - 1.5, z_g = z_v
    np.testing.assert_allclose(tool.vehicle_to_ground(np.array([[10., 1., 0.3]]), extrinsic),
                               [[-0.9, 8.5, 0.3]], atol=1e-12)
    pitch = np.radians(3.0)
    rotation = np.array([[np.cos(pitch), 0., np.sin(pitch)], [0., 1., 0.],
                         [-np.sin(pitch), 0., np.cos(pitch)]])
    extrinsic[:3, :3] = rotation
    cam_points = np.array([[20., 1., -1.8], [45., -3., -2.1]]).T  # Waymo camera frame (3, n)
    vehicle = (rotation @ cam_points).T + extrinsic[:3, 3]
    np.testing.assert_allclose(tool.vehicle_to_ground(vehicle, extrinsic),
                               openlane_lane_to_ground(cam_points, extrinsic), atol=1e-9)


def test_robust_cell_statistics_and_lidar_fill():
    x, y = GRID.cell_centers()
    cell_points = np.array([[x[4, 3], y[4, 3], z] for z in (0.0, 0.01, 0.02, 1.5)])
    lone = np.array([[x[9, 9], y[9, 9], 0.7]])
    heights = tool.lidar_cell_heights(np.concatenate([cell_points, lone]), GRID, min_points=2,
                                      inlier_band=0.3)
    assert heights[4, 3] == pytest.approx(0.01)  # the 1.5 m return is not road
    assert np.isnan(heights[9, 9]) and np.isfinite(heights).sum() == 1
    lane_map = np.zeros((2, *GRID.shape), np.float32)
    lane_map[:, 4:6, 2:5] = [[[0.05]], [[1.0]]]
    heights[0, 0] = 0.2  # off-road: farther than the road margin from the lane region
    heights[5, 2] = 2.0  # deviates from the lane surface by more than max_deviation
    fused = tool.lidar_lane_height_map(heights, lane_map, GRID, road_margin=1.0,
                                       max_deviation=1.0)
    assert fused[0, 4, 3] == pytest.approx(0.01) and fused[1, 4, 3] == 1
    assert fused[0, 5, 2] == pytest.approx(0.05)  # rejected LiDAR cell -> lane surface
    assert fused[1, 0, 0] == 0 and fused[1].sum() == lane_map[1].sum()


def test_vectorised_cell_statistics_match_numpy_quantile_and_median():
    rng = np.random.default_rng(1)
    points = np.c_[rng.uniform(-4, 4, 3000), rng.uniform(3, 13, 3000), rng.normal(0, 0.1, 3000)]
    points[::5, 2] += rng.uniform(0.0, 2.0, len(points[::5]))
    heights = tool.lidar_cell_heights(points, GRID, min_points=3, inlier_band=0.2)
    row, col = GRID.ground_to_grid(points[:, 0], points[:, 1])
    cell = np.floor(row).astype(int) * GRID.shape[1] + np.floor(col).astype(int)
    for index in np.unique(cell)[::7]:
        values = points[cell == index, 2]
        r, c = divmod(int(index), GRID.shape[1])
        if len(values) < 3:
            assert np.isnan(heights[r, c])
            continue
        kept = values[values <= np.quantile(values, 0.25) + 0.2]
        assert heights[r, c] == pytest.approx(np.median(kept), abs=1e-12)


def synthesize_lidar(data_root: str, split: str, out_dir: str, seed: int = 0) -> None:
    """Write ``<out_dir>/<segment>/<ts>.npy`` (N, 4) vehicle-frame points for every frame."""
    rng = np.random.default_rng(seed)
    x, y = PAPER_GRID.cell_centers()
    for frame in scan_openlane_annotations(osp.join(data_root, 'lane3d_1000'), split):
        info = load_openlane_json(
            osp.join(data_root, 'lane3d_1000', osp.splitext(frame)[0] + '.json'), frame)
        gt = np.load(osp.join(data_root, info['height_map_path']))
        # returns per cell fall off with range (about 8 per cell at 3 m, 1 at 60 m)
        counts = rng.poisson(np.clip(25.0 / y, 0.3, 8.0))
        cells = np.repeat(np.arange(x.size), counts.ravel())
        px = x.ravel()[cells] + rng.uniform(-0.25, 0.25, cells.size)
        py = y.ravel()[cells] + rng.uniform(-0.25, 0.25, cells.size)
        road = gt[1].ravel()[cells] > 0.5
        pz = np.where(road, gt[0].ravel()[cells] + rng.normal(0.0, 0.02, cells.size), 3.0)
        lifted = road & (rng.random(cells.size) < 0.1)
        pz[lifted] += rng.uniform(0.5, 2.0, int(lifted.sum()))
        ground = np.stack([px, py, pz], 1)
        to_ground = np.eye(4)
        probe = np.eye(3)  # vehicle_to_ground is affine: recover and invert it
        origin = tool.vehicle_to_ground(np.zeros((1, 3)), info['extrinsic'])[0]
        to_ground[:3, :3] = (tool.vehicle_to_ground(probe, info['extrinsic']) - origin).T
        to_ground[:3, 3] = origin
        vehicle = (np.linalg.inv(to_ground) @ np.c_[ground, np.ones(len(ground))].T).T[:, :3]
        points = np.c_[vehicle, rng.random(len(vehicle))].astype(np.float32)
        path = osp.join(out_dir, info['segment'], f'{info["timestamp"]}.npy')
        os.makedirs(osp.dirname(path), exist_ok=True)
        np.save(path, points)


@pytest.fixture(scope='module')
def synthetic_root(tmp_path_factory):
    root = str(tmp_path_factory.mktemp('synthetic'))
    generate_synthetic_openlane(root, 6, 0, seed=3, image_size=(320, 224), progress=False)
    return root


def test_lane_and_lidar_pseudo_maps_against_the_exact_maps(synthetic_root, tmp_path):
    out_e, out_f, lidar = (str(tmp_path / name) for name in ('e', 'f', 'lidar'))
    common = ['--data-root', synthetic_root, '--split', 'training', '--compare-gt']
    lanes = TOOL_MAIN(['lanes', '--out-dir', out_e] + common)
    synthesize_lidar(synthetic_root, 'training', lidar)
    fused = TOOL_MAIN(['lidar', '--out-dir', out_f, '--lidar-dir', lidar] + common)
    print(f'\npseudo height maps vs exact: E (lanes) MAE {lanes["mae"]:.4f} m, RMSE '
          f'{lanes["rmse"]:.4f} m, coverage {lanes["coverage"]:.3f}; F (LiDAR + lanes) MAE '
          f'{fused["mae"]:.4f} m, RMSE {fused["rmse"]:.4f} m, coverage {fused["coverage"]:.3f}')
    written = sorted(os.listdir(osp.join(out_e, 'heightmap_training')))
    assert len(written) > 0
    sample = np.load(osp.join(out_e, 'heightmap_training', written[0],
                              os.listdir(osp.join(out_e, 'heightmap_training',
                                                  written[0]))[0]))
    assert sample.shape == (2, 200, 48) and sample.dtype == np.float32
    assert set(np.unique(sample[1])) <= {0.0, 1.0}
    # lanes alone: a useful surface over most of the road; LiDAR: close to the exact map
    assert lanes['coverage'] > 0.3 and lanes['mae'] < 0.3
    assert fused['mae'] < 0.05 and fused['mae'] < lanes['mae']
    assert fused['coverage'] >= lanes['coverage']


def test_missing_lidar_file_names_the_file(synthetic_root, tmp_path):
    with pytest.raises(FileNotFoundError, match='LiDAR file does not exist'):
        TOOL_MAIN(['lidar', '--data-root', synthetic_root, '--out-dir', str(tmp_path / 'o'),
                   '--lidar-dir', str(tmp_path / 'none')])
    bad = tmp_path / 'bad.bin'
    np.arange(7, dtype=np.float32).tofile(bad)
    with pytest.raises(ValueError, match='multiple of --bin-columns 4'):
        tool.load_lidar(str(bad), 4)
