# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import numpy as np
import pytest
import torch
from scipy.special import expit, logit

from projects.HSDF_Lane.hsdf_lane.models.task_modules import (LanePostProcessor, greedy_row_cluster)
from projects.HSDF_Lane.hsdf_lane.registry import TASK_UTILS
from projects.HSDF_Lane.hsdf_lane.structures import BEVGrid

BEV_GRID = dict(forward_range=(3.0, 103.0), lateral_range=(-12.0, 12.0), resolution=0.5)


def _height(y):
    return 0.02 * (y - 3.0) + 0.3 * np.sin(y / 15.0)


# name: (x(y), first row, last row, embedding centre, seg logit, two pixels wide)
LANES = {
    'straight': (lambda y: -6.3 + 0.004 * (y - 3.0), 10, 189, (0.0, 0.0), 2.0, False),
    'wavy': (lambda y: 1.1 + 0.8 * np.sin(y / 20.0), 0, 150, (15.0, 0.0), 3.0, True),
    'curved': (lambda y: 4.2 + 0.0006 * (y - 3.0)**2, 40, 199, (0.0, 15.0), 4.0, False),
}


def _scene():
    """Hand-made BEV maps of 3 lanes plus 2 distractors, and the expected lane points."""
    grid = BEVGrid.from_cfg(BEV_GRID)
    rng = np.random.default_rng(0)
    seg = np.full(grid.shape, -5.0)
    offset = np.zeros(grid.shape)
    embedding = np.zeros((2, ) + grid.shape)
    height = np.repeat(_height(grid.row_centers())[:, None], grid.num_cols, axis=1)
    expected = {}
    for name, (lateral, first, last, centre, seg_logit, wide) in LANES.items():
        rows = np.arange(first, last + 1)
        y = grid.row_centers()[rows]
        x = lateral(y)
        column = (x - grid.lateral_range[0]) / grid.resolution
        cells, inside = np.divmod(column, 1.0)
        cells = cells.astype(int)
        assert np.all((inside > 1e-3) & (inside < 1 - 1e-3)) and np.all(cells < grid.num_cols - 1)
        if wide:
            # two cells per row whose (col + offset) average back to the lane's column
            right_half = inside > 0.5
            first_cells = np.where(right_half, cells, cells - 1)
            sub_offsets = np.where(right_half, inside - 0.5, inside + 0.5)
            pixels = [(first_cells, sub_offsets), (first_cells + 1, sub_offsets)]
        else:
            pixels = [(cells, inside)]
        for pixel_cols, pixel_offsets in pixels:
            seg[rows, pixel_cols] = seg_logit
            offset[rows, pixel_cols] = logit(pixel_offsets)
            embedding[:, rows, pixel_cols] = (np.asarray(centre)[:, None] +
                                              rng.normal(0.0, 0.3, (2, rows.size)))
        expected[name] = np.stack([x, y, _height(y)], axis=1)[::-1]
    # a 6-pixel blob over 3 rows (dropped by min_cluster_size=10) and a 12-pixel single row
    seg[5:8, 40:42] = 5.0
    embedding[:, 5:8, 40:42] = np.array([-15.0, -15.0])[:, None, None]
    seg[2, 0:12] = 5.0
    embedding[:, 2, 0:12] = np.array([-15.0, 15.0])[:, None]
    maps = dict(seg=seg[None], embedding=embedding, offset=offset[None], height=height[None])
    return maps, expected


def _names(points_list, expected):
    """Name of the expected lane closest in mean x to every predicted lane."""
    return [
        min(expected, key=lambda n: abs(expected[n][:, 0].mean() - points[:, 0].mean()))
        for points in points_list
    ]


def test_three_lanes_recovered():
    maps, expected = _scene()
    processor = TASK_UTILS.build(dict(type='LanePostProcessor', bev_grid=BEV_GRID))
    result = processor.process_single(**maps)
    names = _names(result.points, expected)
    assert sorted(names) == sorted(LANES)
    for name, points, score in zip(names, result.points, result.scores):
        assert points.dtype == np.float64 and points.shape == expected[name].shape
        assert np.all(np.diff(points[:, 1]) > 0)
        np.testing.assert_allclose(points[:, :2], expected[name][:, :2], atol=0.01)
        np.testing.assert_allclose(points[:, 2], expected[name][:, 2], atol=0.001)
        assert score == pytest.approx(expit(LANES[name][4]), rel=1e-9)
    assert result.labels.tolist() == [1, 1, 1]


def test_top_edge_shifts_y_by_half_a_cell_and_label_config():
    maps, _ = _scene()
    centre = LanePostProcessor(BEV_GRID).process_single(**maps)
    top = LanePostProcessor(BEV_GRID, row_coordinate='top_edge',
                            default_label=20).process_single(**maps)
    assert top.labels.tolist() == [20, 20, 20]
    for lane_centre, lane_top in zip(centre.points, top.points):
        np.testing.assert_allclose(lane_top[:, 1] - lane_centre[:, 1], 0.25, atol=1e-12)
        np.testing.assert_array_equal(lane_top[:, [0, 2]], lane_centre[:, [0, 2]])


def test_min_cluster_size_and_threshold():
    maps, _ = _scene()
    small = LanePostProcessor(BEV_GRID, min_cluster_size=5).process_single(**maps)
    # the 6-pixel blob is now a lane (3 rows, 2 columns each, offsets 0.5 -> x at column + 1)
    assert len(small) == 4
    blob = min(small.points, key=lambda p: p.shape[0])
    np.testing.assert_allclose(blob[:, 0], -12.0 + 41.0 * 0.5)
    np.testing.assert_allclose(blob[:, 1], [99.25, 99.75, 100.25])
    # a threshold above the lanes' logits (2 and 3) keeps only the curved lane (logit 4)
    high = LanePostProcessor(BEV_GRID, seg_threshold=3.5).process_single(**maps)
    assert len(high) == 1 and high.points[0].shape[0] == 160


def test_batched_call_with_float32_tensors():
    maps, expected = _scene()
    batch = {
        key: torch.from_numpy(np.stack([value, np.full_like(value, -5.0)])).float()
        for key, value in maps.items()
    }
    results = LanePostProcessor(BEV_GRID)(batch)
    assert [len(r) for r in results] == [3, 0]
    for name, points in zip(_names(results[0].points, expected), results[0].points):
        np.testing.assert_allclose(points[:, :2], expected[name][:, :2], atol=0.01)
        np.testing.assert_allclose(points[:, 2], expected[name][:, 2], atol=0.001)
    assert results[1].points == [] and results[1].scores.shape == (0, )


def test_bad_inputs():
    maps, _ = _scene()
    processor = LanePostProcessor(BEV_GRID)
    with pytest.raises(ValueError, match='seg'):
        processor.process_single(maps['seg'][:, :10], maps['embedding'], maps['offset'],
                                 maps['height'])
    with pytest.raises(ValueError, match='height'):
        processor({key: maps[key][None] for key in ('seg', 'embedding', 'offset')})
    with pytest.raises(ValueError, match='row_coordinate'):
        LanePostProcessor(BEV_GRID, row_coordinate='bottom')

    with pytest.raises(ValueError, match='cluster_order'):
        LanePostProcessor(BEV_GRID, cluster_order='random')


def _far_blur_scene():
    """Lanes A (column 10) and B (column 14) over rows 0-19; B's code is (11, 0), A's is (0, 0)
    except in the far rows 0-4, where it is blurred to (5, 0)."""
    grid = BEVGrid.from_cfg(BEV_GRID)
    seg = np.full(grid.shape, -5.0)
    embedding = np.zeros((2, ) + grid.shape)
    seg[:20, [10, 14]] = 2.0
    embedding[0, :20, 14] = 11.0
    embedding[0, :5, 10] = 5.0
    return dict(seg=seg, embedding=embedding, offset=np.zeros(grid.shape),
                height=np.zeros(grid.shape))


def test_cluster_order_near_first_seeds_centres_in_near_rows():
    maps = _far_blur_scene()
    x_a, x_b = -12.0 + 10.5 * 0.5, -12.0 + 14.5 * 0.5  # offset logit 0 -> cell centre
    # far first (official): row 0 founds a centre at (5, 0), B (distance 6 < 6.5) joins it and
    # moves it to (8, 0); from row 5 A's (0, 0) is 8 away and founds a second cluster. Lane 1
    # averages A and B in rows 0-4 (x midway) and is B below; lane 2 is A's rows 5-19.
    far = LanePostProcessor(BEV_GRID, min_cluster_size=10).process_single(**maps)
    assert [len(p) for p in far.points] == [20, 15]
    np.testing.assert_allclose(far.points[0][:, 0], [x_b] * 15 + [(x_a + x_b) / 2] * 5)
    np.testing.assert_allclose(far.points[1][:, 0], x_a)
    # near first: rows 19-5 found A at (0, 0) and B at (11, 0); A's blurred (5, 0) is 5 from A's
    # centre and 6 from B's, so both lanes come out whole (A first: creation order).
    near = LanePostProcessor(BEV_GRID, min_cluster_size=10,
                             cluster_order='near_first').process_single(**maps)
    assert [len(p) for p in near.points] == [20, 20]
    np.testing.assert_allclose(near.points[0][:, 0], x_a)
    np.testing.assert_allclose(near.points[1][:, 0], x_b)
    y_rows = 103.0 - (np.arange(20)[::-1] + 0.5) * 0.5
    for points in near.points:
        np.testing.assert_allclose(points[:, 1], y_rows)


def _per_pixel_reference(embeddings, margin):
    """The straightforward per-pixel greedy clustering (incremental running means)."""
    centres, counts = [], []
    labels = np.empty(len(embeddings), dtype=np.int64)
    for index, emb in enumerate(embeddings):
        if centres:
            dist = np.linalg.norm(np.array(centres) - emb, axis=1)
            nearest = int(dist.argmin())
            if dist[nearest] < margin:
                counts[nearest] += 1
                centres[nearest] = centres[nearest] + (emb - centres[nearest]) / counts[nearest]
                labels[index] = nearest
                continue
        centres.append(emb.copy())
        counts.append(1)
        labels[index] = len(centres) - 1
    return labels


def _row_start_only(embeddings, rows, margin):
    """Assign each row against the centres of the previous rows only (no within-row updates)."""
    labels = np.zeros(0, dtype=np.int64)
    sums, counts = [], []
    for row in np.unique(rows):
        row_labels = []
        row_start_centres = [s / c for s, c in zip(sums, counts)]
        for emb in embeddings[rows == row]:
            dist = [np.linalg.norm(centre - emb) for centre in row_start_centres]
            nearest = int(np.argmin(dist)) if dist else -1
            if dist and dist[nearest] < margin:
                row_labels.append(nearest)
            else:
                row_labels.append(len(sums))
                sums.append(np.zeros(2))
                counts.append(0)
        for label, emb in zip(row_labels, embeddings[rows == row]):
            sums[label] = sums[label] + emb
            counts[label] += 1
        labels = np.r_[labels, row_labels]
    return labels


def _random_rows(rng, num_lanes, spacing, sigma, num_rows=60):
    """Raster-ordered lane pixels: 1-3 pixels per lane and row, lanes in random column order."""
    angle = rng.uniform(0.0, 2.0 * np.pi)
    centres = np.arange(num_lanes)[:, None] * spacing * np.array([np.cos(angle), np.sin(angle)])
    first_rows = rng.integers(0, num_rows // 2, num_lanes)
    rows, embeddings = [], []
    for row in range(num_rows):
        for lane in rng.permutation(num_lanes):
            if row >= first_rows[lane]:
                for _ in range(rng.integers(1, 4)):
                    rows.append(row)
                    embeddings.append(centres[lane] + rng.normal(0.0, sigma, 2))
    return np.array(embeddings), np.array(rows)


def test_clustering_matches_per_pixel_order_on_separated_lanes():
    maps, _ = _scene()
    rows, cols = np.nonzero(maps['seg'][0] >= -1.5)
    embeddings = maps['embedding'][:, rows, cols].T
    labels = greedy_row_cluster(embeddings, rows, 6.5)
    np.testing.assert_array_equal(labels, _per_pixel_reference(embeddings, 6.5))
    assert labels.max() + 1 == 5
    rng = np.random.default_rng(1)
    for _ in range(10):
        embeddings, rows = _random_rows(rng, 4, spacing=20.0, sigma=0.5)
        np.testing.assert_array_equal(greedy_row_cluster(embeddings, rows, 6.5),
                                      _per_pixel_reference(embeddings, 6.5))


@pytest.mark.parametrize('spacing, sigma', [(6.5, 1.5), (6.5, 3.0), (4.0, 2.0)])
def test_clustering_matches_per_pixel_order_on_noisy_lanes(spacing, sigma):
    # lanes closer than the margin with heavy noise: within-row updates change decisions (a
    # row-start-only assignment disagrees in most cases), the fixed-point passes recover them
    rng = np.random.default_rng(2)
    naive_disagreements = 0
    for _ in range(10):
        embeddings, rows = _random_rows(rng, 4, spacing, sigma)
        reference = _per_pixel_reference(embeddings, 6.5)
        np.testing.assert_array_equal(greedy_row_cluster(embeddings, rows, 6.5), reference)
        naive = _row_start_only(embeddings, rows, 6.5)
        naive_disagreements += not np.array_equal(naive, reference)
    assert naive_disagreements >= 5


def test_clustering_edge_cases():
    assert greedy_row_cluster(np.zeros((0, 2)), np.zeros(0, dtype=int), 1.0).shape == (0, )
    # one row: 0 starts a cluster, 0.6 joins it (mean 0.3), 1.25 joins (dist 0.95), 2.0 is new
    embeddings = np.array([[0.0, 0.0], [0.6, 0.0], [1.25, 0.0], [2.0, 0.0]])
    assert greedy_row_cluster(embeddings, np.zeros(4, dtype=int), 1.0).tolist() == [0, 0, 0, 1]
    with pytest.raises(ValueError, match='non-decreasing'):
        greedy_row_cluster(embeddings, np.array([0, 1, 0, 1]), 1.0)
    with pytest.raises(ValueError, match='margin'):
        greedy_row_cluster(embeddings, np.zeros(4, dtype=int), 0.0)
