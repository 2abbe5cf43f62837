# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Parity with the official OpenLane kit on the synthetic fixture in ``tests/data``.

``tests/data/openlane_eval`` holds 300 synthetic GT/prediction frames (edge cases and
tie-sensitive assignments included) and the outputs of the unmodified official kit for them:
per frame (``official_per_frame.json``) and per list (``official_results.json``). The
functional core, the CLI and ``OpenLaneMetric`` must reproduce every count exactly and every
error within 1e-9.
"""
import json
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane.evaluation import OpenLaneMetric
from projects.HSDF_Lane.hsdf_lane_core.evaluation import (evaluate_frame_batch,
                                                          evaluate_frame_files, json_path,
                                                          load_gt_frame, load_pred_frame,
                                                          read_frame_list, read_gt_groups,
                                                          read_pred_groups)

REPO_ROOT = Path(__file__).resolve().parents[3]
FIXTURE_DIR = REPO_ROOT / 'tests' / 'data' / 'openlane_eval'
COUNT_KEYS = ('recall_tp', 'precision_tp', 'category_hits', 'gt_count', 'pred_count', 'match_count')
RATE_KEYS = ('F1', 'recall', 'precision', 'category_accuracy', 'x_error_close', 'x_error_far',
             'z_error_close', 'z_error_far')
FRAME_ERROR_KEYS = ('x_error_close', 'x_error_far', 'z_error_close', 'z_error_far')
FRAME_COUNT_KEYS = dict(recall_tp='r_lane',
                        precision_tp='p_lane',
                        category_hits='c_lane',
                        gt_count='cnt_gt',
                        pred_count='cnt_pred',
                        match_count='match_num')


@pytest.fixture(scope='module')
def fixture_root(tmp_path_factory):
    archive = FIXTURE_DIR / 'openlane_eval_public.tar.gz'
    target = tmp_path_factory.mktemp('openlane_eval')
    with tarfile.open(archive) as tar:
        tar.extractall(target, **({'filter': 'data'} if hasattr(tarfile, 'data_filter') else {}))
    return target / 'openlane_eval_public'


@pytest.fixture(scope='module')
def official():
    with open(FIXTURE_DIR / 'official_results.json') as handle:
        results = json.load(handle)['lists']
    with open(FIXTURE_DIR / 'official_per_frame.json') as handle:
        frames = json.load(handle)['frames']
    return results, frames


def assert_list_parity(ours: dict, reference: dict, label: str) -> None:
    for key in COUNT_KEYS:
        assert ours[key] == reference[key], f'{label}: {key} {ours[key]} != {reference[key]}'
    assert ours['frames'] == reference['frames'], label
    for key in RATE_KEYS:
        assert abs(ours[key] - reference[key]) <= 1e-9, f'{label}: {key}'


def assert_frame_parity(result, frame: dict, label: str) -> None:
    for ours, theirs in FRAME_COUNT_KEYS.items():
        assert getattr(result, ours) == frame[theirs], f'{label}: {ours}'
    for key in FRAME_ERROR_KEYS:
        np.testing.assert_allclose(getattr(result, key),
                                   frame[key],
                                   rtol=0,
                                   atol=1e-9,
                                   err_msg=f'{label}: {key}')


def test_every_frame_matches_the_kit(fixture_root, official):
    _, frames = official
    assert len(frames) == 300
    assert sum(frame['tie_sensitive'] for frame in frames) >= 10
    for frame in frames:
        rel = frame['file_path']
        result = evaluate_frame_files(json_path(fixture_root / 'gt', rel),
                                      json_path(fixture_root / 'pred', rel))
        assert_frame_parity(result, frame, rel)


@pytest.mark.parametrize('batch_size', [300, 37])
def test_batches_of_frames_match_the_kit(fixture_root, official, batch_size):
    _, frames = official
    inputs = [(read_gt_groups(json_path(fixture_root / 'gt', frame['file_path'])),
               read_pred_groups(json_path(fixture_root / 'pred', frame['file_path'])))
              for frame in frames]
    for start in range(0, len(frames), batch_size):
        batch = evaluate_frame_batch(inputs[start:start + batch_size])
        for result, frame in zip(batch.frame_results(), frames[start:start + batch_size]):
            assert_frame_parity(result, frame, frame['file_path'])


@pytest.mark.parametrize('list_name,workers', [('test_list', 0), ('test_list', 1), ('test_list', 2),
                                               ('curve', 0), ('up_down', 2)])
def test_cli_matches_the_kit(fixture_root, official, tmp_path, list_name, workers):
    results, _ = official
    reference = results[list_name]
    out = tmp_path / 'metrics.json'
    command = [
        sys.executable,
        str(REPO_ROOT / 'tools' / 'eval_openlane.py'), '--gt-dir',
        str(fixture_root / 'gt'), '--pred-dir',
        str(fixture_root / 'pred'), '--test-list',
        str(fixture_root / reference['list_file']), '--workers',
        str(workers), '--chunk-size', '16', '--no-progress', '--out',
        str(out)
    ]
    completed = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert completed.returncode == 0, completed.stderr
    assert 'F1' in completed.stdout and 'match_count' in completed.stdout
    metrics = json.loads(out.read_text())
    assert_list_parity(metrics, reference, f'CLI {list_name}')


@pytest.mark.parametrize('gt_source', ['gt_dir', 'samples'])
def test_metric_matches_the_kit_on_every_list(fixture_root, official, gt_source):
    results, _ = official
    metric = OpenLaneMetric(data_root=str(fixture_root),
                            scenario_lists=dict(curve='curve.txt', up_down='up_down.txt'),
                            gt_dir='gt' if gt_source == 'gt_dir' else None)
    samples = []
    for rel in read_frame_list(str(fixture_root / 'test_list.txt')):
        pred = load_pred_frame(json_path(fixture_root / 'pred', rel))
        sample = dict(file_path=rel,
                      pred_lanes_3d=dict(points=pred.lanes, labels=np.array(pred.categories)))
        if gt_source == 'samples':
            gt = load_gt_frame(json_path(fixture_root / 'gt', rel))
            sample['gt_lanes_3d'] = dict(points=gt.lanes,
                                         visibility=gt.visibility,
                                         labels=np.array(gt.categories))
        samples.append(sample)
    # Two ranks' worth of overlapping batches: repeated frames must not count twice.
    metric.process({}, samples[:170])
    metric.process({}, samples[150:])
    metrics = metric.evaluate(len(metric.results))
    for name, reference in results.items():
        prefix = 'openlane/' if name == 'test_list' else f'openlane/{name}/'
        ours = {
            key[len(prefix):]: value
            for key, value in metrics.items()
            if key.startswith(prefix) and '/' not in key[len(prefix):]
        }
        assert_list_parity(ours, reference, f'metric {name}')
