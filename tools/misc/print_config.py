# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Print the whole config (after ``_base_`` inheritance and ``--cfg-options``), as mmdet3d does.

Usage:
    python tools/misc/print_config.py CONFIG [--cfg-options key=value ...] [--save-path FILE]
"""
import argparse
import os.path as osp
import sys

REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
if REPO_ROOT not in sys.path:
    sys.path.insert(0, REPO_ROOT)

from mmengine.config import Config, DictAction  # noqa: E402


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='Print the whole config')
    parser.add_argument('config', help='config file path')
    parser.add_argument('--cfg-options', nargs='+', action=DictAction,
                        help='override settings in the config, key=value')
    parser.add_argument('--save-path', help='also write the merged config to this file '
                        '(.py, .json or .yaml)')
    return parser.parse_args(argv)


def main(argv=None) -> Config:
    args = parse_args(argv)
    if not osp.isfile(args.config):
        raise SystemExit(f'error: config file {args.config} does not exist')
    cfg = Config.fromfile(args.config)
    if args.cfg_options:
        cfg.merge_from_dict(args.cfg_options)
    print(f'Config:\n{cfg.pretty_text}')
    if args.save_path:
        cfg.dump(args.save_path)
        print(f'saved the config to {args.save_path}')
    return cfg


if __name__ == '__main__':
    main()
