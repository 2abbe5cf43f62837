# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The README main job: generate the synthetic set if missing, train on the CPU, evaluate.

Steps: (1) make ``data/synthetic_openlane`` with the synthetic generator unless it exists, and
its style-shifted validation split ``validation_shifted`` unless it exists (``--no-shifted``
skips it); (2) with ``--time-budget``, calibrate (time a few training iterations and validation
batches) and size the schedule to the budget; (3) train the CPU demo config with the mmengine
Runner (progress in the log, validation after every epoch for the learning curve); (4) score
the final checkpoint on the validation split (its last in-loop validation) and on the shifted
split (the Runner's test loop) with the OpenLane metric (official mode) and the height-map
metric; (5) compare each with the flat-ground baseline (every height 0); (6) print a summary
table and write ``<work_dir>/summary.json``.

Usage:
    python tools/run_demo.py [--config CONFIG] [--work-dir DIR] [--data-root DIR]
        [--time-budget 15m | --schedule 5x171] [--train-style varied] [--no-shifted]
        [--cfg-options KEY=VALUE ...]

``--data-root`` is where the set is generated and what every loader and metric reads;
``--train-style`` generates the training split in another style or style mixture (its own
default data root, recorded in the root's ``synthetic_styles.json``);
``--time-budget``, ``--schedule`` (a planned schedule replayed without calibrating) and the
shifted split: docs/cpu_demo.md.
"""
import argparse
import copy
import json
import os
import os.path as osp
import sys
import time

REPO_ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
for _path in (REPO_ROOT, osp.join(REPO_ROOT, 'tools')):
    if _path not in sys.path:
        sys.path.insert(0, _path)

DEFAULT_CONFIG = 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'
SHIFTED_SPLIT = 'validation_shifted'
SHIFTED_IMAGE_SIZE = (720, 480)
SUMMARY_KEYS = ('F1', 'recall', 'precision', 'category_accuracy', 'x_error_close',
                'x_error_far', 'z_error_close', 'z_error_far')


def _duration(text: str) -> float:
    from demo_budget import parse_duration
    try:
        return parse_duration(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _epochs_by_iters(text: str) -> tuple:
    epochs, _, iters = text.lower().partition('x')
    if not (epochs.isdigit() and iters.isdigit() and int(epochs) > 0 and int(iters) > 0):
        raise argparse.ArgumentTypeError(f'{text!r} is not EPOCHSxITERS such as 5x171')
    return int(epochs), int(iters)


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--config', default=DEFAULT_CONFIG)
    parser.add_argument('--work-dir', default='work_dirs/demo_synthetic')
    parser.add_argument('--data-root', default=None,
                        help='where the set is generated and read (default: '
                        'data/synthetic_openlane, with --train-style S other than default '
                        'data/synthetic_openlane_S)')
    parser.add_argument('--train-style', default='default',
                        help='scene style or mixture of the generated training split (varied: '
                        'segments of the default and the widened style in turn, '
                        'docs/cpu_demo.md); the validation splits keep theirs')
    parser.add_argument('--num-train', type=int, default=800)
    parser.add_argument('--num-val', type=int, default=100)
    parser.add_argument('--num-shifted', type=int, default=None,
                        help='frames of the shifted validation split (default: --num-val)')
    parser.add_argument('--no-shifted', action='store_true',
                        help=f'neither generate nor evaluate the {SHIFTED_SPLIT} split')
    parser.add_argument('--image-size', type=int, nargs=2, default=(480, 320),
                        metavar=('W', 'H'))
    parser.add_argument('--shifted-image-size', type=int, nargs=2, default=SHIFTED_IMAGE_SIZE,
                        metavar=('W', 'H'), help='image size of the shifted split')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--workers', type=int, default=2,
                        help='generator processes (0: in this process)')
    parser.add_argument('--time-budget', type=_duration, metavar='DURATION',
                        help='wall-clock budget of this whole run (90s, 15m, 1h or seconds): '
                        'the schedule (epochs, iterations per epoch) is sized to it after a '
                        'short calibration; default: the config\'s schedule')
    parser.add_argument('--schedule', type=_epochs_by_iters, metavar='EPOCHSxITERS',
                        help='run this schedule as --time-budget would apply it (e.g. 5x171 '
                        'from another run\'s summary.json), without calibrating: to compare '
                        'two settings at the same schedule')
    parser.add_argument('--calibration-iters', type=int, default=5,
                        help='timed training iterations of the calibration (after 1 warm-up)')
    parser.add_argument('--cfg-options', nargs='+', metavar='KEY=VALUE',
                        help='override settings in the config')
    args = parser.parse_args(argv)
    if args.schedule is not None and args.time_budget is not None:
        parser.error('--schedule and --time-budget exclude each other')
    if args.calibration_iters < 1:
        parser.error('--calibration-iters must be >= 1')
    if args.num_shifted is None:
        args.num_shifted = args.num_val
    from projects.HSDF_Lane.synthetic_openlane import style_mixture
    try:
        style_mixture(args.train_style)
    except ValueError as error:
        parser.error(f'--train-style: {error}')
    if args.data_root is None:
        args.data_root = 'data/synthetic_openlane' + (
            '' if args.train_style == 'default' else f'_{args.train_style}')
    return args


def ensure_dataset(args: argparse.Namespace) -> None:
    """Generate the synthetic set unless both splits are already there, then the shifted
    validation split unless it is there (or ``--no-shifted``)."""
    from projects.HSDF_Lane.synthetic_openlane import (generate_synthetic_openlane,
                                                       record_styles, style_config,
                                                       style_mixture)
    marker = osp.join(args.data_root, 'lane3d_1000', 'validation')
    if osp.isdir(marker) and osp.isdir(osp.join(args.data_root, 'lane3d_1000', 'training')):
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
    if args.no_shifted:
        return
    if osp.isfile(shifted_list(args.data_root)):
        print(f'==> using the {SHIFTED_SPLIT} split in {args.data_root}')
        return
    print(f'==> generating the {SHIFTED_SPLIT} split (style "shifted") into {args.data_root}')
    generate_synthetic_openlane(args.data_root, 0, args.num_shifted, seed=args.seed,
                                image_size=tuple(args.shifted_image_size), workers=args.workers,
                                scene_config=style_config('shifted'), val_split=SHIFTED_SPLIT)
    record_styles(args.data_root, {SHIFTED_SPLIT: 'shifted'})


def check_train_style(data_root: str, train_style: str) -> None:
    """Refuse an existing set whose training split has another style than ``--train-style``
    (its style record, ``styles.py:STYLE_RECORD``; a set without one was made with the
    default style)."""
    from projects.HSDF_Lane.synthetic_openlane.styles import (STYLE_RECORD,
                                                              recorded_styles)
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


def point_test_at_split(cfg, split: str) -> None:
    """Make the test loop evaluate ``split``: the validation loader reading the split's frame
    list (``lane3d_1000/test/<split>.txt``; OpenLaneDataset takes the frames of a list, their
    images, JSONs and ``heightmap_<split>/`` maps from the paths it names) and the validation
    metrics with the split's scenario lists (GT comes with the samples)."""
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


def flat_ground_mae(dataset) -> float:
    """MAE of predicting height 0 everywhere, pooled over the valid GT cells of ``dataset``."""
    import numpy as np
    errors, count = 0.0, 0
    for index in range(len(dataset)):
        sample = dataset[index]['data_samples']
        height = sample.gt_height_map.height.numpy()
        mask = sample.gt_height_map.mask.numpy() > 0.5
        errors += float(np.abs(height[mask]).sum())
        count += int(mask.sum())
    return errors / max(count, 1)


def split_summary(metrics: dict, dataset) -> dict:
    """The summary figures of one evaluated split."""
    flat = flat_ground_mae(dataset)
    summary = {key: float(metrics[f'openlane/{key}']) for key in SUMMARY_KEYS}
    summary.update(height_mae=float(metrics['height_map/MAE']),
                   height_rmse=float(metrics['height_map/RMSE']),
                   flat_ground_height_mae=flat,
                   height_to_flat_ratio=float(metrics['height_map/MAE']) / max(flat, 1e-9),
                   frames=len(dataset))
    return summary


def size_schedule(cfg, args, run_start: float, options: dict) -> dict:
    """Calibrate, plan the schedule that fits what is left of the budget and apply it."""
    from demo_budget import plan_schedule, safety_margin
    from demo_calibration import apply_schedule, calibrate, run_costs, warmup_scheduler
    used = time.perf_counter() - run_start
    if used >= args.time_budget:
        raise SystemExit(f'run_demo.py: --time-budget {args.time_budget:.0f} s was used up '
                         f'({used:.0f} s) before the calibration (dataset generation, imports)')
    print(f'==> --time-budget {args.time_budget:.0f} s: calibrating ({args.calibration_iters} '
          'training iterations after 1 warm-up, 2 validation batches)')
    calibration = calibrate(cfg, iters=args.calibration_iters, seed=cfg.get('randomness',
                                                                              {}).get('seed'))
    costs = run_costs(calibration, calibration.val_frames,
                      0 if args.no_shifted else count_lines(shifted_list(args.data_root)))
    batch = calibration.batch_size
    warmup = warmup_scheduler(cfg)
    elapsed = time.perf_counter() - run_start
    try:
        schedule = plan_schedule(args.time_budget - elapsed, costs, calibration.train_frames,
                                 batch, int(cfg.train_cfg.get('val_interval', 1)),
                                 int(warmup.get('end', 0)) if warmup else 0,
                                 margin_seconds=safety_margin(args.time_budget))
    except ValueError as error:
        raise SystemExit(f'run_demo.py: {error}') from None
    apply_schedule(cfg, schedule, calibration.train_frames, options)
    print(f'==> calibrated {costs.seconds_per_iter:.3f} s/iteration, '
          f'{costs.validation_seconds:.1f} s/validation; {elapsed:.0f} s used, schedule: '
          f'{schedule.max_epochs} epochs x {schedule.iters_per_epoch} iterations '
          f'({schedule.frames_per_epoch} frames/epoch), predicted training '
          f'{schedule.predicted_train_seconds:.0f} s')
    return dict(plan=schedule.as_dict(), costs=costs.__dict__, calibration=calibration.as_dict(),
                elapsed_before_training=elapsed)


def apply_fixed_schedule(cfg, epochs_by_iters: tuple, options: dict) -> None:
    """Apply ``--schedule``: the epochs and iterations per epoch (frames spread over the
    training set) and the scaled warm-up, as a budget's plan would be applied."""
    from mmdet3d.registry import DATASETS

    from demo_budget import BudgetSchedule, scaled_warmup
    from demo_calibration import apply_schedule, warmup_scheduler
    epochs, iters = epochs_by_iters
    train_frames = len(DATASETS.build(copy.deepcopy(cfg.train_dataloader.dataset)))
    batch = int(cfg.train_dataloader.batch_size)
    if iters * batch > train_frames:
        raise SystemExit(f'run_demo.py: --schedule {epochs}x{iters}: {iters} iterations of '
                         f'batch {batch} need more than the {train_frames} training frames')
    warmup = warmup_scheduler(cfg)
    schedule = BudgetSchedule(
        max_epochs=epochs, iters_per_epoch=iters, frames_per_epoch=iters * batch,
        total_iters=epochs * iters,
        warmup_iters=scaled_warmup(epochs * iters, int(warmup.get('end', 0)) if warmup else 0),
        validations=epochs // int(cfg.train_cfg.get('val_interval', 1)),
        predicted_iteration_seconds=0.0, predicted_train_seconds=0.0, predicted_seconds=0.0,
        available_seconds=0.0)
    apply_schedule(cfg, schedule, train_frames, options)


def count_lines(path: str) -> int:
    with open(path) as handle:
        return sum(1 for line in handle if line.strip())


def main(argv=None) -> None:
    run_start = time.perf_counter()
    args = parse_args(argv)
    os.chdir(REPO_ROOT)
    ensure_dataset(args)
    from mmengine.runner import Runner
    from demo_calibration import RunTimingHook
    from demo_report import print_summary, schedule_summary
    from lane_tool_common import load_config, parse_cfg_options
    cfg = load_config(argparse.Namespace(config=args.config, launcher='none', local_rank=0,
                                         cfg_options=args.cfg_options, work_dir=args.work_dir,
                                         data_root=args.data_root))
    if not args.no_shifted:
        point_test_at_split(cfg, SHIFTED_SPLIT)
    budget = None
    if args.time_budget is not None:
        budget = size_schedule(cfg, args, run_start, parse_cfg_options(args.cfg_options) or {})
    elif args.schedule is not None:
        apply_fixed_schedule(cfg, args.schedule, parse_cfg_options(args.cfg_options) or {})
    runner = Runner.from_cfg(cfg)
    timing = RunTimingHook()
    runner.register_hook(timing)
    start = time.perf_counter()
    runner.train()
    train_seconds = time.perf_counter() - start
    checkpoint = osp.join(cfg.work_dir, f'epoch_{cfg.train_cfg.max_epochs}.pth')
    # mmengine's epoch loop validates after the last epoch: those are the final checkpoint's
    # metrics (evaluated again only when no validation ran).
    metrics = timing.last_val_metrics or runner.val_loop.run()
    validations = len(timing.val_seconds)
    splits = dict(validation=split_summary(metrics, runner.val_dataloader.dataset))
    if not args.no_shifted:
        splits[SHIFTED_SPLIT] = split_summary(runner.test_loop.run(),
                                              runner.test_dataloader.dataset)
    summary = dict(splits['validation'])
    schedule = schedule_summary(cfg, runner, timing, validations, budget, args.time_budget,
                                train_seconds)
    if args.schedule is not None:
        schedule['source'] = 'schedule'
    summary.update(splits=splits,
                   schedule=schedule,
                   train_style=args.train_style,
                   train_seconds=train_seconds,
                   total_seconds=time.perf_counter() - run_start,
                   checkpoint=checkpoint,
                   work_dir=cfg.work_dir)
    with open(osp.join(cfg.work_dir, 'summary.json'), 'w') as handle:
        json.dump(summary, handle, indent=2)
    print_summary(summary)
    print(f'==> wrote {osp.join(cfg.work_dir, "summary.json")}')


if __name__ == '__main__':
    main()
