# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/lane_tool_common.py and the tools' start-up: --data-root, the schedule that follows
max_epochs, num_workers=0, --format-only, and --help without torch."""
import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT / 'tools'))
import lane_tool_common as common  # noqa: E402

DEMO = str(REPO_ROOT / 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py')
PAPER = str(REPO_ROOT / 'configs/hsdf_lane/hsdf-lane_r50_8xb4-24e_openlane-1000.py')
#: Every tool that must answer --help before importing torch / mmengine.
TOOLS = ('tools/train.py', 'tools/test.py', 'tools/run_demo.py',
         'tools/create_synthetic_openlane.py', 'tools/create_data.py',
         'tools/analysis_tools/swap_gt_outputs.py', 'tools/benchmarks/benchmark_data_pipeline.py',
         'tools/benchmarks/benchmark_synthetic_generator.py')
_PROBE = """
import os, runpy, sys
sys.argv = [sys.argv[1], '--help']
sys.path.insert(0, os.path.dirname(os.path.abspath(sys.argv[0])))  # as `python TOOL` does
try:
    runpy.run_path(sys.argv[0], run_name='__main__')
except SystemExit:
    pass
print('HEAVY', sorted(m for m in ('torch', 'mmengine', 'mmdet3d', 'cv2') if m in sys.modules))
"""


def _load(path, *options, data_root=None):
    args = argparse.Namespace(config=path, launcher='none', local_rank=0,
                              cfg_options=list(options) or None, work_dir=None,
                              data_root=data_root)
    return common.load_config(args)


@pytest.mark.parametrize('tool', TOOLS)
def test_help_answers_before_torch_is_imported(tool):
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT))
    proc = subprocess.run([sys.executable, '-c', _PROBE, tool], cwd=REPO_ROOT, env=env,
                          capture_output=True, text=True, timeout=120)
    assert 'usage:' in proc.stdout, proc.stderr[-2000:]
    assert proc.stdout.strip().splitlines()[-1] == 'HEAVY []'


def test_data_root_reaches_every_loader_and_metric(tmp_path):
    cfg = _load(DEMO, data_root=str(tmp_path))
    for loader in common.LOADERS:
        assert cfg[loader].dataset.data_root == str(tmp_path)
    assert cfg.val_evaluator[0].data_root == str(tmp_path)
    assert cfg.test_evaluator[0].data_root == str(tmp_path)
    assert 'data_root' not in cfg.val_evaluator[1]  # HeightMapMetric has none


def test_data_root_goes_to_the_innermost_wrapped_dataset(tmp_path):
    cfg = _load(DEMO)
    inner = cfg.train_dataloader.dataset
    cfg.train_dataloader.dataset = dict(type='ConcatDataset', datasets=[
        dict(type='RepeatDataset', times=2, dataset=inner), inner])
    common.set_data_root(cfg, str(tmp_path))
    wrapped = cfg.train_dataloader.dataset
    assert wrapped.datasets[0].dataset.data_root == str(tmp_path)
    assert wrapped.datasets[1].data_root == str(tmp_path)
    assert 'data_root' not in wrapped and 'data_root' not in wrapped.datasets[0]


def test_max_epochs_override_moves_the_cosine_schedule():
    cfg = _load(DEMO, 'train_cfg.max_epochs=2')
    warmup, cosine = cfg.param_scheduler
    assert (cosine.end, cosine.T_max) == (2, 2)
    assert warmup.end == 100  # iteration-based: untouched
    paper = _load(PAPER, 'train_cfg.max_epochs=3')
    assert (paper.param_scheduler[1].end, paper.param_scheduler[1].T_max) == (3, 3)


def test_explicit_scheduler_overrides_win():
    cfg = _load(DEMO, 'train_cfg.max_epochs=1', 'param_scheduler.1.T_max=2',
                'param_scheduler.1.end=2')
    assert (cfg.param_scheduler[1].end, cfg.param_scheduler[1].T_max) == (2, 2)


def test_num_workers_zero_alone_is_enough():
    cfg = _load(DEMO, 'train_dataloader.num_workers=0')
    assert cfg.train_dataloader.persistent_workers is False
    assert cfg.val_dataloader.persistent_workers is True  # num_workers=1: kept


def test_format_only_keeps_the_openlane_metric(tmp_path):
    cfg = _load(DEMO)
    common.set_format_only(cfg, str(tmp_path))
    assert [metric.type for metric in cfg.test_evaluator] == ['OpenLaneMetric']
    assert cfg.test_evaluator[0].format_only is True
    assert cfg.test_evaluator[0].outfile_prefix == str(tmp_path)
