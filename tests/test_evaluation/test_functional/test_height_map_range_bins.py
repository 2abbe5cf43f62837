# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Forward-range bins of the height-map core: bin membership, moment sums and the line
pred ~ slope * gt + intercept, by hand."""
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane_core.evaluation.height_map_eval import (
    HEIGHT_MOMENT_FIELDS, check_range_bins, height_map_moment_sums, range_bin_regions,
    summarize_height_map_moments)

# A 5 x 2 grid, rows centred 4.5, 3.5, 2.5, 1.5, 0.5 m ahead (row 0 farthest).
CENTERS = np.array([4.5, 3.5, 2.5, 1.5, 0.5])


def test_bins_are_half_open_and_the_last_is_closed():
    regions = range_bin_regions(CENTERS, 2, (0.5, 2.5, 3.5))
    assert list(regions) == ['range_0.5-2.5', 'range_2.5-3.5']
    # [0.5, 2.5) takes the centres 0.5 and 1.5, not 2.5; [2.5, 3.5] takes 2.5 and 3.5; 4.5 is
    # in no bin.
    assert regions['range_0.5-2.5'][:, 0].tolist() == [False, False, False, True, True]
    assert regions['range_2.5-3.5'][:, 1].tolist() == [False, True, True, False, False]
    assert regions['range_0.5-2.5'].shape == (5, 2)
    assert list(range_bin_regions(CENTERS, 2, [0, 3, 5])) == ['range_0-3', 'range_3-5']


@pytest.mark.parametrize('bins,message', [
    ((3.0, ), 'at least two edges'),
    ((3, 2, 4), 'strictly increasing'),
    ((1, 1, 4), 'strictly increasing'),
    ((1, float('inf')), 'finite'),
    (('a', 2), 'sequence of numbers'),
])
def test_bad_bins_are_refused(bins, message):
    with pytest.raises(ValueError, match=message):
        check_range_bins(bins)


def test_a_bin_without_a_row_centre_is_refused():
    with pytest.raises(ValueError, match=r'range bin \[4.6, 9\] holds no row centre'):
        range_bin_regions(CENTERS, 2, (0, 4.6, 9))


def test_moments_and_line_by_hand():
    regions = range_bin_regions(CENTERS, 2, (0.5, 2.5, 3.5))
    gt = np.array([[5.0, 5.0], [2.0, 3.0], [0.0, 1.0], [1.0, 2.0], [-1.0, 0.0]])
    pred = np.array([[9.0, 0.0], [1.5, 2.0], [0.5, 1.0], [1.0, 1.0], [0.0, 0.0]])
    mask = np.ones((5, 2))
    mask[0, 0] = 0  # outside every bin anyway
    sums = height_map_moment_sums(pred[None], gt[None], mask[None], regions)
    near = sums['range_0.5-2.5']  # gt -1, 0, 1, 2 -> pred 0, 0, 1, 1
    assert near.tolist() == [4, 2, 2, 6, 2, 3, 2, 2, 4]
    assert len(HEIGHT_MOMENT_FIELDS) == near.size
    metrics = summarize_height_map_moments(near)
    # mean g = mean p = 0.5; var g = 6/4 - 0.25 = 1.25; var p = 0.25; cov = 3/4 - 0.25 = 0.5
    assert metrics['cells'] == 4
    assert metrics['slope'] == pytest.approx(0.4)
    assert metrics['intercept'] == pytest.approx(0.5 - 0.4 * 0.5)
    assert metrics['corr'] == pytest.approx(0.5 / np.sqrt(1.25 * 0.25))
    assert metrics['bias'] == pytest.approx(0.0)
    assert metrics['flat_MAE'] == pytest.approx(1.0)  # (1 + 0 + 1 + 2) / 4
    assert metrics['MAE'] == pytest.approx(0.5)  # errors 1, 0, 0, -1
    assert metrics['RMSE'] == pytest.approx(np.sqrt(0.5))
    # gt 0, 1, 2, 3 -> pred 0.5, 1, 1.5, 2 = 0.5 gt + 0.5 exactly: heights shrunk toward flat
    far = summarize_height_map_moments(sums['range_2.5-3.5'])
    assert (far['slope'], far['intercept'], far['corr']) == pytest.approx((0.5, 0.5, 1.0))
    assert far['bias'] == pytest.approx(-0.25)  # errors 0.5, 0, -0.5, -1
    assert far['MAE'] == pytest.approx(0.5)
    assert far['RMSE'] == pytest.approx(np.sqrt((0.25 + 0.25 + 1.0) / 4))
    assert far['flat_MAE'] == pytest.approx(1.5)


def test_constant_gt_and_empty_bins_give_nan_lines():
    regions = range_bin_regions(CENTERS, 2, (0, 2, 5))
    gt = np.full((5, 2), 0.3)
    pred = np.arange(10.0).reshape(5, 2) / 10
    mask = np.ones((5, 2))
    mask[3:] = 0  # no valid cell in [0, 2)
    sums = height_map_moment_sums(pred, gt, mask, regions)
    empty = summarize_height_map_moments(sums['range_0-2'])
    assert empty['cells'] == 0 and empty['MAE'] == 0.0 and empty['bias'] == 0.0
    assert np.isnan([empty['slope'], empty['intercept'], empty['corr']]).all()
    flat = summarize_height_map_moments(sums['range_2-5'])  # gt 0.3 (rounded sums too)
    assert flat['cells'] == 6 and flat['flat_MAE'] == pytest.approx(0.3)
    assert flat['bias'] == pytest.approx(np.mean(np.arange(6) / 10) - 0.3)
    assert np.isnan([flat['slope'], flat['intercept'], flat['corr']]).all()
    # constant predictions on varying GT: a slope of 0, no correlation
    sums = height_map_moment_sums(np.zeros((5, 2)), pred, np.ones((5, 2)), regions)
    line = summarize_height_map_moments(sums['range_2-5'])
    assert line['slope'] == 0.0 and line['intercept'] == 0.0 and np.isnan(line['corr'])


def test_sums_of_frames_pool_like_the_concatenated_cells():
    rng = np.random.default_rng(3)
    regions = range_bin_regions(CENTERS, 2, (0, 2, 5))
    frames = [(rng.normal(size=(5, 2)), rng.normal(size=(5, 2)), rng.random((5, 2)))
              for _ in range(3)]
    total = sum(height_map_moment_sums(p, g, m, regions)['range_2-5'] for p, g, m in frames)
    inside = regions['range_2-5']
    g = np.concatenate([g[(m > 0.5) & inside] for _, g, m in frames])
    p = np.concatenate([p[(m > 0.5) & inside] for p, _, m in frames])
    metrics = summarize_height_map_moments(total)
    slope, intercept = np.polyfit(g, p, 1)
    assert metrics['cells'] == g.size > 2
    assert (metrics['slope'], metrics['intercept']) == pytest.approx((slope, intercept))
    assert metrics['corr'] == pytest.approx(np.corrcoef(g, p)[0, 1])
    assert metrics['MAE'] == pytest.approx(np.abs(p - g).mean())
    assert metrics['flat_MAE'] == pytest.approx(np.abs(g).mean())


def test_bad_inputs_are_named():
    regions = range_bin_regions(CENTERS, 2, (0, 5))
    with pytest.raises(ValueError, match='share one shape'):
        height_map_moment_sums(np.zeros((5, 2)), np.zeros((5, 3)), np.ones((5, 2)), regions)
    with pytest.raises(ValueError, match="region 'r' has shape"):
        height_map_moment_sums(np.zeros((5, 2)), np.zeros((5, 2)), np.ones((5, 2)),
                               dict(r=np.ones((4, 2), dtype=bool)))
    with pytest.raises(ValueError, match='NaN/inf'):
        height_map_moment_sums(np.full((5, 2), np.nan), np.zeros((5, 2)), np.ones((5, 2)),
                               regions)
    with pytest.raises(ValueError, match=r'shape \(9,\)'):
        summarize_height_map_moments(np.zeros(3))
