# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.datasets.transforms import GenerateBEVLaneTargets
from projects.HSDF_Lane.hsdf_lane.datasets.transforms.lane_target_utils import \
    gaussian_lane_heatmap
from projects.HSDF_Lane.hsdf_lane.registry import TRANSFORMS

BEV_GRID = dict(forward_range=(3., 103.), lateral_range=(-12., 12.), resolution=0.5)


def _lane(x, y):
    """Ground points (n, 3) for lateral positions ``x`` and forward positions ``y``."""
    y = np.asarray(y, float)
    return np.stack([np.broadcast_to(np.asarray(x, float), y.shape), y, np.zeros_like(y)], 1)


def _generate(lanes, visibility, **kwargs):
    transform = TRANSFORMS.build(dict(type='GenerateBEVLaneTargets', bev_grid=BEV_GRID, **kwargs))
    results = transform(dict(lanes_3d=lanes, lane_visibility=visibility))
    return results['gt_bev_targets'], results['bev_target_lane_indices']


def _known_lanes():
    lane_a = _lane(1.1, [10.2, 20., 30., 40.1, 50., 80.])  # col 26.2, tail invisible
    vis_a = np.array([1., 1., 1., 1., 0., 0.])
    lane_b = _lane(8.0, [20., 22.])  # 2 m long: too short
    lane_c = _lane(-3.0, [10., 30.])  # no visible point
    y_d = np.array([20.1, 25., 30.1])
    lane_d = _lane(-9.95 + 0.2 * y_d, y_d)  # col = 45.3 - 0.2 row
    lanes = [lane_a, lane_b, lane_c, lane_d]
    visibility = [vis_a, np.ones(2), np.zeros(2), np.ones(3)]
    return lanes, visibility


def _reference_maps(lanes, shape=(200, 48), samples=20):
    """Per-sample loop reference of the documented semantics (straight, row-monotonic lanes)."""
    instance = np.zeros(shape, np.int64)
    offset = np.zeros(shape)
    for lane_id, points in enumerate(lanes, 1):
        rows = (103. - points[:, 1]) / 0.5
        cols = (points[:, 0] + 12.) / 0.5
        order = np.argsort(rows)
        cells = {}
        k = int(np.ceil(rows.min() * samples))
        while k / samples < rows.max():
            r = k / samples
            c = float(np.interp(r, rows[order], cols[order]))
            cell = (int(np.floor(r)), int(np.floor(c)))
            if 0 <= cell[0] < shape[0] and 0 <= cell[1] < shape[1]:
                cells.setdefault(cell, []).append(c - np.floor(c))
            k += 1
        for cell, fractions in cells.items():
            instance[cell] = lane_id
            offset[cell] = np.mean(fractions)
    return instance, offset


def test_known_geometry_cells_offsets_and_ids():
    lanes, visibility = _known_lanes()
    targets, kept = _generate(lanes, visibility)
    instance, offset, seg = targets['instance'][0], targets['offset'][0], targets['seg'][0]
    assert kept.tolist() == [0, 3]  # lanes B (short) and C (invisible) get no target
    # lane A: y in [10.2, 40.1] -> rows 125..185 (row = (103 - y) / 0.5), col 26, offset 0.2
    rows_a, cols_a = np.nonzero(instance == 1)
    assert rows_a.tolist() == list(range(125, 186))
    assert set(cols_a.tolist()) == {26}
    np.testing.assert_allclose(offset[125:186, 26], 0.2, atol=1e-5)
    # lane D: col = 45.3 - 0.2 * row; in row i the 20 samples cover col 45.3 - 0.2 i - [0, 0.19]
    assert instance[150, 15] == 2 and offset[150, 15] == pytest.approx(0.205, abs=1e-5)
    assert instance[152, 14] == 2 and offset[152, 14] == pytest.approx(0.805, abs=1e-5)
    assert instance[160, 13] == 2 and offset[160, 13] == pytest.approx(0.205, abs=1e-5)
    # first row 145: samples at 145.8 .. 145.95 -> cols 16.14 .. 16.11
    assert instance[145, 16] == 2 and offset[145, 16] == pytest.approx(0.125, abs=1e-5)
    # last row 165: samples 165.0 .. 165.75 (end excluded) -> cols 12.3 .. 12.15
    assert instance[165, 12] == 2 and offset[165, 12] == pytest.approx(0.225, abs=1e-5)
    assert not np.any(instance[166:] == 2) and not np.any(instance[:145] == 2)
    np.testing.assert_array_equal(seg, (instance > 0).astype(np.float32))
    ref_instance, ref_offset = _reference_maps([lanes[0][:4], lanes[3]])
    np.testing.assert_array_equal(instance, ref_instance)
    np.testing.assert_allclose(offset, ref_offset, atol=1e-6)


def test_shapes_dtypes_and_value_ranges():
    lanes, visibility = _known_lanes()
    targets, _ = _generate(lanes, visibility)
    for key, dtype in (('seg', np.float32), ('instance', np.int64), ('offset', np.float32),
                       ('heatmap', np.float32)):
        assert targets[key].shape == (1, 200, 48) and targets[key].dtype == dtype, key
    assert set(np.unique(targets['seg']).tolist()) == {0.0, 1.0}
    assert targets['offset'].min() >= 0.0 and targets['offset'].max() < 1.0
    assert targets['offset'][targets['seg'] == 0].max() == 0.0


def test_heatmap_peaks_on_lane_and_matches_brute_force():
    lanes, visibility = _known_lanes()
    targets, _ = _generate(lanes, visibility)
    heatmap, lane_cells = targets['heatmap'][0], targets['seg'][0] > 0
    assert np.all(heatmap[lane_cells] == 1.0)
    assert np.all(heatmap[~lane_cells] < 1.0)
    # lane A occupies column 26 of rows 125..185: 1, 3 and 6 cells to the right
    assert heatmap[150, 27] == pytest.approx(np.exp(-1 / 8), abs=1e-6)
    assert heatmap[150, 29] == pytest.approx(np.exp(-9 / 8), abs=1e-6)
    assert heatmap[150, 32] == pytest.approx(np.exp(-36 / 8), abs=1e-6)
    assert heatmap[150, 33] == 0.0  # outside the 13 x 13 stamp
    reference = np.zeros((200, 48))
    for row, col in zip(*np.nonzero(lane_cells)):
        for dr in range(-6, 7):
            for dc in range(-6, 7):
                if 0 <= row + dr < 200 and 0 <= col + dc < 48:
                    value = np.exp(-(dr * dr + dc * dc) / (2 * 2.0**2))
                    reference[row + dr, col + dc] = max(reference[row + dr, col + dc], value)
    np.testing.assert_allclose(heatmap, reference, atol=1e-6)


def test_heatmap_square_window_corner():
    mask = np.zeros((20, 20), bool)
    mask[10, 10] = True
    heatmap = gaussian_lane_heatmap(mask, sigma=2.0, radius=6)
    # the corner of the 13 x 13 window is stamped (Chebyshev window, not a disc)
    assert heatmap[16, 16] == pytest.approx(np.exp(-72 / 8), rel=1e-5)
    assert heatmap[17, 10] == 0.0 and heatmap[10, 3] == 0.0
    assert gaussian_lane_heatmap(np.zeros((5, 5), bool), 2.0, 6).max() == 0.0


def test_row_zero_and_column_zero_are_marked():
    # x = -11.9 -> col 0.2; y in [90, 102.9] -> rows 0.2 .. 26, beyond-range points clipped
    lane = _lane(-11.9, [90., 102.9, 130.])
    targets, _ = _generate([lane], [np.ones(3)])
    instance = targets['instance'][0]
    assert np.nonzero(instance[:, 0])[0].tolist() == list(range(0, 26))
    assert instance[:, 1:].max() == 0
    assert targets['offset'][0, 0, 0] == pytest.approx(0.2, abs=1e-5)


def test_later_lane_wins_shared_cells():
    first = _lane(1.1, [10., 40.])  # col 26.2, rows 126..185
    second = _lane(1.3, [20., 30.])  # col 26.6, rows 146..165
    targets, _ = _generate([first, second], [np.ones(2), np.ones(2)])
    instance, offset = targets['instance'][0], targets['offset'][0]
    assert instance[150, 26] == 2 and offset[150, 26] == pytest.approx(0.6, abs=1e-5)
    assert instance[130, 26] == 1 and offset[130, 26] == pytest.approx(0.2, abs=1e-5)


def test_lane_turning_back_in_rows():
    # forward from y = 10 to 20 at x = 0 (col 24), then back to y = 15 at x = 3 (col 30)
    lane = _lane([0., 0., 3.], [10., 20., 15.])
    targets, _ = _generate([lane], [np.ones(3)])
    instance = targets['instance'][0]
    assert instance[172, 24] == 1  # first segment
    assert instance[172, 27] == 1  # second segment: col = 24 + 0.6 (row - 166)
    assert instance[172, 26] == 0


def test_no_lanes_and_all_invisible_do_not_crash():
    for lanes, visibility in (([], []), ([_lane(0.,
                                                [5., 50.])], [np.zeros(2)]), ([np.zeros(
                                                    (0, 3))], [np.zeros(0)])):
        targets, kept = _generate(lanes, visibility)
        assert kept.shape == (0, )
        assert targets['instance'].max() == 0 and targets['heatmap'].max() == 0.0
        assert targets['instance'].shape == (1, 200, 48)


def test_min_lane_length_and_arguments():
    lane = _lane(0., [10., 12.5])
    assert _generate([lane], [np.ones(2)])[1].tolist() == []
    assert _generate([lane], [np.ones(2)], min_lane_length=2.0)[1].tolist() == [0]
    with pytest.raises(ValueError, match='heatmap_sigma'):
        GenerateBEVLaneTargets(bev_grid=BEV_GRID, heatmap_sigma=0.0)
    with pytest.raises(ValueError, match='bev_grid has unknown keys'):
        GenerateBEVLaneTargets(bev_grid=dict(size=3))
    with pytest.raises(KeyError, match='lanes_3d'):
        GenerateBEVLaneTargets(bev_grid=BEV_GRID)(dict())
