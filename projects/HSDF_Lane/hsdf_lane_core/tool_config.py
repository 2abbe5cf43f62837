# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Argument and config handling shared by the command-line tools (tools/train.py, tools/test.py,
tools/misc/*, the analysis and deployment tools, tools/run_demo.py).

Only the standard library is imported here, so a tool can import this module at its top and
still answer ``--help`` before torch, mmengine and mmdet3d load; the functions that read or
change a config import mmengine when they are called (a config is an ``mmengine.Config``).
"""
import argparse
import copy
import logging
import os
import os.path as osp

LOADERS = ('train_dataloader', 'val_dataloader', 'test_dataloader')
EVALUATORS = ('val_evaluator', 'test_evaluator')


def add_config_args(parser: argparse.ArgumentParser, data_root: bool = True) -> None:
    """``--data-root`` (unless ``data_root=False``) and ``--cfg-options``, as
    :func:`load_config` reads them (``--cfg-options`` stays a list of ``key=value`` strings;
    :func:`parse_cfg_options` turns it into a dict)."""
    if data_root:
        parser.add_argument('--data-root',
                            help='data root of every dataloader and evaluator of the config '
                            '(one place instead of train/val/test loaders and the metric)')
    parser.add_argument('--cfg-options', nargs='+', metavar='KEY=VALUE',
                        help='override settings in the config, key=value (list items by '
                        'index: test_evaluator.0.format_only=True)')


def add_common_args(parser: argparse.ArgumentParser) -> None:
    """``--work-dir``, ``--data-root``, ``--cfg-options``, ``--launcher`` and ``--local_rank``."""
    parser.add_argument('--work-dir', help='the dir to save logs, models and results')
    add_config_args(parser)
    parser.add_argument('--launcher', choices=['none', 'pytorch', 'slurm', 'mpi'],
                        default='none', help='job launcher')
    parser.add_argument('--local_rank', '--local-rank', type=int, default=0)


def parse_cfg_options(options):
    """``key=value`` strings -> dict, with mmengine's ``DictAction`` rules (None: no options)."""
    if not options:
        return None
    from mmengine.config import DictAction
    namespace = argparse.Namespace()
    DictAction(option_strings=['--cfg-options'], dest='cfg_options')(None, namespace, options)
    return namespace.cfg_options


def load_config(args: argparse.Namespace):
    """The config with launcher, overrides, data root and work dir (``./work_dirs/<stem>``).

    After ``--cfg-options``, a changed ``train_cfg.max_epochs`` is carried into the epoch-based
    schedulers (:func:`sync_schedule_with_epochs`) and loaders with ``num_workers=0`` get
    ``persistent_workers=False`` (:func:`fix_in_process_loaders`).

    ``args`` needs ``config`` and ``cfg_options``; ``data_root``, ``launcher``, ``local_rank``
    and ``work_dir`` are applied when present (tools built with :func:`add_config_args` only,
    e.g. tools/misc/print_config.py, get neither a launcher nor a work dir).
    """
    from mmengine.config import Config
    if 'LOCAL_RANK' not in os.environ and hasattr(args, 'local_rank'):
        os.environ['LOCAL_RANK'] = str(args.local_rank)
    cfg = Config.fromfile(args.config)
    if hasattr(args, 'launcher'):
        cfg.launcher = args.launcher
    options = parse_cfg_options(args.cfg_options)
    file_epochs = cfg.get('train_cfg', {}).get('max_epochs')
    if options:
        cfg.merge_from_dict(options)
    sync_schedule_with_epochs(cfg, file_epochs, options or {})
    if getattr(args, 'data_root', None):
        set_data_root(cfg, args.data_root)
    fix_in_process_loaders(cfg)
    if not hasattr(args, 'work_dir'):
        return cfg
    if args.work_dir is not None:
        cfg.work_dir = args.work_dir
    elif cfg.get('work_dir', None) is None:
        cfg.work_dir = osp.join('./work_dirs', osp.splitext(osp.basename(args.config))[0])
    return cfg


def _datasets(dataset_cfg):
    """The dataset config and those it wraps (``dataset``, ``datasets`` of mmengine wrappers)."""
    if not isinstance(dataset_cfg, dict):
        return
    yield dataset_cfg
    yield from _datasets(dataset_cfg.get('dataset'))
    for inner in dataset_cfg.get('datasets', None) or []:
        yield from _datasets(inner)


def _evaluator_metrics(evaluator):
    if isinstance(evaluator, dict):
        return [evaluator] if 'type' in evaluator else list(evaluator.get('metrics', []))
    return list(evaluator or [])


def set_data_root(cfg, data_root: str) -> None:
    """Point every dataset of the loaders (the innermost of wrappers) and every metric with a
    ``data_root`` at ``data_root``."""
    for loader in LOADERS:
        for dataset in _datasets(cfg.get(loader, {}).get('dataset')):
            if 'dataset' not in dataset and 'datasets' not in dataset:
                dataset['data_root'] = data_root
    for name in EVALUATORS:
        for metric in _evaluator_metrics(cfg.get(name)):
            if 'data_root' in metric:
                metric['data_root'] = data_root
    cfg.data_root = data_root


def sync_schedule_with_epochs(cfg, file_epochs, options: dict) -> None:
    """Carry a ``train_cfg.max_epochs`` override into the epoch-based schedulers.

    A scheduler whose ``end`` (and, for cosine annealing, ``T_max``) equalled the config file's
    ``max_epochs`` follows the new value, unless ``--cfg-options`` also set ``param_scheduler``:
    then a mismatch is only warned about.
    """
    from mmengine.logging import print_log
    epochs = cfg.get('train_cfg', {}).get('max_epochs')
    if file_epochs is None or epochs is None or epochs == file_epochs:
        return
    schedulers = cfg.get('param_scheduler') or []
    schedulers = [schedulers] if isinstance(schedulers, dict) else schedulers
    explicit = any(key.startswith('param_scheduler') for key in options)
    for index, scheduler in enumerate(schedulers):
        if not scheduler.get('by_epoch', True):
            continue
        for key in ('end', 'T_max'):
            if scheduler.get(key) != file_epochs:
                continue
            if explicit:
                print_log(f'param_scheduler.{index}.{key} is {file_epochs} but train_cfg.'
                          f'max_epochs is {epochs}', logger='current', level=logging.WARNING)
                continue
            scheduler[key] = epochs
            print_log(f'param_scheduler.{index} ({scheduler.get("type")}): {key} '
                      f'{file_epochs} -> {epochs} to follow train_cfg.max_epochs',
                      logger='current')


def fix_in_process_loaders(cfg) -> None:
    """``persistent_workers=False`` where ``num_workers=0`` (PyTorch refuses the pair)."""
    for loader in LOADERS:
        loader_cfg = cfg.get(loader)
        if isinstance(loader_cfg, dict) and loader_cfg.get('num_workers', 1) == 0 \
                and loader_cfg.get('persistent_workers', False):
            loader_cfg['persistent_workers'] = False


#: Metrics that can write predictions instead of scoring (``format_only``, ``outfile_prefix``).
FORMAT_ONLY_METRICS = ('OpenLaneMetric', 'ApolloLaneMetric')


def set_format_only(cfg, out_dir: str) -> None:
    """Make the test evaluator write official prediction files to ``out_dir`` and score nothing
    (``OpenLaneMetric``: one JSON per frame; ``ApolloLaneMetric``: ``out_dir/apollo_pred.json``).

    Metrics that cannot (e.g. ``HeightMapMetric``, which needs GT) are dropped.
    """
    from mmengine.logging import print_log
    metrics = _evaluator_metrics(cfg.get('test_evaluator'))
    kept = [m for m in metrics if m.get('type') in FORMAT_ONLY_METRICS]
    if not kept:
        raise ValueError(f'--format-only: the test evaluator has none of {FORMAT_ONLY_METRICS}')
    for metric in kept:
        metric.update(format_only=True, outfile_prefix=out_dir)
    dropped = [m.get('type') for m in metrics if m not in kept]
    if dropped:
        print_log(f'--format-only: not running {dropped} (they score against GT)',
                  logger='current')
    cfg.test_evaluator = kept


def set_lanes_only(cfg) -> None:
    """Evaluate lanes without dense height maps: the validation and test datasets get
    ``with_height_map=False`` (no height-map path, no start-up check of the files), their
    pipelines lose ``LoadLaneHeightMap`` and the evaluators lose ``HeightMapMetric``."""
    from mmengine.logging import print_log
    for loader in LOADERS[1:]:
        for dataset in _datasets(cfg.get(loader, {}).get('dataset')):
            if 'dataset' in dataset or 'datasets' in dataset:
                continue
            dataset['with_height_map'] = False
            if dataset.get('pipeline') is not None:
                dataset['pipeline'] = [
                    step for step in dataset['pipeline']
                    if not str(step.get('type', '')).endswith('LoadLaneHeightMap')
                ]
    for name in EVALUATORS:
        metrics = _evaluator_metrics(cfg.get(name))
        kept = [m for m in metrics if not str(m.get('type', '')).endswith('HeightMapMetric')]
        if metrics and not kept:
            raise ValueError(f'--lanes-only: {name} has no metric besides HeightMapMetric')
        if len(kept) < len(metrics):
            cfg[name] = kept
    print_log('--lanes-only: no height maps are read and HeightMapMetric is not run',
              logger='current')


def point_test_at_split(cfg, split: str) -> None:
    """Make the test loop evaluate ``split``: the validation loader reading the split's frame
    list (``lane3d_1000/test/<split>.txt``, no info file) and the validation metrics with the
    split's scenario lists (the GT comes with the samples)."""
    loader = copy.deepcopy(cfg.val_dataloader)
    loader.dataset['scenario_list'] = f'lane3d_1000/test/{split}.txt'
    loader.dataset['ann_file'] = ''  # an info file of the validation split lacks its frames
    cfg.test_dataloader = loader
    evaluators = copy.deepcopy(cfg.val_evaluator)
    for metric in evaluators if isinstance(evaluators, list) else [evaluators]:
        lists = metric.get('scenario_lists')
        if lists:
            metric['scenario_lists'] = {
                name: f'lane3d_1000/test/{split}/{osp.basename(path)}'
                for name, path in lists.items()}
    cfg.test_evaluator = evaluators
