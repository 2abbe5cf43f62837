# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""OpenLaneMetric: prefixes, scenario lists, dedupe, score threshold, format_only, GT read
from a GT directory."""
import json

import numpy as np
import pytest
import torch
from mmengine.structures import InstanceData

from projects.HSDF_Lane.hsdf_lane.evaluation import OpenLaneMetric
from projects.HSDF_Lane.hsdf_lane.evaluation.functional import load_pred_frame
from projects.HSDF_Lane.hsdf_lane.evaluation.metrics import openlane_metric
from projects.HSDF_Lane.hsdf_lane.registry import METRICS
from projects.HSDF_Lane.hsdf_lane.structures import LaneDataSample
from projects.HSDF_Lane.hsdf_lane.structures.camera_frames import ground_to_openlane_lane


def lane(x, y_stop=100.0):
    y = np.arange(3.0, y_stop + 0.5)
    return np.stack([np.full_like(y, x), y, np.zeros_like(y)], axis=1)


def sample(name, gt, pred, pred_labels, scores=None):
    gt_data = InstanceData()
    gt_data.points = [torch.from_numpy(g) for g in gt]
    gt_data.visibility = [torch.ones(len(g)) for g in gt]
    gt_data.labels = torch.tensor([21] * len(gt))
    pred_data = InstanceData()
    pred_data.points = [torch.from_numpy(p) for p in pred]
    pred_data.labels = torch.tensor(pred_labels)
    pred_data.scores = torch.tensor(scores if scores is not None else [1.0] * len(pred))
    data_sample = LaneDataSample(metainfo=dict(file_path=name))
    data_sample.gt_lanes_3d = gt_data
    data_sample.pred_lanes_3d = pred_data
    return data_sample.to_dict()


@pytest.fixture()
def samples():
    # Frame a: one GT, one TP (category 20 for 21 is a hit). Frame b: two GT, one 1.6 m
    # prediction (no match) with a low score and one TP with category 1 (a miss).
    return [
        sample('validation/s/a.jpg', [lane(1.0)], [lane(1.1)], [20]),
        sample('validation/s/b.jpg', [lane(1.0), lane(-3.0)], [lane(2.6), lane(-3.0)], [20, 1],
               scores=[0.2, 0.9])
    ]


def test_metrics_per_set_and_scenario(samples, tmp_path):
    (tmp_path / 'up.txt').write_text('validation/s/b.jpg\n')
    metric = METRICS.build(
        dict(type='OpenLaneMetric', data_root=str(tmp_path), scenario_lists=dict(up_down='up.txt')))
    metric.process({}, samples)
    metric.process({}, samples[1:])  # a padded duplicate from another rank
    metrics = metric.evaluate(3)
    assert metrics['openlane/recall'] == 2 / 3 and metrics['openlane/precision'] == 2 / 3
    assert metrics['openlane/category_accuracy'] == 1 / 2
    assert metrics['openlane/frames'] == 2 and metrics['openlane/up_down/frames'] == 1
    assert metrics['openlane/up_down/recall'] == 1 / 2
    assert metrics['openlane/up_down/category_hits'] == 0
    np.testing.assert_allclose(metrics['openlane/x_error_close'], 0.05, atol=1e-12)


def test_score_threshold_and_bevlanedet_mode(samples):
    metric = OpenLaneMetric(score_threshold=0.5)
    metric.process({}, samples)
    metrics = metric.evaluate(2)
    assert metrics['openlane/pred_count'] == 2 and metrics['openlane/precision'] == 1.0
    variant = OpenLaneMetric(mode='bevlanedet', prefix='hsdf')
    variant.process({}, samples)
    metrics = variant.evaluate(2)
    assert 'hsdf/category_accuracy' not in metrics
    assert metrics['hsdf/recall'] == pytest.approx(2 / 3, abs=1e-6)


def test_format_only_writes_official_prediction_files(samples, tmp_path):
    metric = OpenLaneMetric(format_only=True, outfile_prefix=str(tmp_path / 'preds'))
    metric.process({}, samples)
    assert metric.evaluate(2) == {}
    frame = load_pred_frame(str(tmp_path / 'preds' / 'validation/s/b.json'))
    assert frame.file_path == 'validation/s/b.jpg' and frame.categories == [20, 1]
    np.testing.assert_array_equal(frame.lanes[1], lane(-3.0))


def test_bad_inputs_raise(samples, tmp_path):
    with pytest.raises(ValueError, match='outfile_prefix'):
        OpenLaneMetric(format_only=True)
    with pytest.raises(ValueError, match='scenario list'):
        OpenLaneMetric(data_root=str(tmp_path), scenario_lists=dict(curve='none.txt'))
    broken = dict(samples[0])
    del broken['pred_lanes_3d']
    with pytest.raises(ValueError, match='a.jpg: data sample has no "pred_lanes_3d"'):
        OpenLaneMetric().process({}, [broken])


def test_scenario_lists_resolve_against_the_dataset_root(samples, tmp_path):
    (tmp_path / 'up.txt').write_text('validation/s/b.jpg\n')
    metric = OpenLaneMetric(scenario_lists=dict(up_down='up.txt'))  # no data_root: checked later
    metric.dataset_meta = dict(data_root=str(tmp_path))
    metric.process({}, samples)
    assert metric.evaluate(2)['openlane/up_down/frames'] == 1
    missing = OpenLaneMetric(scenario_lists=dict(curve='none.txt'))
    missing.dataset_meta = dict(data_root=str(tmp_path))
    missing.process({}, samples)
    with pytest.raises(ValueError, match=f'resolved to {tmp_path}/none.txt') as error:
        missing.evaluate(2)
    # the message names the option that turns the lists off, as a --cfg-options override
    assert 'scenario_lists=None (--cfg-options val_evaluator.0.scenario_lists=None' in str(
        error.value)
    unlisted = OpenLaneMetric(scenario_lists=None)  # what the message says to set
    unlisted.dataset_meta = dict(data_root=str(tmp_path))
    unlisted.process({}, samples)
    assert unlisted.evaluate(2)['openlane/frames'] == 2


def test_unevaluated_scenario_frames_warn_once_and_empty_scenarios_are_left_out(
        samples, tmp_path, monkeypatch):
    logged = []
    monkeypatch.setattr(openlane_metric, 'print_log', lambda message, **_: logged.append(message))
    (tmp_path / 'up.txt').write_text('validation/s/b.jpg\nvalidation/s/c.jpg\n')
    (tmp_path / 'night.txt').write_text('validation/s/d.jpg\n')
    metric = OpenLaneMetric(data_root=str(tmp_path),
                            scenario_lists=dict(up_down='up.txt', night='night.txt'))
    for _ in range(2):  # two validations with the same frames
        metric.process({}, samples)
        metrics = metric.evaluate(2)
    assert metrics['openlane/up_down/frames'] == 1
    assert not any(key.startswith('openlane/night/') for key in metrics)
    warnings = [message for message in logged if 'not evaluated' in message]
    assert len(warnings) == 1 and 'up_down 1/2, night 1/1' in warnings[0]


def test_gt_dir_frames_keep_fractional_visibility(samples, tmp_path):
    extrinsic = np.eye(4)
    extrinsic[2, 3] = 1.5
    gt_lane = ground_to_openlane_lane(lane(1.0), extrinsic)
    gt = dict(file_path='validation/s/a.jpg', intrinsic=np.eye(3).tolist(),
              extrinsic=extrinsic.tolist(),
              lane_lines=[dict(xyz=gt_lane.tolist(), category=21,
                               visibility=[0.5] * gt_lane.shape[1])])  # > 0: kept
    (tmp_path / 'validation' / 's').mkdir(parents=True)
    (tmp_path / 'validation' / 's' / 'a.json').write_text(json.dumps(gt))
    metric = OpenLaneMetric(gt_dir=str(tmp_path))
    metric.process({}, samples[:1])
    assert metric.evaluate(1)['openlane/recall'] == 1.0
