# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/run_demo.py: --time-budget parsing, the schedule written into the config, the cost
model of the calibration, the test loop pointed at the shifted split, and (slow) a budgeted run
on a tiny generated set that evaluates both validation splits."""
import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT / 'tools'))
import lane_tool_common as common  # noqa: E402
import run_demo  # noqa: E402
from demo_budget import BudgetSchedule, plan_schedule  # noqa: E402
from demo_calibration import (Calibration, apply_schedule, run_costs,  # noqa: E402
                              spread_indices, warmup_scheduler)

DEMO = str(REPO_ROOT / run_demo.DEFAULT_CONFIG)


def _load(*options):
    return common.load_config(argparse.Namespace(config=DEMO, launcher='none', local_rank=0,
                                                 cfg_options=list(options) or None,
                                                 work_dir=None, data_root=None))


def test_time_budget_argument(capsys):
    assert run_demo.parse_args(['--time-budget', '15m']).time_budget == 900.0
    assert run_demo.parse_args(['--time-budget', '90']).time_budget == 90.0
    assert run_demo.parse_args([]).time_budget is None
    assert run_demo.parse_args(['--num-val', '40']).num_shifted == 40
    with pytest.raises(SystemExit):
        run_demo.parse_args(['--time-budget', '15 minutes'])
    assert 'is not a duration such as 90s, 15m, 1h' in capsys.readouterr().err


def test_train_style_argument_and_data_root(capsys, tmp_path):
    assert run_demo.parse_args([]).data_root == 'data/synthetic_openlane'
    assert run_demo.parse_args([]).train_style == 'default'
    varied = run_demo.parse_args(['--train-style', 'varied'])
    assert varied.data_root == 'data/synthetic_openlane_varied'
    assert run_demo.parse_args(['--train-style', 'varied', '--data-root', 'x']).data_root == 'x'
    with pytest.raises(SystemExit):
        run_demo.parse_args(['--train-style', 'mixed'])
    assert "--train-style: unknown scene style or mixture 'mixed'" in capsys.readouterr().err
    run_demo.check_train_style(str(tmp_path), 'default')  # no record: a default set
    with pytest.raises(SystemExit, match='of style "default" .no synthetic_styles.json., not '
                       '--train-style varied: choose another --data-root'):
        run_demo.check_train_style(str(tmp_path), 'varied')
    (tmp_path / 'synthetic_styles.json').write_text('{"training": "varied"}')
    run_demo.check_train_style(str(tmp_path), 'varied')
    with pytest.raises(SystemExit, match='of style "varied"'):
        run_demo.check_train_style(str(tmp_path), 'default')


def test_fixed_schedule_is_applied_as_a_plan_would_be(capsys, tmp_path):
    assert run_demo.parse_args(['--schedule', '5x171']).schedule == (5, 171)
    for bad in ('5', '5x', 'x171', '0x10', '5x-1', 'fivex171'):
        with pytest.raises(SystemExit):
            run_demo.parse_args(['--schedule', bad])
        assert 'is not EPOCHSxITERS such as 5x171' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        run_demo.parse_args(['--schedule', '5x171', '--time-budget', '15m'])
    assert '--schedule and --time-budget exclude each other' in capsys.readouterr().err
    from projects.HSDF_Lane.synthetic_openlane import (SyntheticSceneConfig,
                                                       generate_synthetic_openlane)
    generate_synthetic_openlane(str(tmp_path), 20, 0, image_size=(96, 64), progress=False,
                                scene_config=SyntheticSceneConfig(frames_per_segment=4))
    def load():
        return common.load_config(argparse.Namespace(config=DEMO, launcher='none', local_rank=0,
                                                    cfg_options=None, work_dir=None,
                                                    data_root=str(tmp_path)))

    cfg = load()
    run_demo.apply_fixed_schedule(cfg, (3, 4), {})  # 16 of the 20 frames per epoch, batch 4
    assert cfg.train_cfg.max_epochs == 3 and cfg.param_scheduler[1]['T_max'] == 3
    assert cfg.param_scheduler[0]['end'] == 1  # the config's 100, at most a tenth of 12
    assert len(cfg.train_dataloader.dataset.indices) == 16
    with pytest.raises(SystemExit, match='6 iterations of batch 4 need more than the 20'):
        run_demo.apply_fixed_schedule(load(), (1, 6), {})


def _schedule(**kwargs):
    values = dict(max_epochs=3, iters_per_epoch=150, frames_per_epoch=600, total_iters=450,
                  warmup_iters=45, validations=3, predicted_iteration_seconds=0.0,
                  predicted_train_seconds=0.0, predicted_seconds=0.0, available_seconds=0.0)
    values.update(kwargs)
    return BudgetSchedule(**values)


def test_apply_schedule_to_the_demo_config():
    cfg = _load()
    assert cfg.train_cfg.max_epochs == 5 and warmup_scheduler(cfg)['end'] == 100
    apply_schedule(cfg, _schedule(), train_frames=800)
    assert cfg.train_cfg.max_epochs == 3
    cosine = cfg.param_scheduler[1]
    assert (cosine['end'], cosine['T_max'], cosine['begin']) == (3, 3, 0)
    assert cfg.param_scheduler[0]['end'] == 45
    assert cfg.default_hooks.checkpoint.interval == 3
    indices = cfg.train_dataloader.dataset.indices
    assert len(indices) == 600 == len(set(indices)) and indices[:4] == [0, 1, 2, 4]
    assert max(indices) == 798
    # a full epoch leaves the dataset alone; an explicit param_scheduler option keeps the
    # scheduler as given (sync_schedule_with_epochs warns)
    cfg = _load('param_scheduler.1.end=5')
    apply_schedule(cfg, _schedule(max_epochs=7, iters_per_epoch=200, frames_per_epoch=800),
                   800, {'param_scheduler.1.end': 5})
    assert cfg.train_cfg.max_epochs == 7
    assert (cfg.param_scheduler[1]['end'], cfg.param_scheduler[1]['T_max']) == (5, 5)
    assert 'indices' not in cfg.train_dataloader.dataset
    cfg = _load()
    cfg.train_dataloader.dataset = dict(type='ConcatDataset',
                                        datasets=[cfg.train_dataloader.dataset])
    with pytest.raises(ValueError, match='dataset wrapper'):
        apply_schedule(cfg, _schedule(), 800)


def test_spread_indices():
    assert spread_indices(None, 10, 4) == [0, 2, 5, 7]
    assert spread_indices(6, 10, 3) == [0, 2, 4]  # the config's first 6 frames
    assert spread_indices([9, 7, 5, 3], 10, 2) == [9, 5]
    assert spread_indices(None, 5, 5) == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match=r'\[1, 5\]'):
        spread_indices(None, 5, 6)


def _calibration(**kwargs):
    values = dict(model_build_seconds=1.0, train_dataset_seconds=4.0, val_dataset_seconds=0.5,
                  warmup_iter_seconds=3.0, iter_seconds=[0.9, 1.1], val_warmup_seconds=1.5,
                  val_batch_seconds=[0.4, 0.6], val_batch_frames=8, metric_seconds=0.2,
                  pipeline_frame_seconds=0.01, train_frames=800, val_frames=100, batch_size=4,
                  total_seconds=12.0)
    values.update(kwargs)
    return Calibration(**values)


def test_run_costs_from_a_calibration():
    calibration = _calibration()
    assert calibration.seconds_per_iter == pytest.approx(1.0)
    assert calibration.seconds_per_val_frame == pytest.approx(0.125)
    costs = run_costs(calibration, 100)
    assert costs.seconds_per_validation == pytest.approx(0.2 + 1.5 - 0.5)
    assert costs.train_startup_seconds == pytest.approx(1.0 + 4.0 + 0.5 + 2.0)
    assert costs.final_seconds == pytest.approx(100 * 0.01)
    assert costs.validation_seconds == pytest.approx(1.2 + 12.5)
    shifted = run_costs(calibration, 100, extra_eval_frames=50)
    assert shifted.final_seconds == pytest.approx(150 * 0.01 + 0.25 + 1.2 + 50 * 0.125)
    plan = plan_schedule(900.0, costs, 800, 4, 1, 100, margin_seconds=36.0)
    assert plan.predicted_seconds <= 864.0 and plan.total_iters > 700


def test_test_loop_points_at_the_shifted_split():
    cfg = _load()
    run_demo.point_test_at_split(cfg, 'validation_shifted')
    dataset = cfg.test_dataloader.dataset
    assert dataset.scenario_list == 'lane3d_1000/test/validation_shifted.txt'
    assert dataset.ann_file == '' and dataset.split == 'validation'
    assert 'scenario_list' not in cfg.val_dataloader.dataset
    lists = cfg.test_evaluator[0].scenario_lists
    assert lists['curve'] == 'lane3d_1000/test/validation_shifted/1000_curve.txt'
    assert cfg.val_evaluator[0].scenario_lists['curve'] == 'lane3d_1000/test/1000_curve.txt'
    assert cfg.test_evaluator[1] == cfg.val_evaluator[1]  # the height-map metric as it is


@pytest.mark.slow
def test_budgeted_run_on_a_tiny_set_reports_both_splits(tmp_path):
    """About 80-100 s on 2 cores: 16 training / 8 validation / 8 shifted frames, 75 s budget."""
    work_dir, data_root = tmp_path / 'work', tmp_path / 'data'
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), OMP_NUM_THREADS='1')
    proc = subprocess.run(
        [sys.executable, str(REPO_ROOT / 'tools' / 'run_demo.py'), '--data-root', str(data_root),
         '--work-dir', str(work_dir), '--num-train', '16', '--num-val', '8', '--image-size',
         '192', '128', '--shifted-image-size', '240', '160', '--workers', '0',
         '--time-budget', '75s', '--calibration-iters', '3'],
        cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    summary = json.loads((work_dir / 'summary.json').read_text())
    assert set(summary['splits']) == {'validation', 'validation_shifted'}
    for split in summary['splits'].values():
        assert split['frames'] == 8
        assert split['flat_ground_height_mae'] > 0
        assert split['height_to_flat_ratio'] == pytest.approx(
            split['height_mae'] / split['flat_ground_height_mae'])
    assert summary['F1'] == summary['splits']['validation']['F1']
    schedule = summary['schedule']
    assert schedule['source'] == 'time_budget' and schedule['budget_seconds'] == 75.0
    assert schedule['total_iters'] == schedule['max_epochs'] * schedule['iters_per_epoch']
    assert schedule['max_epochs'] == schedule['plan']['max_epochs']
    assert schedule['iters_per_epoch'] == schedule['plan']['iters_per_epoch']
    assert schedule['frames_per_epoch'] <= schedule['train_frames'] == 16
    assert schedule['warmup_iters'] <= max(1, schedule['total_iters'] // 10)
    assert len(schedule['epoch_seconds']) == schedule['max_epochs'] == schedule['validations']
    assert schedule['calibrated_seconds_per_iter'] > 0 and schedule['seconds_per_iter'] > 0
    assert schedule['predicted_train_seconds'] > 0 and summary['train_seconds'] > 0
    assert Path(summary['checkpoint']).is_file()
    assert summary['checkpoint'].endswith(f'epoch_{schedule["max_epochs"]}.pth')
    assert 'sized to --time-budget 75 s' in proc.stdout
    assert 'validation_shifted' in proc.stdout
    assert (data_root / 'lane3d_1000' / 'test' / 'validation_shifted.txt').is_file()
    assert summary['train_style'] == 'default'
    assert json.loads((data_root / 'synthetic_styles.json').read_text()) == dict(
        training='default', validation='default', validation_shifted='shifted')
