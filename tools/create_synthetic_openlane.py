# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Generate a synthetic OpenLane-format dataset (images, 3D lanes, height maps, case lists).

Usage:
    python tools/create_synthetic_openlane.py --out-dir data/synthetic_openlane \\
        --num-train 400 --num-val 100 --seed 0 [--image-size 960 640] [--workers 2] \\
        [--frames-per-segment 5] [--style shifted] [--train-style varied] \\
        [--scene-config harder.json] \\
        [--set tight_curve_probability=0.8 weather_ranges.night.ambient=(0.02,0.06)]
    # only a style-shifted validation split, added to an existing root:
    python tools/create_synthetic_openlane.py --out-dir data/synthetic_openlane \\
        --num-train 0 --num-val 100 --style shifted --split-name validation_shifted \\
        --image-size 720 480

The layout is OpenLane's (``images/``, ``lane3d_1000/``, ``lane3d_1000/test/1000_<case>.txt``,
``lane3d_1000/test/validation.txt``) plus ``heightmap_<split>/``; ``--split-name`` writes the
validation frames under another split name with its own list files
(``lane3d_1000/test/<name>.txt``, ``lane3d_1000/test/<name>/1000_<case>.txt``). ``--style``
starts from a named set of overrides (``default``, ``shifted``, ``widened``); ``--train-style``
gives the training split another style or a mixture (``varied``: segments drawn from
``default`` and ``widened`` in turn), ``--scene-config`` reads a
JSON object of ``SyntheticSceneConfig`` fields over it, ``--set`` overrides single fields after
that (dotted keys reach into dict fields); ``--show-config`` prints the resulting config and
exits. See docs/data_preparation.md.

An output root that already holds a set is checked against its record
(``synthetic_splits.json``, ``synthetic_styles.json``): the same set is left as it is (exit 0),
a split made otherwise, or files the record does not name, are refused with what differs;
``--overwrite`` empties the root first (everything in it). A split of a new name
(``--split-name``) is added beside the splits there.
"""
import argparse
import json
import os
import os.path as osp
import shutil


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description='Generate a synthetic OpenLane-format dataset')
    parser.add_argument('--out-dir', help='output root (required unless --show-config)')
    parser.add_argument('--num-train', type=int, default=0, help='training frames')
    parser.add_argument('--num-val', type=int, default=0, help='validation frames')
    parser.add_argument('--seed', type=int, default=0, help='dataset seed')
    parser.add_argument('--image-size',
                        type=int,
                        nargs=2,
                        default=(960, 640),
                        metavar=('W', 'H'),
                        help='image width and height (OpenLane: 1920 1280)')
    parser.add_argument('--workers',
                        type=int,
                        default=0,
                        help='worker processes (0: render in this process); the output does '
                        'not depend on it')
    parser.add_argument('--frames-per-segment',
                        type=int,
                        default=None,
                        help='consecutive frames per drive (default: the scene config)')
    parser.add_argument('--style',
                        choices=('default', 'shifted', 'widened'),
                        default='default',
                        help='named scene style the other options apply to (shifted: the '
                        'demo\'s second validation split, docs/data_preparation.md)')
    parser.add_argument('--train-style',
                        default=None,
                        help='style of the training split when it differs from --style: a '
                        'style or a mixture whose styles draw the segments in turn (varied: '
                        'default and widened, docs/data_preparation.md); --scene-config and '
                        '--set apply to each')
    parser.add_argument('--split-name',
                        default='validation',
                        help='name of the validation split (another name needs --num-train 0 '
                        'and writes only that split, e.g. validation_shifted)')
    parser.add_argument('--scene-config',
                        help='JSON file with SyntheticSceneConfig fields to override')
    parser.add_argument('--set',
                        nargs='+',
                        default=[],
                        metavar='KEY=VALUE',
                        help='override SyntheticSceneConfig fields, e.g. '
                        'speed_range=(10,30) weather_probabilities.fog=0.3')
    parser.add_argument('--show-config',
                        action='store_true',
                        help='print the scene config as JSON and exit')
    parser.add_argument('--overwrite',
                        action='store_true',
                        help='empty --out-dir first (everything in it), e.g. when it holds '
                        'another set')
    return parser


def main(argv=None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.out_dir is None and not args.show_config:
        parser.error('--out-dir is required')
    # the generator loads OpenCV (and dataclasses): imported after the arguments are read, so
    # --help answers at once
    from dataclasses import asdict

    from projects.HSDF_Lane.synthetic_openlane import (ExistingSetError, apply_config_options,
                                                       check_root, generate_synthetic_openlane,
                                                       planned_splits, record_styles,
                                                       style_config, style_mixture)
    if args.train_style is not None:
        try:
            style_mixture(args.train_style)
        except ValueError as error:
            parser.error(f'--train-style: {error}')
    if args.split_name != 'validation' and args.num_train:
        parser.error(f'--split-name {args.split_name} writes only a validation split: use '
                     '--num-train 0')
    # --style, then --scene-config, --frames-per-segment and --set; --train-style (a style or
    # a mixture) with the same options
    config_options = (args.scene_config, args.frames_per_segment, args.set)
    config = apply_config_options(style_config(args.style), *config_options)
    train_configs = ([apply_config_options(style, *config_options)
                      for style in style_mixture(args.train_style)]
                     if args.train_style else config)
    if args.show_config:
        print(json.dumps(asdict(config), indent=1, default=str))
        return
    options = dict(seed=args.seed, image_size=args.image_size, scene_config=train_configs,
                   val_split=args.split_name, val_scene_config=config)
    styles = {'training': args.train_style or args.style} if args.num_train else {}
    if args.num_val:
        styles[args.split_name] = args.style
    if args.overwrite and osp.isdir(args.out_dir):
        empty_root(args.out_dir)
    try:
        if check_root(args.out_dir, planned_splits(args.num_train, args.num_val, **options),
                      styles):
            print(f'{args.out_dir} already holds this set ({", ".join(styles)}): nothing to do')
            return
    except ExistingSetError as error:
        raise SystemExit(f'create_synthetic_openlane.py: {error}; choose another --out-dir or '
                         'pass --overwrite to empty it first') from None
    generate_synthetic_openlane(args.out_dir, args.num_train, args.num_val,
                                workers=args.workers, **options)
    record_styles(args.out_dir, styles)


def empty_root(root: str) -> None:
    """Remove everything in ``root`` (``--overwrite``)."""
    names = sorted(os.listdir(root))
    for name in names:
        path = osp.join(root, name)
        if osp.isdir(path) and not osp.islink(path):
            shutil.rmtree(path)
        else:
            os.remove(path)
    print(f'--overwrite: emptied {root} ({len(names)} entries: {", ".join(names)})')


if __name__ == '__main__':
    main()
