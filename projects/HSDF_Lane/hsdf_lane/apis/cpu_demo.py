# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The CPU demo (``tools/run_demo.py``): generate the synthetic set, train, evaluate, summarise.

:func:`run` (1) generates the synthetic OpenLane-format set unless it exists, and its
style-shifted validation split unless it exists (or ``no_shifted``); (2) trains the demo config
with the mmengine Runner: the config's schedule, a fixed ``EPOCHSxITERS`` schedule
(:func:`apply_fixed_schedule`), or with a time budget an ``IterBasedTrainLoop`` that
:class:`~projects.HSDF_Lane.hsdf_lane.engine.hooks.TimeBudgetHook` stops when the budget ends, the
learning rate annealed over it (:func:`apply_time_budget`); (3) scores the final checkpoint on
the validation split (its last in-loop validation) and on the shifted split (the Runner's test
loop) with the OpenLane and height-map metrics beside the flat-ground baseline (every height 0,
pooled from the evaluated batches); (4) prints a table and writes ``<work_dir>/summary.json``.
See docs/cpu_demo.md. Not imported by the plugin's ``__init__`` (it imports the generator).
"""
import argparse
import copy
import json
import os.path as osp
import time
from typing import Optional

import numpy as np
from mmengine.hooks import Hook
from mmengine.runner import Runner

from projects.HSDF_Lane.synthetic_openlane import (  # the synthetic generator
    generate_synthetic_openlane, record_styles, recorded_styles, style_config, style_mixture)
from projects.HSDF_Lane.synthetic_openlane.styles import STYLE_RECORD
from projects.HSDF_Lane.hsdf_lane_core.tool_config import (load_config, parse_cfg_options,
                                                          point_test_at_split,
                                                          sync_schedule_with_epochs)
from ..engine.hooks import TimeBudgetHook
from ..registry import DATASETS

DEFAULT_CONFIG = 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'
SHIFTED_SPLIT = 'validation_shifted'
SUMMARY_KEYS = ('F1', 'recall', 'precision', 'category_accuracy', 'x_error_close',
                'x_error_far', 'z_error_close', 'z_error_far')
TABLE_ROWS = (('F1', 'F1'), ('recall', 'recall'), ('precision', 'precision'),
              ('category_accuracy', 'category accuracy'), ('x_error_close', 'x error close (m)'),
              ('x_error_far', 'x error far (m)'), ('z_error_close', 'z error close (m)'),
              ('z_error_far', 'z error far (m)'), ('height_mae', 'height MAE (m)'),
              ('height_rmse', 'height RMSE (m)'),
              ('flat_ground_height_mae', 'flat-ground MAE (m)'),
              ('height_to_flat_ratio', 'MAE / flat-ground MAE'), ('frames', 'frames'))
#: A validation of the shifted split (larger images to decode) is reserved at this many times
#: the cost of the same number of validation frames.
SHIFTED_COST_FACTOR = 1.5
MAX_WARMUP_FRACTION = 0.1  # a shortened schedule warms up for at most this fraction of it
#: Seconds of a time budget kept free: a + b * budget + c * the seconds the imports took (the
#: checkpoint save, the end of the process after the summary: unloading the modules costs a
#: share of what loading them did).
BUDGET_MARGIN = (3.0, 0.01, 0.4)


def check_train_style(data_root: str, train_style: str) -> None:
    """Refuse an existing set whose training split has another style than ``train_style``
    (the root's style record; a set without one was made with the default style)."""
    record = recorded_styles(data_root)
    found = record.get('training', 'default')
    if found != train_style:
        where = STYLE_RECORD if record else f'no {STYLE_RECORD}'
        raise SystemExit(f'run_demo.py: {data_root} holds a training split of style "{found}" '
                         f'({where}), not --train-style {train_style}: choose another '
                         '--data-root')


def shifted_list(data_root: str) -> str:
    """The frame list of the shifted split (written last by the generator)."""
    return osp.join(data_root, 'lane3d_1000', 'test', f'{SHIFTED_SPLIT}.txt')


def ensure_dataset(args: argparse.Namespace) -> None:
    """Generate the set unless both splits exist, then the shifted split unless it exists."""
    try:
        style_mixture(args.train_style)
    except ValueError as error:  # before anything is written
        raise SystemExit(f'run_demo.py: --train-style: {error}') from None
    lists = osp.join(args.data_root, 'lane3d_1000')
    if all(osp.isdir(osp.join(lists, split)) for split in ('training', 'validation')):
        check_train_style(args.data_root, args.train_style)
        print(f'==> using the synthetic dataset in {args.data_root} (training style '
              f'"{args.train_style}")')
    else:
        print(f'==> generating the synthetic dataset into {args.data_root} (training style '
              f'"{args.train_style}")')
        generate_synthetic_openlane(args.data_root, args.num_train, args.num_val, seed=args.seed,
                                    image_size=tuple(args.image_size), workers=args.workers,
                                    scene_config=style_mixture(args.train_style),
                                    val_scene_config=style_config('default'))
        record_styles(args.data_root, dict(training=args.train_style, validation='default'))
    if args.no_shifted or osp.isfile(shifted_list(args.data_root)):
        return
    print(f'==> generating the {SHIFTED_SPLIT} split (style "shifted") into {args.data_root}')
    generate_synthetic_openlane(args.data_root, 0, args.num_shifted, seed=args.seed,
                                image_size=tuple(args.shifted_image_size), workers=args.workers,
                                scene_config=style_config('shifted'), val_split=SHIFTED_SPLIT)
    record_styles(args.data_root, {SHIFTED_SPLIT: 'shifted'})


def _warmup(cfg) -> Optional[dict]:
    """The iteration-based scheduler that starts at 0 (the linear warm-up), or None."""
    for scheduler in cfg.get('param_scheduler') or []:
        if not scheduler.get('by_epoch', True) and scheduler.get('begin', 0) == 0:
            return scheduler
    return None


def apply_fixed_schedule(cfg, epochs: int, iters: int, options: dict) -> int:
    """``--schedule EPOCHSxITERS``: ``epochs`` epochs of ``iters`` batches each (frames spread
    evenly over the training set, the same every epoch), the epoch-based schedulers following
    the epochs (``sync_schedule_with_epochs``), the warm-up at most a tenth of the schedule and
    the checkpoint saved after the last epoch. Returns the frames of the whole training set."""
    dataset = cfg.train_dataloader.dataset
    if 'dataset' in dataset or 'datasets' in dataset:
        raise SystemExit('run_demo.py: --schedule needs a plain training dataset (indices)')
    train_frames = len(DATASETS.build(copy.deepcopy(dataset)))
    batch = int(cfg.train_dataloader.batch_size)
    if iters * batch > train_frames:
        raise SystemExit(f'run_demo.py: --schedule {epochs}x{iters}: {iters} iterations of '
                         f'batch {batch} need more than the {train_frames} training frames')
    old_epochs = cfg.train_cfg.max_epochs
    cfg.train_cfg.max_epochs = epochs
    sync_schedule_with_epochs(cfg, old_epochs, options)
    warmup = _warmup(cfg)
    if warmup is not None and warmup.get('end'):
        warmup['end'] = min(warmup['end'], max(1, int(epochs * iters * MAX_WARMUP_FRACTION)))
    cfg.default_hooks.checkpoint['interval'] = epochs
    if iters * batch < train_frames:
        own = dataset.get('indices')  # the config's own subset: a count or a list
        pool = list(range(own)) if isinstance(own, int) else list(own or range(train_frames))
        dataset['indices'] = [pool[i * train_frames // (iters * batch)]
                              for i in range(iters * batch)]
    return train_frames


def apply_time_budget(cfg, end_time: float, extra_eval_frames: int, margin: float) -> None:
    """Turn the config's schedule into an ``IterBasedTrainLoop`` stopped by a
    ``TimeBudgetHook`` at ``end_time`` less the final evaluations: the validation (in-loop,
    after every pass over the training frames) and ``extra_eval_frames`` frames of other
    splits. The config's warm-up length and learning rate are kept; the cosine runs over the
    budget."""
    warmup = _warmup(cfg)
    hook = dict(type='TimeBudgetHook', end_time=end_time, margin=margin,
                extra_eval_frames=extra_eval_frames, extra_eval_factor=SHIFTED_COST_FACTOR,
                warmup_iters=int(warmup['end']) if warmup else 0,
                warmup_start_factor=float(warmup.get('start_factor', 1e-2)) if warmup else 1.0,
                max_warmup_fraction=MAX_WARMUP_FRACTION)
    # max_iters: the hook plans the real total from the second iteration on
    cfg.train_cfg = dict(type='IterBasedTrainLoop', max_iters=10**7, val_interval=10**7)
    cfg.param_scheduler = None
    cfg.default_hooks.checkpoint.update(by_epoch=False, interval=-1, save_last=True)
    cfg.log_processor = dict(cfg.get('log_processor', {}), by_epoch=False)
    cfg.custom_hooks = list(cfg.get('custom_hooks', [])) + [hook]
    visualization = cfg.default_hooks.get('visualization')
    if visualization is not None and visualization.get('draw'):
        # every validation draws its figures, so that the measured validations (from which the
        # final ones are reserved) include them; the last one's are kept
        visualization['last_epoch_only'] = False


class DemoRecordHook(Hook):
    """Timings of the epochs and validations, the latest validation's metrics, and the
    flat-ground MAE (mean |GT height| over the valid cells) of every validation / test pass."""

    priority = 'LOWEST'

    def __init__(self) -> None:
        self.epoch_seconds, self.val_seconds, self.iterations = [], [], 0
        self.last_val_metrics, self.flat = None, {}
        self._start, self._sums = 0.0, [0.0, 0]

    def before_train_epoch(self, runner) -> None:
        self._start = time.perf_counter()

    def after_train_iter(self, runner, batch_idx, data_batch=None, outputs=None) -> None:
        self.iterations += 1

    def after_train_epoch(self, runner) -> None:
        self.epoch_seconds.append(time.perf_counter() - self._start)

    def before_val_epoch(self, runner) -> None:
        self._val_start, self._sums = time.perf_counter(), [0.0, 0]

    before_test_epoch = before_val_epoch

    def after_val_iter(self, runner, batch_idx, data_batch=None, outputs=None) -> None:
        for sample in data_batch['data_samples']:
            mask = sample.gt_height_map.mask.numpy() > 0.5
            self._sums[0] += float(np.abs(sample.gt_height_map.height.numpy()[mask]).sum())
            self._sums[1] += int(mask.sum())

    after_test_iter = after_val_iter

    def after_val_epoch(self, runner, metrics=None) -> None:
        self.val_seconds.append(time.perf_counter() - self._val_start)
        self.last_val_metrics = dict(metrics or {})
        self.flat['val'] = self._sums[0] / max(self._sums[1], 1)

    def after_test_epoch(self, runner, metrics=None) -> None:
        self.flat['test'] = self._sums[0] / max(self._sums[1], 1)


def flat_ground_mae(dataset) -> float:
    """MAE of predicting height 0 everywhere, pooled over the valid GT cells of ``dataset``."""
    errors, count = 0.0, 0
    for index in range(len(dataset)):
        height_map = dataset[index]['data_samples'].gt_height_map
        mask = height_map.mask.numpy() > 0.5
        errors += float(np.abs(height_map.height.numpy()[mask]).sum())
        count += int(mask.sum())
    return errors / max(count, 1)


def split_summary(metrics: dict, dataset, flat: Optional[float] = None) -> dict:
    """The summary figures of one evaluated split (``flat``: its flat-ground MAE when known,
    else computed from ``dataset``)."""
    flat = flat_ground_mae(dataset) if flat is None else flat
    summary = {key: float(metrics[f'openlane/{key}']) for key in SUMMARY_KEYS}
    mae = float(metrics['height_map/MAE'])
    summary.update(height_mae=mae, height_rmse=float(metrics['height_map/RMSE']),
                   flat_ground_height_mae=flat, height_to_flat_ratio=mae / max(flat, 1e-9),
                   frames=len(dataset))
    return summary


def run(args: argparse.Namespace) -> dict:
    """The whole demo for the arguments of ``tools/run_demo.py``; returns the summary."""
    ensure_dataset(args)
    cfg = load_config(argparse.Namespace(config=args.config, launcher='none', local_rank=0,
                                         cfg_options=args.cfg_options, work_dir=args.work_dir,
                                         data_root=args.data_root))
    if not args.no_shifted:
        point_test_at_split(cfg, SHIFTED_SPLIT)
    options = parse_cfg_options(args.cfg_options) or {}
    batch = int(cfg.train_dataloader.batch_size)
    if args.time_budget is not None:
        extra = 0
        if not args.no_shifted:
            with open(shifted_list(args.data_root)) as handle:
                extra = sum(1 for line in handle if line.strip())
        a, b, c = BUDGET_MARGIN
        apply_time_budget(cfg, args.run_start + args.time_budget, extra,
                          margin=a + b * args.time_budget + c * getattr(args, 'import_seconds', 0))
        source = f'sized to --time-budget {args.time_budget:.0f} s'
        train_frames = None
    elif args.schedule is not None:
        train_frames = apply_fixed_schedule(cfg, *args.schedule, options)
        source = f'--schedule {args.schedule[0]}x{args.schedule[1]}'
    else:
        train_frames = None
        source = "the config's"
    runner = Runner.from_cfg(cfg)
    record = DemoRecordHook()
    runner.register_hook(record)
    start = time.time()
    runner.train()
    train_seconds = time.time() - start
    by_iter = args.time_budget is not None
    validations = len(record.val_seconds)  # mmengine's loops validate after the last epoch
    metrics = record.last_val_metrics or runner.val_loop.run()
    splits = dict(validation=split_summary(metrics, runner.val_dataloader.dataset,
                                           record.flat.get('val')))
    if not args.no_shifted:
        shifted = runner.test_loop.run()
        splits[SHIFTED_SPLIT] = split_summary(shifted, runner.test_dataloader.dataset,
                                              record.flat.get('test'))
    loader = runner.train_dataloader
    schedule = dict(source=source, batch_size=batch, total_iters=record.iterations,
                    train_frames=train_frames or len(loader.dataset),
                    validations=validations, val_seconds=record.val_seconds[:validations],
                    budget_seconds=args.time_budget)
    if by_iter:
        hook = next(h for h in runner.hooks if isinstance(h, TimeBudgetHook))
        schedule.update(iters_per_pass=runner.train_loop.val_interval,
                        warmup_iters=hook.warmup_length, seconds_per_iter=hook.seconds_per_iter,
                        passes=record.iterations * batch / schedule['train_frames'])
        checkpoint = osp.join(cfg.work_dir, f'iter_{runner.iter}.pth')
    else:
        warmup = _warmup(cfg)
        schedule.update(max_epochs=int(cfg.train_cfg.max_epochs), iters_per_epoch=len(loader),
                        frames_per_epoch=len(loader.dataset),
                        warmup_iters=int(warmup['end']) if warmup else 0,
                        epoch_seconds=record.epoch_seconds,
                        seconds_per_iter=sum(record.epoch_seconds) / max(record.iterations, 1))
        checkpoint = osp.join(cfg.work_dir, f'epoch_{cfg.train_cfg.max_epochs}.pth')
    summary = dict(splits['validation'], splits=splits, schedule=schedule,
                   train_style=args.train_style, train_seconds=train_seconds,
                   checkpoint=checkpoint, work_dir=cfg.work_dir)
    summary['total_seconds'] = time.time() - args.run_start
    if args.time_budget is not None:
        schedule['budget_used'] = summary['total_seconds'] / args.time_budget
    with open(osp.join(cfg.work_dir, 'summary.json'), 'w') as handle:
        json.dump(summary, handle, indent=2)
    print_summary(summary)
    print(f'==> wrote {osp.join(cfg.work_dir, "summary.json")}')
    return summary


def _cell(value) -> str:
    if value is None:
        return '-'
    return f'{value:.4f}' if isinstance(value, float) else str(value)


def print_summary(summary: dict) -> None:
    """The per-split table, the schedule that ran and the time it took."""
    splits, sched = summary['splits'], summary['schedule']
    print('\n==> HSDF-Lane CPU demo on the synthetic OpenLane set')
    print(f'  {"":<24}' + ''.join(f'{name:>20}' for name in splits))
    for key, label in TABLE_ROWS:
        print(f'  {label:<24}' + ''.join(f'{_cell(splits[n].get(key)):>20}' for n in splits))
    if 'passes' in sched:
        shape = (f'{sched["total_iters"]} iterations of batch {sched["batch_size"]} '
                 f'({sched["passes"]:.2f} passes over the {sched["train_frames"]} training '
                 f'frames), cosine over the budget')
    else:
        shape = (f'{sched["max_epochs"]} epochs x {sched["iters_per_epoch"]} iterations = '
                 f'{sched["total_iters"]} iterations, {sched["frames_per_epoch"]} of '
                 f'{sched["train_frames"]} training frames per epoch')
    print(f'  schedule ({sched["source"]}): {shape}, warm-up {sched["warmup_iters"]} '
          f'iterations, {sched["validations"]} validations')
    text = (f'  s/iteration {_cell(sched["seconds_per_iter"])}; train seconds '
            f'{summary["train_seconds"]:.1f}; whole run {summary["total_seconds"]:.1f} s')
    if sched['budget_seconds'] is not None:
        text += (f' of the {sched["budget_seconds"]:.0f} s budget '
                 f'({100 * sched["budget_used"]:.1f} % used)')
    print(text)
    print(f'  checkpoint {summary["checkpoint"]}')
