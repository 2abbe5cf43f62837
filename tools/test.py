# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Test (evaluate) a checkpoint (mmdet3d-style entry point).

Examples:
    python tools/test.py CONFIG work_dirs/xxx/epoch_24.pth
    bash tools/dist_test.sh CONFIG CHECKPOINT 8
    python tools/test.py CONFIG CKPT --format-only --out-dir work_dirs/predictions
        # official prediction files (OpenLane: one JSON per frame; Apollo-Sim: apollo_pred.json,
        # the JSONL of tools/eval_apollo.py), no scoring; the same with --cfg-options:
        # test_evaluator.0.format_only=True test_evaluator.0.outfile_prefix=work_dirs/predictions
    python tools/test.py CONFIG CKPT --lanes-only
        # lane metrics only, for a data root without the dense height maps
"""
import argparse

from projects.HSDF_Lane.hsdf_lane_core.tool_config import (add_common_args, load_config,
                                                          set_format_only, set_lanes_only)


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='Test (and evaluate) a 3D lane detector')
    parser.add_argument('config', help='test config file path')
    parser.add_argument('checkpoint', help='checkpoint file')
    parser.add_argument('--format-only', action='store_true',
                        help='write official prediction files to --out-dir instead of scoring '
                        '(OpenLane JSONs, Apollo-Sim apollo_pred.json; metrics that need GT are '
                        'not run)')
    parser.add_argument('--out-dir', help='output folder of --format-only')
    parser.add_argument('--lanes-only', action='store_true',
                        help='evaluate lanes without dense height maps: no height map is read '
                        'and HeightMapMetric is not run (docs/evaluation.md)')
    parser.add_argument('--show-dir', help='write the figure of every --show-interval-th frame '
                        '(LaneVisualizationHook) to <work_dir>/<timestamp>/SHOW_DIR')
    parser.add_argument('--show-interval', type=int, default=1,
                        help='draw every N-th test frame with --show-dir / --show')
    parser.add_argument('--show', action='store_true', help='show the figures in a window')
    parser.add_argument('--wait-time', type=float, default=2, help='seconds a window stays open')
    add_common_args(parser)
    args = parser.parse_args()
    if args.format_only and not args.out_dir:
        parser.error('--format-only needs --out-dir')
    return args


def trigger_visualization_hook(cfg, args: argparse.Namespace) -> None:
    """Turn on ``default_hooks.visualization`` (a ``LaneVisualizationHook`` if the config has
    none) and the ``Lane3DLocalVisualizer``, as mmdet3d's ``tools/test.py`` does."""
    hooks = cfg.setdefault('default_hooks', {})
    if 'visualization' not in hooks:
        hooks['visualization'] = dict(type='LaneVisualizationHook')
    hook = hooks['visualization']
    hook.update(draw=True, interval=args.show_interval, max_frames=None)
    if args.show_dir:
        hook['test_out_dir'] = args.show_dir
    if args.show:
        hook.update(show=True, wait_time=args.wait_time)
    visualizer = cfg.get('visualizer') or dict(name='visualizer')
    if visualizer.get('type') in (None, 'Visualizer'):
        visualizer['type'] = 'Lane3DLocalVisualizer'
    cfg.visualizer = visualizer


def main() -> None:
    args = parse_args()
    cfg = load_config(args)
    cfg.load_from = args.checkpoint
    if args.lanes_only:
        set_lanes_only(cfg)
    if args.format_only:
        set_format_only(cfg, args.out_dir)
    if args.show_dir or args.show:
        trigger_visualization_hook(cfg, args)
    from mmengine.runner import Runner
    runner = Runner.from_cfg(cfg)
    runner.test()


if __name__ == '__main__':
    main()
