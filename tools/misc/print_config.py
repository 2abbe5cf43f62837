# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Print the whole config (after ``_base_`` inheritance, ``--cfg-options`` and ``--data-root``).

The config is loaded as tools/train.py loads it (``hsdf_lane_core/tool_config.py:load_config``):
the overrides, then the data root in every loader and metric, a changed ``train_cfg.max_epochs``
carried into the epoch-based schedulers and ``persistent_workers=False`` where
``num_workers=0``; no launcher and no work dir are added.

Usage:
    python tools/misc/print_config.py CONFIG [--cfg-options key=value ...] [--data-root DIR]
        [--save-path FILE]
"""
import argparse
import os.path as osp


from projects.HSDF_Lane.hsdf_lane_core.tool_config import add_config_args, load_config


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='Print the whole config')
    parser.add_argument('config', help='config file path')
    add_config_args(parser)
    parser.add_argument('--save-path', help='also write the merged config to this file '
                        '(.py, .json or .yaml)')
    return parser.parse_args(argv)


def main(argv=None):
    """Print (and optionally save) the config; return it (an mmengine ``Config``)."""
    args = parse_args(argv)
    if not osp.isfile(args.config):
        raise SystemExit(f'error: config file {args.config} does not exist')
    cfg = load_config(args)
    print(f'Config:\n{cfg.pretty_text}')
    if args.save_path:
        cfg.dump(args.save_path)
        print(f'saved the config to {args.save_path}')
    return cfg


if __name__ == '__main__':
    main()
