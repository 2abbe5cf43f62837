# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""``resample_lanes_in_y`` must equal SciPy's ``interp1d`` (linear, extrapolate) bit for bit."""
import numpy as np
from scipy.interpolate import interp1d

from projects.HSDF_Lane.hsdf_lane_core.evaluation import lane_resampling, resample_lanes_in_y

Y_SAMPLES = np.linspace(3, 103, 100, endpoint=False)


def scipy_resample(lane):
    with np.errstate(divide='ignore', invalid='ignore'):
        return (interp1d(lane[:, 1], lane[:, 0], fill_value='extrapolate')(Y_SAMPLES),
                interp1d(lane[:, 1], lane[:, 2], fill_value='extrapolate')(Y_SAMPLES))


def test_bitwise_equal_to_interp1d_on_unsorted_lanes_with_knots_and_duplicates():
    rng = np.random.default_rng(7)
    for trial in range(60):
        lanes = []
        for _ in range(int(rng.integers(1, 5))):
            count = int(rng.integers(2, 30))
            y = rng.uniform(-5, 140, count)
            if trial % 2:
                y = np.round(y)  # knots exactly on samples, interior duplicates
            lanes.append(np.stack([rng.normal(0, 4, count), y, rng.normal(0, 1, count)], 1))
        x, z, y_min, y_max = resample_lanes_in_y(lanes, Y_SAMPLES)
        for idx, lane in enumerate(lanes):
            ref_x, ref_z = scipy_resample(lane)
            assert np.array_equal(x[idx], ref_x, equal_nan=True)
            assert np.array_equal(z[idx], ref_z, equal_nan=True)
            assert (y_min[idx], y_max[idx]) == (lane[:, 1].min(), lane[:, 1].max())


def test_extrapolates_linearly_and_flags_duplicate_end_points():
    lane = np.array([[0.0, 10.0, 0.0], [1.0, 20.0, 2.0]])
    x, z, _, _ = resample_lanes_in_y([lane], np.array([0.0, 15.0, 30.0]))
    np.testing.assert_allclose(x[0], [-1.0, 0.5, 2.0])
    np.testing.assert_allclose(z[0], [-2.0, 1.0, 4.0])
    duplicate_end = np.array([[0.0, 10.0, 0.0], [1.0, 20.0, 0.0], [2.0, 20.0, 0.0]])
    with np.errstate(divide='ignore', invalid='ignore'):
        x, _, _, _ = resample_lanes_in_y([duplicate_end], np.array([15.0, 25.0]))
    assert np.isfinite(x[0, 0]) and not np.isfinite(x[0, 1])
    assert resample_lanes_in_y([], Y_SAMPLES)[0].shape == (0, 100)


def test_sample_counts_equal_searchsorted_at_the_float_edges():
    rng = np.random.default_rng(3)
    values = np.concatenate([
        rng.uniform(-300, 400, 20000), Y_SAMPLES,
        np.nextafter(Y_SAMPLES, -np.inf),
        np.nextafter(Y_SAMPLES, np.inf),
        [0.0, -0.0, 1e-300, 1.5, 2**53 + 2.0, 1e300, -np.inf, np.inf]
    ])
    for samples in (Y_SAMPLES, Y_SAMPLES + 0.5):  # the integer shortcut and the general path
        np.testing.assert_array_equal(lane_resampling._samples_at_or_below(values, samples),
                                      np.searchsorted(samples, values, side='right'))
