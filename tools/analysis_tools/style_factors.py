# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""What of the shifted style a checkpoint fails on: the validation drives, one factor changed.

The ``shifted`` scene style changes five groups of the generator's ranges at once
(``styles.py:SHIFTED_FACTORS``: road surface, cross-section, lighting, camera, grades) and the
image size. This tool generates, into a root of its own (``--factor-root``, by default the data
root's name with ``_factors``; never into the data root) and unless they are there, one split
per group: the **validation split's own drives** (drawn from its seeds, ``val_seed_split``) with
only that group's ranges changed, at the validation image size; ``image_size``, the same
drives in the default style at the shifted split's image size; and ``all``, the same drives in
the whole shifted style at the validation image size. Because the scenes are the validation
split's as far as the generator's draws line up, each row differs from the ``validation`` row
by its factor, not by other roads. The checkpoint is then evaluated on the validation split and
on each factor split through the config's test loop, as the main job evaluates
``validation_shifted``: OpenLane F1 and x/z errors, height MAE against flat ground, and the
slope of predicted on GT height per forward range. docs/cpu_demo.md, "What the shifted split
changes".

Example:
    python tools/analysis_tools/style_factors.py \\
        configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py \\
        work_dirs/demo_synthetic/epoch_5.pth --out work_dirs/demo_synthetic/factors.json
"""
import argparse
import copy
import json
import os.path as osp

from projects.HSDF_Lane.hsdf_lane_core.tool_config import add_common_args, load_config

#: the rows beside one per factor group: the validation split itself, the image size alone,
#: the whole shifted style
VALIDATION, IMAGE_SIZE, ALL = 'validation', 'image_size', 'all'
SPLIT_PREFIX = 'factor_'
#: the printed rows (``factor_overrides`` in this order; named here so that ``--help`` needs
#: no import of the generator)
ROWS = (VALIDATION, 'surface', 'cross_section', 'lighting', 'camera', 'grades', IMAGE_SIZE, ALL)
RANGE_BINS = (3.0, 20.0, 40.0, 60.0, 80.0, 103.0)
COLUMNS = (('F1', 'F1', '{:.3f}'), ('recall', 'recall', '{:.3f}'),
           ('precision', 'precision', '{:.3f}'), ('x close', 'x_error_close', '{:.3f}'),
           ('x far', 'x_error_far', '{:.3f}'), ('z close', 'z_error_close', '{:.3f}'),
           ('z far', 'z_error_far', '{:.3f}'), ('MAE', 'height_mae', '{:.3f}'),
           ('flat', 'flat_ground_height_mae', '{:.3f}'), ('MAE/flat', 'height_to_flat_ratio',
                                                          '{:.2f}'))


def factor_overrides() -> dict:
    """name -> the scene-config overrides of its split (None: the validation split as it is),
    in the printed order."""
    from projects.HSDF_Lane.synthetic_openlane.styles import (SCENE_STYLES,
                                                              SHIFTED_FACTORS)
    splits = {VALIDATION: None}
    splits.update(SHIFTED_FACTORS)
    splits[IMAGE_SIZE] = {}
    splits[ALL] = SCENE_STYLES['shifted']
    return splits


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('config', help='config file')
    parser.add_argument('checkpoint', help='checkpoint file')
    parser.add_argument('--factors', nargs='+', choices=ROWS, default=list(ROWS),
                        help='splits to evaluate (default: all of them)')
    parser.add_argument('--num-frames', type=int, default=100,
                        help='frames per factor split: those of the first validation drives '
                        '(the demo\'s validation split has 100)')
    parser.add_argument('--image-size', type=int, nargs=2, default=(480, 320),
                        metavar=('W', 'H'), help='image size of the factor splits (the '
                        'validation split\'s)')
    parser.add_argument('--shifted-image-size', type=int, nargs=2, default=(720, 480),
                        metavar=('W', 'H'), help='image size of the image_size split (the '
                        'shifted split\'s)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--workers', type=int, default=2, help='generator processes')
    parser.add_argument('--factor-root', help='root of the factor splits (default: the data '
                        'root followed by "_factors"); the data root is only read')
    parser.add_argument('--out', metavar='FILE.json', help='also write the figures as JSON')
    add_common_args(parser)
    args = parser.parse_args(argv)
    if args.num_frames < 1:
        parser.error('--num-frames must be >= 1')
    return args


def ensure_split(factor_root: str, name: str, overrides: dict, args: argparse.Namespace) -> str:
    """Generate the split of factor ``name`` into ``factor_root`` unless it is there, made the
    same way (the root's split record; a split made otherwise is refused). Returns its name."""
    from projects.HSDF_Lane.synthetic_openlane import (ExistingSetError, SyntheticSceneConfig,
                                                       apply_overrides, check_root,
                                                       generate_synthetic_openlane,
                                                       planned_splits)
    split = SPLIT_PREFIX + name
    options = dict(seed=args.seed,
                   image_size=tuple(args.shifted_image_size if name == IMAGE_SIZE else
                                    args.image_size),
                   scene_config=apply_overrides(SyntheticSceneConfig(), overrides),
                   val_split=split, val_seed_split=VALIDATION)
    try:
        there = check_root(factor_root, planned_splits(0, args.num_frames, **options))
    except ExistingSetError as error:
        raise SystemExit(f'style_factors.py: {error}; pass the same --num-frames/--image-size/'
                         '--seed or another --factor-root')
    if there:
        print(f'==> using {split} in {factor_root}')
        return split
    print(f'==> generating {split} ({args.num_frames} frames) into {factor_root}')
    generate_synthetic_openlane(factor_root, 0, args.num_frames, workers=args.workers,
                                progress=False, **options)
    return split


def point_at_root(cfg, root: str) -> None:
    """Make the test loader and the OpenLane metrics read ``root`` (a factor split's)."""
    cfg.test_dataloader.dataset['data_root'] = root
    for metric in cfg.test_evaluator:
        if 'data_root' in metric:
            metric['data_root'] = root


def evaluate_split(args: argparse.Namespace, split: str, factor_root: str) -> dict:
    """The main job's summary figures of the checkpoint on ``split`` (the validation split of
    the data root, or a split of ``factor_root``), plus per-range slopes."""
    from mmengine.runner import Runner
    from projects.HSDF_Lane.hsdf_lane.apis.cpu_demo import point_test_at_split, split_summary
    cfg = load_config(args)
    cfg.load_from = args.checkpoint
    if split == VALIDATION:
        cfg.test_dataloader = copy.deepcopy(cfg.val_dataloader)
        cfg.test_evaluator = copy.deepcopy(cfg.val_evaluator)
    else:
        point_test_at_split(cfg, split)
    evaluators = [metric for metric in copy.deepcopy(cfg.test_evaluator)
                  if metric.get('type') != 'HeightMapMetric']
    cfg.test_evaluator = evaluators
    if split != VALIDATION:
        point_at_root(cfg, factor_root)
    evaluators.append(dict(type='HeightMapMetric', bev_grid=dict(cfg.model.bev_grid),
                           range_bins=list(RANGE_BINS), prefix='height_map'))
    cfg.test_evaluator = evaluators
    visualization = cfg.get('default_hooks', {}).get('visualization')
    if visualization is not None:
        visualization['draw'] = False
    runner = Runner.from_cfg(cfg)
    metrics = runner.test()
    summary = split_summary(metrics, runner.test_dataloader.dataset)
    summary['slopes'] = {
        f'{a:g}-{b:g}': metrics[f'height_map/range_{a:g}-{b:g}/slope']
        for a, b in zip(RANGE_BINS[:-1], RANGE_BINS[1:])}
    return summary


def format_table(results: dict) -> str:
    """One row per split: the :data:`COLUMNS` and the per-range slopes."""
    bins = list(next(iter(results.values()))['slopes'])
    header = f'{"split":<15}' + ''.join(f'{h:>10}' for h, _, _ in COLUMNS)
    header += '  slopes ' + ' / '.join(bins) + ' m'
    lines = [header]
    for name, row in results.items():
        cells = ''.join(f'{fmt.format(row[key]):>10}' for _, key, fmt in COLUMNS)
        slopes = ' / '.join(f'{row["slopes"][b]:.2f}' for b in bins)
        lines.append(f'{name:<15}{cells}  {slopes}')
    return '\n'.join(lines)


def main(argv=None) -> None:
    args = parse_args(argv)
    cfg = load_config(args)
    data_root = cfg.val_dataloader.dataset.get('data_root') or cfg.get('data_root', '')
    factor_root = args.factor_root or data_root.rstrip('/\\') + '_factors'
    if osp.abspath(factor_root) == osp.abspath(data_root):
        raise SystemExit('style_factors.py: --factor-root must not be the data root '
                         f'{data_root} (the tool never writes into a set it did not make)')
    overrides = factor_overrides()
    splits = {name: VALIDATION if overrides[name] is None else
              ensure_split(factor_root, name, overrides[name], args) for name in args.factors}
    results = {name: evaluate_split(args, split, factor_root) for name, split in splits.items()}
    print(f'Checkpoint {args.checkpoint} on the validation split of {data_root} and its factor '
          f'splits in {factor_root} ({args.num_frames} frames each; {args.image_size[0]} x '
          f'{args.image_size[1]}, image_size {args.shifted_image_size[0]} x '
          f'{args.shifted_image_size[1]}):')
    print(format_table(results))
    if args.out:
        with open(args.out, 'w') as handle:
            json.dump(dict(config=args.config, checkpoint=args.checkpoint, data_root=data_root,
                           factor_root=factor_root,
                           splits={name: dict(split=splits[name], **results[name])
                                   for name in results}), handle, indent=2)
        print(f'wrote {args.out}')


if __name__ == '__main__':
    main()
