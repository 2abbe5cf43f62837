# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""hsdf_lane_core/tool_config.py: --data-root, the schedule that follows max_epochs, num_workers=0,
--format-only, --lanes-only, and the config of the tools that take only --cfg-options / --data-root
(``--help`` of every tool: test_tool_help.py)."""
import argparse
from pathlib import Path

from projects.HSDF_Lane.hsdf_lane_core import tool_config as common

REPO_ROOT = Path(__file__).resolve().parents[2]

DEMO = str(REPO_ROOT / 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py')
PAPER = str(REPO_ROOT / 'configs/hsdf_lane/hsdf-lane_r50_8xb4-24e_openlane-1000.py')
APOLLO = str(REPO_ROOT / 'configs/hsdf_lane/hsdf-lane_r50_8xb4-100e_apollo-standard.py')


def _load(path, *options, data_root=None):
    args = argparse.Namespace(config=path, launcher='none', local_rank=0,
                              cfg_options=list(options) or None, work_dir=None,
                              data_root=data_root)
    return common.load_config(args)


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


def test_format_only_keeps_the_apollo_metric(tmp_path):
    cfg = _load(APOLLO)
    common.set_format_only(cfg, str(tmp_path))
    assert [metric.type for metric in cfg.test_evaluator] == ['ApolloLaneMetric']
    assert cfg.test_evaluator[0].format_only is True


def test_lanes_only_reads_no_height_maps_and_drops_the_height_metric():
    for path, lane_metric in ((PAPER, 'OpenLaneMetric'), (APOLLO, 'ApolloLaneMetric')):
        cfg = _load(path)
        assert 'LoadLaneHeightMap' in [t.type for t in cfg.test_dataloader.dataset.pipeline]
        common.set_lanes_only(cfg)
        for loader in ('val_dataloader', 'test_dataloader'):
            dataset = cfg[loader].dataset
            assert dataset.with_height_map is False
            assert [t.type for t in dataset.pipeline] == [
                'LoadLaneImageFromFile', 'LaneResize', 'PackLaneInputs']
        for evaluator in ('val_evaluator', 'test_evaluator'):
            assert [metric.type for metric in cfg[evaluator]] == [lane_metric]
        assert 'LoadLaneHeightMap' in [t.type for t in cfg.train_dataloader.dataset.pipeline]


def test_config_only_tools_get_overrides_but_no_launcher_or_work_dir(tmp_path):
    """What tools/misc/print_config.py and browse_dataset.py load (add_config_args only)."""
    parser = argparse.ArgumentParser()
    parser.add_argument('config')
    common.add_config_args(parser)
    args = parser.parse_args([DEMO, '--data-root', str(tmp_path), '--cfg-options',
                              'train_cfg.max_epochs=2', 'train_dataloader.num_workers=0'])
    assert not hasattr(args, 'work_dir') and not hasattr(args, 'launcher')
    cfg = common.load_config(args)
    assert 'launcher' not in cfg and 'work_dir' not in cfg
    assert cfg.train_dataloader.dataset.data_root == str(tmp_path)
    assert (cfg.param_scheduler[1].end, cfg.param_scheduler[1].T_max) == (2, 2)
    assert cfg.train_dataloader.persistent_workers is False
    no_root = argparse.ArgumentParser()
    common.add_config_args(no_root, data_root=False)
    assert no_root.parse_args([]) == argparse.Namespace(cfg_options=None)
