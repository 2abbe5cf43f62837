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
changes". The work is ``projects/HSDF_Lane/hsdf_lane/apis/style_factors.py``.

Example:
    python tools/analysis_tools/style_factors.py \\
        configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py \\
        work_dirs/demo_synthetic/epoch_5.pth --out work_dirs/demo_synthetic/factors.json
"""
import argparse
import json

from projects.HSDF_Lane.hsdf_lane_core.tool_config import add_common_args, load_config

#: the printed rows (``factor_overrides`` of ``hsdf_lane/apis/style_factors.py`` in this order;
#: named here so that ``--help`` needs no import of the generator)
ROWS = ('validation', 'surface', 'cross_section', 'lighting', 'camera', 'grades', 'image_size',
        'all')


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


def main(argv=None) -> None:
    args = parse_args(argv)
    # torch, mmengine, the plugin and the generator load after the arguments are read, so
    # --help answers at once
    from projects.HSDF_Lane.hsdf_lane.apis.style_factors import format_table, style_factors
    cfg = load_config(args)
    report = style_factors(cfg, args.checkpoint, args.factors, args.factor_root,
                           args.num_frames, args.image_size, args.shifted_image_size,
                           args.seed, args.workers)
    data_root, factor_root = report['data_root'], report['factor_root']
    splits, results = report['splits'], report['results']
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
