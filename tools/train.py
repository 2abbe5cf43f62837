# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Train a model (mmdet3d-style entry point).

Examples:
    python tools/train.py configs/hsdf_lane/hsdf-lane_r50_8xb4-24e_openlane-1000.py
    bash tools/dist_train.sh CONFIG 8 [--amp] [--resume]
"""
import argparse

from projects.HSDF_Lane.hsdf_lane_core.tool_config import add_common_args, load_config


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='Train a 3D lane detector')
    parser.add_argument('config', help='train config file path')
    parser.add_argument('--amp', action='store_true',
                        help='automatic mixed precision (AmpOptimWrapper, dynamic loss scale); '
                        'CUDA GPUs only')
    parser.add_argument('--auto-scale-lr', action='store_true',
                        help='scale the lr by the real batch size (auto_scale_lr in config)')
    parser.add_argument('--sync_bn', choices=['none', 'torch', 'mmcv'], default='none',
                        help='convert BN layers to SyncBN in distributed training')
    parser.add_argument('--resume', nargs='?', type=str, const='auto',
                        help='resume from this checkpoint, or from the latest readable one in '
                        'the work dir when no path is given (a corrupt latest checkpoint is '
                        'named and skipped)')
    add_common_args(parser)
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    cfg = load_config(args)
    # mmengine and the plugin load after the arguments are read, so --help answers at once
    from mmengine.registry import RUNNERS
    from mmengine.runner import Runner

    from projects.HSDF_Lane.hsdf_lane.engine.checkpoint_files import resume_checkpoint
    if args.amp:
        import torch
        if not torch.cuda.is_available():
            raise SystemExit('--amp needs a CUDA GPU (mixed precision is not supported on the '
                             'CPU); train without it')
        optim_type = cfg.optim_wrapper.get('type', 'OptimWrapper')
        if optim_type not in ('OptimWrapper', 'AmpOptimWrapper'):
            raise ValueError(f'--amp needs an OptimWrapper, the config uses {optim_type}')
        cfg.optim_wrapper.type = 'AmpOptimWrapper'
        cfg.optim_wrapper.setdefault('loss_scale', 'dynamic')
    if args.auto_scale_lr:
        if 'auto_scale_lr' not in cfg or 'base_batch_size' not in cfg.auto_scale_lr:
            raise RuntimeError('--auto-scale-lr needs auto_scale_lr.base_batch_size in the '
                               'config')
        cfg.auto_scale_lr.enable = True
    if args.sync_bn != 'none':
        cfg.sync_bn = args.sync_bn
    if args.resume is not None:
        cfg.load_from = resume_checkpoint(args.resume, cfg.work_dir)
        cfg.resume = cfg.load_from is not None  # no checkpoint yet: train from scratch
    if 'runner_type' in cfg:
        runner = RUNNERS.build(cfg)
    else:
        runner = Runner.from_cfg(cfg)
    runner.train()


if __name__ == '__main__':
    main()
