# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Apollo-Sim files: parity with the official Gen-LaneNet evaluator, CLI, bad input.

``tests/data/apollo_eval`` holds 200 synthetic frames in Gen-LaneNet's JSONL format and the
numbers the unmodified official evaluator gives for them (``official_results.json``, see the
README there); every one must be reproduced within 1e-6.
"""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from projects.HSDF_Lane.hsdf_lane_core.evaluation.apollo_files import (ApolloGTLine,
                                                                       evaluate_apollo_files,
                                                                       read_apollo_jsonl)
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_protocol import LaneInputError

REPO_ROOT = Path(__file__).resolve().parents[3]
FIXTURE_DIR = REPO_ROOT / 'tests' / 'data' / 'apollo_eval'
SCALAR_KEYS = dict(AP='laneline_AP', prob_threshold='max_F_prob_th', F1='F1', recall='recall',
                   precision='precision', x_error_close='x_error_close',
                   x_error_far='x_error_far', z_error_close='z_error_close',
                   z_error_far='z_error_far')


@pytest.fixture(scope='module')
def official():
    return json.loads((FIXTURE_DIR / 'official_results.json').read_text())


def assert_matches_official(metrics, official):
    for ours, theirs in SCALAR_KEYS.items():
        assert abs(metrics[ours] - official[theirs]) <= 1e-6, ours
    for ours, theirs in (('recall', 'laneline_R'), ('precision', 'laneline_P')):
        assert len(metrics['curve'][ours]) == len(official['curve'][theirs]) == 19
        for threshold, (a, b) in enumerate(zip(metrics['curve'][ours], official['curve'][theirs])):
            assert abs(a - b) <= 1e-6, (ours, threshold)
    assert metrics['frames'] == 200


@pytest.mark.parametrize('workers', [0, 2])  # 0: in this process
def test_reproduces_the_official_evaluator(official, workers):
    metrics = evaluate_apollo_files(str(FIXTURE_DIR / 'test.json'),
                                    str(FIXTURE_DIR / 'pred.json'),
                                    workers=workers)
    assert_matches_official(metrics, official)
    # The fixture's edge cases make the AP differ from the F1 at the best threshold.
    assert 0.5 < metrics['F1'] < metrics['AP'] < 1.0


def test_cli_writes_every_figure(official, tmp_path):
    out = tmp_path / 'apollo.json'
    command = [sys.executable, str(REPO_ROOT / 'tools' / 'eval_apollo.py'), '--gt-file',
               str(FIXTURE_DIR / 'test.json'), '--pred-file', str(FIXTURE_DIR / 'pred.json'),
               '--workers', '2', '--out', str(out)]
    done = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    assert 'AP' in done.stdout and 'prob_threshold' in done.stdout
    metrics = json.loads(out.read_text())
    assert_matches_official(metrics, official)
    assert set(metrics['curve']) == {'prob_threshold', 'recall', 'precision', 'F1'}
    for key in ('recall_tp', 'precision_tp', 'gt_count', 'pred_count', 'match_count'):
        assert isinstance(metrics[key], int)


def _write_lines(path, lines):
    path.write_text(''.join(json.dumps(line) + '\n' for line in lines))


def _gt(name, lanes=1):
    lane = [[0.5, y, 0.0] for y in range(0, 60, 5)]
    return dict(raw_file=name, cam_height=1.5, cam_pitch=0.05, laneLines=[lane] * lanes,
                laneLines_visibility=[[1.0] * len(lane)] * lanes, centerLines=[],
                centerLines_visibility=[])


def _pred(name, lanes=1):
    lane = [[0.6, y, 0.0] for y in range(0, 60, 5)]
    return dict(raw_file=name, laneLines=[lane] * lanes, laneLines_prob=[0.93] * lanes,
                centerLines=[], centerLines_prob=[])


def test_small_set_by_hand(tmp_path):
    # One GT lane and a prediction 0.1 m beside it (probability 0.93): a TP at every
    # threshold below 0.93, nothing at 0.95.
    _write_lines(tmp_path / 'gt.json', [_gt('a.jpg')])
    _write_lines(tmp_path / 'pred.json', [_pred('a.jpg')])
    metrics = evaluate_apollo_files(str(tmp_path / 'gt.json'), str(tmp_path / 'pred.json'))
    assert metrics['curve']['recall'][:18] == [pytest.approx(1 / (1 + 1e-6))] * 18
    assert metrics['curve']['recall'][18] == 0.0
    assert metrics['x_error_far'] == pytest.approx(0.1)  # samples at y 41 ... 55
    assert metrics['prob_threshold'] == pytest.approx(0.05)
    assert metrics['x_error_close'] == pytest.approx(0.1)
    assert metrics['z_error_close'] == pytest.approx(0.0)


@pytest.mark.parametrize('which,edit,message', [
    ('gt', lambda lines: [dict(lines[0], cam_height='high')] + lines[1:],
     r'gt\.json:1: field "cam_height": expected `float`, got `str`$'),
    ('gt', lambda lines: lines[:1] + [{k: v for k, v in lines[1].items() if k != 'laneLines'}],
     r'gt\.json:2: missing field "laneLines"$'),
    ('gt', lambda lines: [dict(lines[0], laneLines_visibility=[])] + lines[1:],
     r'gt\.json:1: field "laneLines_visibility" has 0 entries for 1 lanes'),
    ('gt', lambda lines: lines + [lines[0]], r"gt\.json:3: raw_file 'a\.jpg' already on line 1"),
    ('pred', lambda lines: [dict(lines[0], laneLines_prob=[0.93, 0.8])] + lines[1:],
     r'pred\.json:1: field "laneLines_prob" has 2 entries for 1 lanes'),
    ('pred', lambda lines: [dict(lines[0], laneLines=[[[0.0, 1.0]]])] + lines[1:],
     r'pred\.json:1: field "laneLines\[0\]\[0\]": expected `array` of length 3'),
    ('pred', lambda lines: lines + [_pred('c.jpg')], r"pred\.json: 1 raw_file values have no GT "
     r"line in .*gt\.json, e\.g\. 'c\.jpg'"),
    ('pred', lambda lines: lines[:1], r'pred\.json: predictions are missing for 1 of 2 GT '
     r"frames of .*gt\.json, e\.g\. 'b\.jpg'"),
    ('pred', lambda lines: [dict(lines[0], laneLines=[[[0.6, 3.0, 0.0]]])] + lines[1:],
     r"pred\.json: raw_file 'a\.jpg': predicted lane 0 must be a finite \(2\+, 3\) array"),
])
def test_bad_input_names_file_line_and_field(tmp_path, which, edit, message):
    files = dict(gt=[_gt('a.jpg'), _gt('b.jpg', 2)], pred=[_pred('a.jpg'), _pred('b.jpg')])
    files[which] = edit(files[which])
    for name, lines in files.items():
        _write_lines(tmp_path / f'{name}.json', lines)
    with pytest.raises(LaneInputError, match=message):
        evaluate_apollo_files(str(tmp_path / 'gt.json'), str(tmp_path / 'pred.json'))


def test_missing_predictions_can_be_allowed_and_cli_reports_errors(tmp_path):
    _write_lines(tmp_path / 'gt.json', [_gt('a.jpg'), _gt('b.jpg')])
    _write_lines(tmp_path / 'pred.json', [_pred('a.jpg')])
    metrics = evaluate_apollo_files(str(tmp_path / 'gt.json'), str(tmp_path / 'pred.json'),
                                    allow_missing=True)
    assert metrics['frames'] == 1 and metrics['missing_predictions'] == 1
    command = [sys.executable, str(REPO_ROOT / 'tools' / 'eval_apollo.py'), '--gt-file',
               str(tmp_path / 'gt.json'), '--pred-file', str(tmp_path / 'pred.json'), '--out',
               str(tmp_path / 'out.json')]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and 'error: ' in done.stderr and 'b.jpg' in done.stderr
    assert not (tmp_path / 'out.json').exists()
    with pytest.raises(LaneInputError, match='nope.json does not exist'):
        read_apollo_jsonl(str(tmp_path / 'nope.json'), ApolloGTLine)
