# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Argument and config handling shared by tools/train.py and tools/test.py."""
import argparse
import os
import os.path as osp
import sys

REPO_ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if REPO_ROOT not in sys.path:  # `python tools/x.py` puts tools/, not the root, on sys.path
    sys.path.insert(0, REPO_ROOT)

from mmengine.config import Config, DictAction  # noqa: E402


def add_common_args(parser: argparse.ArgumentParser) -> None:
    """``--work-dir``, ``--cfg-options``, ``--launcher`` and ``--local_rank``."""
    parser.add_argument('--work-dir', help='the dir to save logs, models and results')
    parser.add_argument('--cfg-options', nargs='+', action=DictAction,
                        help='override settings in the config, key=value')
    parser.add_argument('--launcher', choices=['none', 'pytorch', 'slurm', 'mpi'],
                        default='none', help='job launcher')
    parser.add_argument('--local_rank', '--local-rank', type=int, default=0)


def load_config(args: argparse.Namespace) -> Config:
    """The config with launcher, overrides and work dir (``./work_dirs/<config stem>``)."""
    if 'LOCAL_RANK' not in os.environ:
        os.environ['LOCAL_RANK'] = str(args.local_rank)
    cfg = Config.fromfile(args.config)
    cfg.launcher = args.launcher
    if args.cfg_options is not None:
        cfg.merge_from_dict(args.cfg_options)
    if args.work_dir is not None:
        cfg.work_dir = args.work_dir
    elif cfg.get('work_dir', None) is None:
        cfg.work_dir = osp.join('./work_dirs', osp.splitext(osp.basename(args.config))[0])
    return cfg


def resume_checkpoint(resume: str, work_dir: str):
    """The checkpoint for ``--resume`` (``'auto'``: the newest readable one of the work dir).

    A corrupt or truncated checkpoint is named; ``'auto'`` then falls back to the previous
    readable one, an explicit path stops with the error (docs/robustness.md). Returns None
    when ``'auto'`` finds no checkpoint (training starts from scratch).
    """
    from projects.HSDF_Lane.hsdf_lane.engine.checkpoint_files import (
        check_resume_checkpoint, find_resumable_checkpoint)
    if resume == 'auto':
        return find_resumable_checkpoint(work_dir)
    return check_resume_checkpoint(resume)
