# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""ApolloLaneMetric end to end on two hand-made frames."""
import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.evaluation import ApolloLaneMetric
from projects.HSDF_Lane.hsdf_lane.registry import METRICS


def lane(x):
    y = np.arange(3.0, 100.5)
    return np.stack([np.full_like(y, x), y, np.zeros_like(y)], axis=1)


def sample(name, gt, pred, scores):
    return dict(file_path=name,
                gt_lanes_3d=dict(points=gt, visibility=[np.ones(len(g)) for g in gt]),
                pred_lanes_3d=dict(points=pred, scores=np.array(scores)))


def test_ap_and_best_threshold():
    assert METRICS.get('ApolloLaneMetric') is ApolloLaneMetric
    metric = METRICS.build(dict(type='ApolloLaneMetric'))
    # A false positive with score 0.37 is dropped from threshold 0.40 on: best F there.
    metric.process({}, [
        sample('00/1.jpg', [lane(1.0)], [lane(1.0), lane(-5.0)], [0.9, 0.37]),
        sample('00/2.jpg', [lane(2.0)], [lane(2.1)], [0.8])
    ])
    metrics = metric.evaluate(2)
    assert metrics['apollo/prob_threshold'] == pytest.approx(0.4)
    assert metrics['apollo/F1'] == pytest.approx(1.0, abs=1e-5)
    assert (metrics['apollo/gt_count'], metrics['apollo/pred_count']) == (2, 2)
    assert metrics['apollo/x_error_close'] == pytest.approx(0.05)
    # Points: (R~1, P=2/3) for t <= 0.35, (1, 1) up to 0.75/0.8, (0.5, 1) up to 0.9, (0, 0)
    # at 0.95, plus (1, 0) and (0, 1). Sorted by R (stable), P(R) is 1 up to R = 0.5, then
    # runs linearly to 2/3 at R = 1: (10 + 9 - (0.1 + ... + 0.9) / 3) / 19 = 17.5 / 19.
    assert metrics['apollo/AP'] == pytest.approx(17.5 / 19, abs=1e-5)


def test_a_padded_duplicate_is_counted_once():
    metric = ApolloLaneMetric(thresholds=[0.5])
    frames = [sample('00/1.jpg', [lane(1.0)], [lane(1.0), lane(-5.0)], [0.9, 0.7]),
              sample('00/2.jpg', [lane(2.0)], [lane(2.1)], [0.8])]
    metric.process({}, frames)
    metric.process({}, frames[1:])  # a padded duplicate
    metrics = metric.evaluate(3)
    assert (metrics['apollo/gt_count'], metrics['apollo/pred_count']) == (2, 3)
