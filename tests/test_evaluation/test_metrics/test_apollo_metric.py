# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""ApolloLaneMetric end to end on two hand-made frames, and its ``format_only`` file scored by
``tools/eval_apollo.py`` on the Apollo-Sim evaluation fixture."""
import json
import os.path as osp
import subprocess
import sys

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.datasets import ApolloLaneDataset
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


REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__)))))
FIXTURE = osp.join(REPO_ROOT, 'tests', 'data', 'apollo_eval')


def _fixture_samples():
    """The fixture's frames as a test run hands them to the metric: GT from the dataset (its
    split file is the fixture's test.json), predictions from the fixture's pred.json."""
    dataset = ApolloLaneDataset(data_root=FIXTURE, split_file=osp.join(FIXTURE, 'test.json'),
                                subset='test', check_files=False, with_height_map=False)
    with open(osp.join(FIXTURE, 'pred.json')) as handle:
        preds = {line['raw_file']: line for line in map(json.loads, handle)}
    samples = []
    for index in range(len(dataset)):
        info = dataset.get_data_info(index)
        pred = preds[info['file_path']]
        samples.append(
            dict(file_path=info['file_path'],
                 gt_lanes_3d=dict(points=info['lanes_3d'], visibility=info['lane_visibility']),
                 pred_lanes_3d=dict(points=[np.array(lane) for lane in pred['laneLines']],
                                    scores=np.array(pred['laneLines_prob']))))
    return samples


def test_format_only_file_gives_the_metric_numbers_with_eval_apollo(tmp_path):
    samples = _fixture_samples()
    assert len(samples) == 200
    scored = ApolloLaneMetric()
    scored.process({}, samples)
    metrics = scored.evaluate(len(samples))
    writer = ApolloLaneMetric(format_only=True, outfile_prefix=str(tmp_path / 'pred'))
    writer.process({}, [dict(sample, gt_lanes_3d=None) for sample in samples])  # no GT needed
    assert writer.evaluate(len(samples)) == {}
    pred_file = tmp_path / 'pred' / 'apollo_pred.json'
    assert sum(1 for _ in open(pred_file)) == 200
    done = subprocess.run([
        sys.executable, 'tools/eval_apollo.py', '--gt-file', osp.join(FIXTURE, 'test.json'),
        '--pred-file', str(pred_file), '--out', str(tmp_path / 'eval.json')
    ], cwd=REPO_ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    with open(tmp_path / 'eval.json') as handle:
        cli = json.load(handle)
    with open(osp.join(FIXTURE, 'official_results.json')) as handle:
        official = json.load(handle)
    assert metrics['apollo/AP'] == pytest.approx(official['laneline_AP'], abs=1e-6)
    assert metrics['apollo/prob_threshold'] == pytest.approx(official['max_F_prob_th'])
    for key in ('AP', 'F1', 'recall', 'precision', 'prob_threshold', 'x_error_close',
                'x_error_far', 'z_error_close', 'z_error_far', 'gt_count', 'pred_count',
                'match_count'):
        # the dataset keeps lanes in float32, the CLI reads the GT file in float64
        assert cli[key] == pytest.approx(metrics[f'apollo/{key}'], rel=1e-6, abs=1e-9), key
        if key in official:
            assert cli[key] == pytest.approx(official[key], abs=1e-6), key


def test_format_only_needs_an_output_folder():
    with pytest.raises(ValueError, match='format_only=True needs outfile_prefix'):
        ApolloLaneMetric(format_only=True)
