# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Test (evaluate) a checkpoint (mmdet3d-style entry point).

Examples:
    python tools/test.py CONFIG work_dirs/xxx/epoch_24.pth
    bash tools/dist_test.sh CONFIG CHECKPOINT 8
    python tools/test.py CONFIG CKPT --cfg-options test_evaluator.format_only=True \
        test_evaluator.outfile_prefix=work_dirs/predictions   # official prediction JSONs
"""
import argparse

from lane_tool_common import add_common_args, load_config
from mmengine.runner import Runner


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='Test (and evaluate) a 3D lane detector')
    parser.add_argument('config', help='test config file path')
    parser.add_argument('checkpoint', help='checkpoint file')
    parser.add_argument('--show-dir', help='save visualisations of the predictions here '
                        '(needs a visualisation hook in the config: default_hooks.visualization)')
    add_common_args(parser)
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    cfg = load_config(args)
    cfg.load_from = args.checkpoint
    if args.show_dir:
        hooks = cfg.default_hooks
        if 'visualization' not in hooks:
            raise RuntimeError('--show-dir needs default_hooks.visualization in the config')
        hooks.visualization.draw = True
        hooks.visualization.test_out_dir = args.show_dir
    runner = Runner.from_cfg(cfg)
    runner.test()


if __name__ == '__main__':
    main()
