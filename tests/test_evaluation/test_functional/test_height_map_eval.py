# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Pooled height-map errors by hand."""
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane_core.evaluation import (height_map_error_sums,
                                                                summarize_height_map_sums)


def test_pooled_errors_over_valid_cells():
    gt = np.zeros((1, 2, 3))
    mask = np.array([[[1, 1, 1], [1, 1, 0]]], dtype=float)
    pred = np.array([[[0.01, -0.07, 0.15], [0.3, 0.0, 9.0]]])
    left = np.array([[True, False, False], [True, False, False]])
    sums = height_map_error_sums(pred, gt, mask, dict(left=left))
    metrics = summarize_height_map_sums(sums['all'])
    # Valid errors 0.01, 0.07, 0.15, 0.3, 0 (the 9.0 cell is masked out).
    assert metrics['cells'] == 5
    assert metrics['MAE'] == pytest.approx(0.53 / 5)
    assert metrics['RMSE'] == pytest.approx(np.sqrt((1e-4 + 0.0049 + 0.0225 + 0.09) / 5))
    assert (metrics['acc_0.05'], metrics['acc_0.1'], metrics['acc_0.2']) == (0.4, 0.6, 0.8)
    assert summarize_height_map_sums(sums['left'])['MAE'] == pytest.approx(0.31 / 2)


def test_no_valid_cell_gives_zeros_and_shapes_are_checked():
    sums = height_map_error_sums(np.ones((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)))
    assert summarize_height_map_sums(sums['all']) == {
        'MAE': 0.0,
        'RMSE': 0.0,
        'acc_0.05': 0.0,
        'acc_0.1': 0.0,
        'acc_0.2': 0.0,
        'cells': 0
    }
    with pytest.raises(ValueError, match='share one shape'):
        height_map_error_sums(np.ones((2, 2)), np.zeros((2, 3)), np.zeros((2, 3)))
