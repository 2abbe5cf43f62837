# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The GT cache of ``evaluate_openlane_dirs`` / ``eval_openlane.py --gt-cache``.

On the kit-parity fixture: an evaluation that writes the cache, one that reads it (in process
and with workers) and the kit's own numbers agree exactly; the cache is rebuilt, and says why,
when a GT file changes, when the frames differ or when the file is not a cache; a bad GT file is
still an error (no cache is written from a failed evaluation).
"""
import json
import os
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np
import pytest

from projects.HSDF_Lane.hsdf_lane_core.evaluation import evaluate_openlane_dirs
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_gt_cache import load_gt_cache
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_io import (json_path, read_frame_list,
                                                                      read_gt_groups)
from projects.HSDF_Lane.hsdf_lane_core.input_errors import LaneInputError

REPO_ROOT = Path(__file__).resolve().parents[3]
FIXTURE_DIR = REPO_ROOT / 'tests' / 'data' / 'openlane_eval'
KEYS = ('F1', 'recall', 'precision', 'category_accuracy', 'x_error_close', 'x_error_far',
        'z_error_close', 'z_error_far', 'recall_tp', 'precision_tp', 'category_hits',
        'gt_count', 'pred_count', 'match_count', 'frames')


@pytest.fixture()
def root(tmp_path):
    with tarfile.open(FIXTURE_DIR / 'openlane_eval_public.tar.gz') as tar:
        tar.extractall(tmp_path, **({'filter': 'data'} if hasattr(tarfile, 'data_filter') else {}))
    return tmp_path / 'openlane_eval_public'


@pytest.fixture(scope='module')
def kit():
    with open(FIXTURE_DIR / 'official_results.json') as handle:
        return json.load(handle)['lists']


def evaluate(root, cache, list_name='test_list.txt', **kwargs):
    return evaluate_openlane_dirs(str(root / 'gt'), str(root / 'pred'), str(root / list_name),
                                  progress=False, gt_cache=None if cache is None else str(cache),
                                  **kwargs)


def test_cached_evaluations_equal_the_kit(root, kit, tmp_path):
    cache = tmp_path / 'cache' / 'gt.npz'
    plain, plain_plan = evaluate(root, None)
    written, plan = evaluate(root, cache)
    assert plain_plan.gt_cache is None and plan.gt_cache.action == 'written'
    assert cache.is_file()
    reused, plan = evaluate(root, cache)
    assert plan.gt_cache.action == 'reused'
    with_workers, plan = evaluate(root, cache, workers=2, chunk_size=16)
    assert plan.gt_cache.action == 'reused'
    reference = kit['test_list']
    for key in KEYS:
        assert written[key] == plain[key] == reused[key] == with_workers[key], key
        assert abs(reused[key] - reference[key]) <= 1e-9, key
    # the cached frames are the reader's arrays, bit for bit
    frames = plan.frames
    groups, reason = load_gt_cache(str(cache), str(root / 'gt'), frames)
    assert reason == '' and len(groups) == 300
    for index in (0, 137, 299):
        fresh = read_gt_groups(json_path(str(root / 'gt'), frames[index]))
        assert groups[index].file_path == fresh.file_path
        for field in ('points', 'counts', 'visibility', 'categories'):
            np.testing.assert_array_equal(getattr(groups[index], field), getattr(fresh, field))


def test_the_cache_is_rebuilt_when_it_is_not_exact(root, tmp_path):
    cache = tmp_path / 'gt.npz'
    frames = evaluate(root, cache)[1].frames
    touched = json_path(str(root / 'gt'), frames[5])
    stat = os.stat(touched)
    os.utime(touched, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000_000))
    _, plan = evaluate(root, cache)
    assert plan.gt_cache.action == 'rebuilt'
    assert '1 GT file(s) changed' in plan.gt_cache.reason and touched in plan.gt_cache.reason
    assert evaluate(root, cache)[1].gt_cache.action == 'reused'
    _, plan = evaluate(root, cache, list_name='curve.txt')  # other frames
    assert plan.gt_cache == ('rebuilt', 'other frames')
    cache.write_bytes(b'not a cache')
    _, plan = evaluate(root, cache)
    assert plan.gt_cache.action == 'rebuilt' and plan.gt_cache.reason.startswith('unreadable')


def test_a_bad_gt_file_is_still_an_error_and_writes_no_cache(root, tmp_path):
    cache = tmp_path / 'gt.npz'
    frames = read_frame_list(str(root / 'test_list.txt'))
    bad = json_path(str(root / 'gt'), frames[40])
    with open(bad, 'w') as handle:
        handle.write('{"file_path": ')
    with pytest.raises(LaneInputError, match=frames[40].rsplit('.', 1)[0]):
        evaluate(root, cache)
    assert not cache.exists()


def test_cli_reports_what_it_did_with_the_cache(root, tmp_path):
    cache = tmp_path / 'gt.npz'
    command = [sys.executable, str(REPO_ROOT / 'tools' / 'eval_openlane.py'), '--gt-dir',
               str(root / 'gt'), '--pred-dir', str(root / 'pred'), '--test-list',
               str(root / 'test_list.txt'), '--no-progress', '--gt-cache', str(cache)]
    outputs = []
    for run in range(2):
        done = subprocess.run(command + ['--out', str(tmp_path / f'm{run}.json')],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        outputs.append(json.loads((tmp_path / f'm{run}.json').read_text()))
        assert f'GT cache {cache}: {("written", "reused")[run]}' in done.stderr
    assert outputs[0] == outputs[1]
