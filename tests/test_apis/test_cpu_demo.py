# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The CPU demo (``apis/cpu_demo.py`` behind ``tools/run_demo.py``): its arguments, the plan and
learning rate of ``TimeBudgetHook``, ``--schedule`` and the shifted split applied to the config,
a ``--schedule`` run on a tiny set (the printed schedule), and a run under a small time budget
that has to use 85-100 % of it."""
import argparse
import json
import math
import os
import runpy
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from projects.HSDF_Lane.hsdf_lane.apis import cpu_demo
from projects.HSDF_Lane.hsdf_lane.engine.hooks import TimeBudgetHook
from projects.HSDF_Lane.hsdf_lane_core.tool_config import load_config

REPO_ROOT = Path(__file__).resolve().parents[2]
TOOL = runpy.run_path(str(REPO_ROOT / 'tools' / 'run_demo.py'), run_name='run_demo')
DEMO = str(REPO_ROOT / cpu_demo.DEFAULT_CONFIG)
TINY = ['--num-train', '16', '--num-val', '8', '--image-size', '192', '128',
        '--shifted-image-size', '240', '160', '--workers', '0']


def _load(data_root=None):
    return load_config(argparse.Namespace(config=DEMO, launcher='none', local_rank=0,
                                          cfg_options=None, work_dir=None, data_root=data_root))


def test_arguments(capsys):
    parse = TOOL['parse_args']
    assert parse(['--time-budget', '15m']).time_budget == 900.0
    assert parse(['--time-budget', '1.5h']).time_budget == 5400.0
    assert parse(['--time-budget', '90']).time_budget == 90.0
    args = parse(['--num-val', '40'])
    assert args.time_budget is None and args.num_shifted == 40
    assert args.data_root == 'data/synthetic_openlane' and args.train_style == 'default'
    assert parse(['--train-style', 'varied']).data_root == 'data/synthetic_openlane_varied'
    assert parse(['--schedule', '5x171']).schedule == (5, 171)
    for bad in (['--time-budget', '15 minutes'], ['--time-budget', '0s']):
        with pytest.raises(SystemExit):
            parse(bad)
        assert 'is not a duration such as 90s, 15m, 1h' in capsys.readouterr().err
    for bad in ('5', '5x', 'x171', '0x10', '5x-1'):
        with pytest.raises(SystemExit):
            parse(['--schedule', bad])
        assert 'is not EPOCHSxITERS such as 5x171' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse(['--schedule', '5x171', '--time-budget', '15m'])
    assert '--schedule and --time-budget exclude each other' in capsys.readouterr().err


def test_style_checks(tmp_path):
    cpu_demo.check_train_style(str(tmp_path), 'default')  # no record: a default set
    with pytest.raises(SystemExit, match='of style "default" .no synthetic_styles.json., not '
                       '--train-style varied'):
        cpu_demo.check_train_style(str(tmp_path), 'varied')
    (tmp_path / 'synthetic_styles.json').write_text('{"training": "varied"}')
    cpu_demo.check_train_style(str(tmp_path), 'varied')
    args = TOOL['parse_args'](['--train-style', 'mixed', '--data-root', str(tmp_path / 'x')])
    with pytest.raises(SystemExit, match="--train-style: unknown scene style or mixture 'mix"):
        cpu_demo.ensure_dataset(args)
    assert not (tmp_path / 'x').exists()


def _runner(done=0, interval=30, val_frames=40, batch=4, max_iters=10**7):
    loop = SimpleNamespace(val_interval=interval, max_iters=max_iters, _max_iters=max_iters)
    return SimpleNamespace(iter=done, train_loop=loop, train_dataloader=SimpleNamespace(
        batch_size=batch), val_loop=SimpleNamespace(dataloader=SimpleNamespace(
            dataset=[0] * val_frames)), optim_wrapper=SimpleNamespace(param_groups=[]))


def test_budget_plan_by_hand():
    hook = TimeBudgetHook(end_time=1000.0, margin=2.0)
    hook.reserve_factor = 2.0  # the final validation and as much again (before_train sets it)
    assert hook.seconds_per_iter is None
    hook.iter_seconds = [5.0]  # the first alone (with the loaders' start) until there are more
    assert hook.seconds_per_iter == 5.0
    hook.iter_seconds = [5.0, 1.0, 1.0]  # then it is left out
    assert hook.seconds_per_iter == 1.0
    # no validation measured yet: 80 frames at half the training cost of 1 s per 4 frames =
    # 10 s; left = 1000 - 900 - 2 * 10 - 2 = 78 s. 60 iterations cost 60 s + the validation
    # after iteration 30 (the one after the last iteration is in the reserve) = 70 s; 61 would
    # add the one after iteration 60: 81 s
    runner = _runner(val_frames=80)
    assert hook.validation_estimate(runner) == 10.0
    assert hook.plan(runner, now=900.0) == 60
    hook.val_seconds = 4.0  # measured: left = 1000 - 900 - 8 - 2 = 90
    assert hook.plan(runner, now=900.0) == 82  # 82 + 2 validations (30, 60) of 4 s = 90
    assert hook.plan(_runner(done=80), now=990.0) == 81  # nothing left: the coming one only
    hook.iter_seconds = [5.0] + [1.0] * 60 + [3.0] * 50  # the window: the last 50 only
    assert hook.seconds_per_iter == 3.0


def test_budget_probe_measures_a_validation_only_when_none_would_come():
    runs = []

    def runner_with(done, interval):
        runner = _runner(done=done, interval=interval)
        runner.val_loop.run = lambda: runs.append(done)
        runner.model = SimpleNamespace(train=lambda: None)
        return runner

    hook = TimeBudgetHook(end_time=0.0, probe_after=3)
    hook.planned_iters = 19  # the first pass (200 iterations) would end after the plan
    hook.after_train_iter(runner_with(done=0, interval=200), 0)  # 1 iteration: too early
    assert runs == []
    hook.after_train_iter(runner_with(done=2, interval=200), 2)  # 3 done: measure now
    assert runs == [2] and hook.probed
    hook.after_train_iter(runner_with(done=3, interval=200), 3)  # once only
    assert runs == [2]
    other = TimeBudgetHook(end_time=0.0, probe_after=3)
    other.planned_iters = 800  # an in-loop validation comes at 200: nothing extra
    other.after_train_iter(runner_with(done=2, interval=200), 2)
    other.planned_iters = 3  # the coming end validates anyway
    other.after_train_iter(runner_with(done=2, interval=200), 2)
    assert runs == [2] and not other.probed


def test_budget_learning_rate_by_hand():
    hook = TimeBudgetHook(end_time=0.0, warmup_iters=100, warmup_start_factor=0.01,
                          max_warmup_fraction=0.1)
    groups = [dict(lr=4e-3), dict(lr=1e-3)]
    runner = _runner()
    runner.optim_wrapper.param_groups = groups
    hook._base_lrs = [4e-3, 1e-3]
    hook.planned_iters = 400  # warm-up min(100, 40) = 40 iterations
    hook._set_lr(runner, 0)
    assert groups[0]['lr'] == pytest.approx(4e-5) and groups[1]['lr'] == pytest.approx(1e-5)
    hook._set_lr(runner, 20)  # half-way up the warm-up, cos(pi * 20 / 400) on top
    assert groups[0]['lr'] == pytest.approx(4e-3 * 0.505 * 0.5 * (1 + math.cos(math.pi / 20)))
    hook._set_lr(runner, 200)
    assert groups[0]['lr'] == pytest.approx(2e-3)
    hook._set_lr(runner, 399)
    assert 0 < groups[0]['lr'] < 1e-6
    assert hook.warmup_length == 40
    with pytest.raises(ValueError, match='margin, extra_eval_frames, extra_eval_factor and'):
        TimeBudgetHook(end_time=0.0, extra_eval_frames=-1)


def test_fixed_schedule_and_shifted_split_in_the_config(tmp_path):
    from projects.HSDF_Lane.synthetic_openlane import (SyntheticSceneConfig,
                                                                 generate_synthetic_openlane)
    generate_synthetic_openlane(str(tmp_path), 20, 0, image_size=(96, 64), progress=False,
                                scene_config=SyntheticSceneConfig(frames_per_segment=4))
    cfg = _load(str(tmp_path))
    assert cpu_demo.apply_fixed_schedule(cfg, 3, 4, {}) == 20  # 16 of 20 frames, batch 4
    assert cfg.train_cfg.max_epochs == 3 and cfg.param_scheduler[1]['T_max'] == 3
    assert cfg.param_scheduler[0]['end'] == 1  # the config's 100, at most a tenth of 12
    assert cfg.train_dataloader.dataset.indices == [0, 1, 2, 3, 5, 6, 7, 8, 10, 11, 12, 13,
                                                    15, 16, 17, 18]
    assert cfg.default_hooks.checkpoint.interval == 3
    with pytest.raises(SystemExit, match='6 iterations of batch 4 need more than the 20'):
        cpu_demo.apply_fixed_schedule(_load(str(tmp_path)), 1, 6, {})
    cpu_demo.point_test_at_split(cfg, 'validation_shifted')
    dataset = cfg.test_dataloader.dataset
    assert dataset.scenario_list == 'lane3d_1000/test/validation_shifted.txt'
    assert dataset.ann_file == '' and dataset.split == 'validation'
    assert cfg.test_evaluator[0].scenario_lists['curve'] == \
        'lane3d_1000/test/validation_shifted/1000_curve.txt'
    assert cfg.val_evaluator[0].scenario_lists['curve'] == 'lane3d_1000/test/1000_curve.txt'


@pytest.fixture(scope='module')
def tiny_set(tmp_path_factory):
    """16 training, 8 validation and 8 shifted frames, generated once by the demo itself."""
    root = tmp_path_factory.mktemp('demo') / 'data'
    cpu_demo.ensure_dataset(TOOL['parse_args'](TINY + ['--data-root', str(root)]))
    return root


@pytest.mark.slow
def test_fixed_schedule_run_reports_its_schedule(tiny_set, tmp_path, capsys):
    args = TOOL['parse_args'](TINY + ['--data-root', str(tiny_set), '--work-dir',
                                      str(tmp_path), '--schedule', '2x2'])
    args.run_start = time.time()
    summary = cpu_demo.run(args)
    out = capsys.readouterr().out
    assert ('schedule (--schedule 2x2): 2 epochs x 2 iterations = 4 iterations, 8 of 16 '
            'training frames per epoch, warm-up 1 iterations, 2 validations') in out
    assert set(summary['splits']) == {'validation', 'validation_shifted'}
    for split in summary['splits'].values():
        assert split['frames'] == 8 and split['flat_ground_height_mae'] > 0
        assert split['height_to_flat_ratio'] == pytest.approx(
            split['height_mae'] / split['flat_ground_height_mae'])
    # the flat-ground MAE pooled from the evaluated batches is the one of a pass of its own
    assert summary['splits']['validation']['flat_ground_height_mae'] == pytest.approx(
        cpu_demo.flat_ground_mae(_dataset(tiny_set)), rel=1e-6)
    assert Path(summary['checkpoint']).name == 'epoch_2.pth'
    assert Path(summary['checkpoint']).is_file()


def _dataset(root):
    from projects.HSDF_Lane.hsdf_lane.registry import DATASETS
    return DATASETS.build(_load(str(root)).val_dataloader.dataset)


@pytest.mark.slow
@pytest.mark.parametrize('budget', [60.0])
def test_time_budget_run_uses_85_to_100_percent(tiny_set, tmp_path, budget):
    """A fresh process on 8 training frames of the tiny set at batch 1: its imports, the
    Runner's set-up, the final evaluations and the end of the process are inside the budget,
    which leaves room for some dozens of iterations after them (so that one iteration and one
    validation are a small part of it)."""
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), OMP_NUM_THREADS='1')
    start = time.time()
    proc = subprocess.run([sys.executable, str(REPO_ROOT / 'tools' / 'run_demo.py'), *TINY,
                           '--data-root', str(tiny_set), '--work-dir', str(tmp_path),
                           '--time-budget', f'{budget:.0f}s', '--cfg-options',
                           'train_dataloader.dataset.indices=8', 'train_dataloader.batch_size=1'],
                          cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=300)
    wall = time.time() - start
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    summary = json.loads((tmp_path / 'summary.json').read_text())
    schedule = summary['schedule']
    assert schedule['source'] == f'sized to --time-budget {budget:.0f} s'
    # the process as a whole (its end included) uses 85-100 % of the budget
    assert 0.85 * budget <= wall <= budget, (wall, schedule, proc.stdout[-1500:])
    assert schedule['budget_used'] <= wall / budget
    assert schedule['total_iters'] >= 2 and schedule['validations'] >= 1
    assert schedule['iters_per_pass'] == 8 and schedule['train_frames'] == 8
    assert Path(summary['checkpoint']).name == f'iter_{schedule["total_iters"]}.pth'
    assert Path(summary['checkpoint']).is_file()
    assert f'of the {budget:.0f} s budget' in proc.stdout and '% used)' in proc.stdout
    assert set(summary['splits']) == {'validation', 'validation_shifted'}
