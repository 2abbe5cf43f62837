# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The chunked greedy clustering returns exactly the labels of the previous row-by-row
implementation (kept below as the reference), so ``LanePostProcessor``'s outputs are unchanged
bit for bit, on random and on structured maps."""
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.models.task_modules import LanePostProcessor, greedy_row_cluster
from projects.HSDF_Lane.hsdf_lane.models.task_modules import lane_post_processor as module
from projects.HSDF_Lane.hsdf_lane.structures import BEVGrid

BEV_GRID = dict(forward_range=(3.0, 103.0), lateral_range=(-12.0, 12.0), resolution=0.5)


def _reference_cluster(embeddings, rows, margin):
    """The previous implementation: one fixed-point iteration per BEV row."""
    embeddings = np.asarray(embeddings, dtype=np.float64)
    labels = np.full(embeddings.shape[0], -1, dtype=np.int64)
    if embeddings.shape[0] == 0:
        return labels
    sums = np.zeros_like(embeddings)
    counts = np.zeros(embeddings.shape[0])
    num_clusters = 0
    starts = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
    ends = np.r_[starts[1:], embeddings.shape[0]]
    for start, end in zip(starts, ends):
        row_emb = embeddings[start:end]
        base_sums, base_counts = sums[:num_clusters], counts[:num_clusters]
        row_labels = _reference_row(row_emb, None, base_sums, base_counts, margin)
        for _ in range(end - start):
            updated = _reference_row(row_emb, row_labels, base_sums, base_counts, margin)
            if np.array_equal(updated, row_labels):
                break
            row_labels = updated
        np.add.at(sums, row_labels, row_emb)
        np.add.at(counts, row_labels, 1.0)
        num_clusters = max(num_clusters, int(row_labels.max()) + 1)
        labels[start:end] = row_labels
    return labels


def _reference_row(row_emb, candidate, base_sums, base_counts, margin):
    size, num_old = row_emb.shape[0], base_counts.shape[0]
    sums = np.zeros((size, num_old + size, row_emb.shape[1]))
    counts = np.zeros((size, num_old + size))
    sums[:, :num_old] = base_sums
    counts[:, :num_old] = base_counts
    created_before = np.zeros(size, dtype=np.int64)
    if candidate is not None:
        onehot = np.zeros((size, num_old + size))
        onehot[np.arange(size), candidate] = 1.0
        counts[1:] += np.cumsum(onehot, axis=0)[:-1]
        sums[1:] += np.cumsum(onehot[:, :, None] * row_emb[:, None, :], axis=0)[:-1]
        first_seen = np.zeros(size, dtype=bool)
        first_seen[np.unique(candidate, return_index=True)[1]] = True
        created_before[1:] = np.cumsum(first_seen & (candidate >= num_old))[:-1]
    exists = counts > 0
    centres = sums / np.maximum(counts, 1.0)[:, :, None]
    dist = np.where(exists, np.linalg.norm(row_emb[:, None, :] - centres, axis=2), np.inf)
    nearest = dist.argmin(axis=1)
    joined = dist[np.arange(size), nearest] < margin
    if candidate is None:
        created_before[1:] = np.cumsum(~joined)[:-1]
    return np.where(joined, nearest, num_old + created_before)


def _dense_pixels(rng, num_rows, num_cols, fraction, scale, dims):
    rows, _ = np.nonzero(rng.random((num_rows, num_cols)) < fraction)
    return rng.normal(0.0, scale, (rows.size, dims)), rows


def _lane_pixels(rng, num_rows, num_lanes, sigma, noise_per_row, spacing=10.0, dims=2):
    """1-2 pixels per lane and row in random order, lanes starting at random rows, outliers."""
    centres = rng.normal(0.0, spacing, (num_lanes, dims))
    first_rows = rng.integers(0, num_rows // 2, num_lanes)
    rows, embeddings = [], []
    for row in range(num_rows):
        pixels = [centres[lane] + rng.normal(0.0, sigma, dims)
                  for lane in range(num_lanes) if row >= first_rows[lane]
                  for _ in range(rng.integers(1, 3))]
        pixels += list(rng.normal(0.0, 3 * spacing, (rng.poisson(noise_per_row), dims)))
        order = rng.permutation(len(pixels))
        embeddings += [pixels[i] for i in order]
        rows += [row] * len(pixels)
    return np.array(embeddings).reshape(-1, dims), np.array(rows, dtype=np.int64)


@pytest.mark.parametrize('fraction, scale, dims, margin', [
    (0.95, 1.0, 2, 6.5),   # a random-weight model: nearly every cell, one cluster
    (0.5, 3.0, 2, 6.5),    # many decisions near the margin
    (0.9, 10.0, 2, 6.5),   # dozens of clusters
    (0.3, 1.0, 4, 1.0),    # 4-D embeddings, small margin
    (1.0, 0.2, 2, 0.5),    # every cell, single-pixel and full rows alike
])
def test_random_maps_match_reference(fraction, scale, dims, margin):
    rng = np.random.default_rng(3)
    for num_rows, num_cols in ((200, 48), (4, 150), (60, 1)):
        embeddings, rows = _dense_pixels(rng, num_rows, num_cols, fraction, scale, dims)
        np.testing.assert_array_equal(greedy_row_cluster(embeddings, rows, margin),
                                      _reference_cluster(embeddings, rows, margin))


@pytest.mark.parametrize('sigma, noise_per_row, spacing', [(0.5, 0.0, 20.0), (1.0, 0.2, 10.0),
                                                           (2.5, 1.5, 10.0), (2.0, 0.5, 6.5)])
def test_lane_maps_match_reference(sigma, noise_per_row, spacing):
    rng = np.random.default_rng(4)
    for _ in range(4):
        embeddings, rows = _lane_pixels(rng, 200, 6, sigma, noise_per_row, spacing)
        labels = greedy_row_cluster(embeddings, rows, 6.5)
        np.testing.assert_array_equal(labels, _reference_cluster(embeddings, rows, 6.5))
        assert labels.max() >= 2  # several clusters (lanes closer than the margin merge)


def test_post_processor_outputs_unchanged(monkeypatch):
    """Whole ``LanePostProcessor`` outputs, far and near first, new vs reference clustering."""
    grid = BEVGrid.from_cfg(BEV_GRID)
    rng = np.random.default_rng(5)
    instance = np.zeros(grid.shape, dtype=np.int64)
    for lane, column in enumerate((8, 19, 30, 41), start=1):
        wobble = np.round(2 * np.sin(np.arange(grid.num_rows) / (9.0 + lane))).astype(int)
        instance[np.arange(20 * lane, grid.num_rows), (column + wobble)[20 * lane:]] = lane
    angle = 2 * np.pi * instance / 4
    maps = []
    for scale in (1.0, 3.0):
        seg = np.where(instance > 0, 3.0, -4.0) + rng.normal(0, scale, grid.shape)
        embedding = np.where(instance > 0, 10 * np.stack([np.cos(angle), np.sin(angle)]),
                             0.0) + rng.normal(0, scale, (2, ) + grid.shape)
        maps.append(dict(seg=seg[None], embedding=embedding,
                         offset=rng.normal(size=(1, ) + grid.shape),
                         height=rng.normal(size=(1, ) + grid.shape)))
    processors = [LanePostProcessor(BEV_GRID, cluster_order=order)
                  for order in ('far_first', 'near_first')]
    new = [p.process_single(**m) for p in processors for m in maps]
    monkeypatch.setattr(module, 'greedy_row_cluster', _reference_cluster)
    old = [p.process_single(**m) for p in processors for m in maps]
    for a, b in zip(new, old):
        assert len(a.points) == len(b.points) >= 4
        for points_a, points_b in zip(a.points, b.points):
            np.testing.assert_array_equal(points_a, points_b)
        np.testing.assert_array_equal(a.scores, b.scores)
        np.testing.assert_array_equal(a.labels, b.labels)
