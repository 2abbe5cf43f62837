# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The README main job: generate the synthetic set if missing, train on the CPU, evaluate.

The steps are :func:`projects.HSDF_Lane.hsdf_lane.apis.cpu_demo.run` (docs/cpu_demo.md): the set
and its style-shifted validation split ``validation_shifted`` (unless ``--no-shifted``), the
training (the config's schedule, ``--schedule EPOCHSxITERS``, or ``--time-budget``: an
iteration-based schedule stopped at the budget's end with the learning rate annealed over it), the
evaluation of both splits beside the flat-ground baseline, a table and
``<work_dir>/summary.json``.

Usage:
    python tools/run_demo.py [--config CONFIG] [--work-dir DIR] [--data-root DIR]
        [--time-budget 15m | --schedule 5x171] [--train-style varied] [--no-shifted]
        [--cfg-options KEY=VALUE ...]
"""
import argparse
import os
import os.path as osp
import re
import time

REPO_ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
DEFAULT_CONFIG = 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'
_DURATION = re.compile(r'^\s*(\d+(?:\.\d*)?|\.\d+)\s*([smh]?)\s*$', re.IGNORECASE)


def duration(text: str) -> float:
    """Seconds of ``90``, ``90s``, ``15m`` or ``1.5h`` (argparse type of ``--time-budget``)."""
    match = _DURATION.match(text)
    seconds = float(match.group(1)) * {'': 1, 's': 1, 'm': 60, 'h': 3600}[
        match.group(2).lower()] if match else 0.0
    if seconds <= 0:
        raise argparse.ArgumentTypeError(f'{text!r} is not a duration such as 90s, 15m, 1h or '
                                         'a positive number of seconds')
    return seconds


def epochs_by_iters(text: str) -> tuple:
    """``(epochs, iterations per epoch)`` of ``5x171`` (argparse type of ``--schedule``)."""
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
                        help='neither generate nor evaluate the validation_shifted split')
    parser.add_argument('--image-size', type=int, nargs=2, default=(480, 320),
                        metavar=('W', 'H'))
    parser.add_argument('--shifted-image-size', type=int, nargs=2, default=(720, 480),
                        metavar=('W', 'H'), help='image size of the shifted split')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--workers', type=int, default=2,
                        help='generator processes (0: in this process)')
    parser.add_argument('--time-budget', type=duration, metavar='DURATION',
                        help='wall-clock budget of this whole run (90s, 15m, 1h or seconds): '
                        'training stops when what is left is what the final evaluations need, '
                        'the learning rate annealed over the budget; default: the config\'s '
                        'schedule')
    parser.add_argument('--schedule', type=epochs_by_iters, metavar='EPOCHSxITERS',
                        help='EPOCHS epochs of ITERS iterations each (frames spread over the '
                        'training set), e.g. 5x171: two settings at the same schedule')
    parser.add_argument('--cfg-options', nargs='+', metavar='KEY=VALUE',
                        help='override settings in the config')
    args = parser.parse_args(argv)
    if args.schedule is not None and args.time_budget is not None:
        parser.error('--schedule and --time-budget exclude each other')
    if args.num_shifted is None:
        args.num_shifted = args.num_val
    if args.data_root is None:
        args.data_root = 'data/synthetic_openlane' + (
            '' if args.train_style == 'default' else f'_{args.train_style}')
    return args


def main(argv=None) -> dict:
    run_start = time.time()  # the budget counts from here: generation, imports, training
    args = parse_args(argv)
    args.run_start = run_start
    os.chdir(REPO_ROOT)
    from projects.HSDF_Lane.hsdf_lane.apis.cpu_demo import run
    args.import_seconds = time.time() - run_start  # torch, mmengine, the plugin
    return run(args)


if __name__ == '__main__':
    main()
