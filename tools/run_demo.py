# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The README main job: generate the synthetic set if missing, train on the CPU, evaluate.

Steps: (1) make ``data/synthetic_openlane`` with the synthetic generator unless it exists;
(2) train the CPU demo config with the mmengine Runner (progress in the log, validation after
every epoch for the learning curve); (3) evaluate the final checkpoint on the validation split
with the OpenLane metric (official mode) and the height-map metric; (4) compare with the
flat-ground baseline (every height 0); (5) print a summary table and write
``<work_dir>/summary.json``.

Usage:
    python tools/run_demo.py [--config CONFIG] [--work-dir DIR] [--data-root DIR]
        [--cfg-options KEY=VALUE ...]

``--data-root`` is where the set is generated and what every loader and metric reads
(docs/cpu_demo.md).
"""
import argparse
import json
import os
import os.path as osp
import sys
import time

REPO_ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
for _path in (REPO_ROOT, osp.join(REPO_ROOT, 'tools')):
    if _path not in sys.path:
        sys.path.insert(0, _path)

DEFAULT_CONFIG = 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'
SUMMARY_KEYS = ('F1', 'recall', 'precision', 'category_accuracy', 'x_error_close',
                'x_error_far', 'z_error_close', 'z_error_far')


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--config', default=DEFAULT_CONFIG)
    parser.add_argument('--work-dir', default='work_dirs/demo_synthetic')
    parser.add_argument('--data-root', default='data/synthetic_openlane')
    parser.add_argument('--num-train', type=int, default=800)
    parser.add_argument('--num-val', type=int, default=100)
    parser.add_argument('--image-size', type=int, nargs=2, default=(480, 320),
                        metavar=('W', 'H'))
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--workers', type=int, default=2,
                        help='generator processes (0: in this process)')
    parser.add_argument('--cfg-options', nargs='+', metavar='KEY=VALUE',
                        help='override settings in the config')
    return parser.parse_args()


def ensure_dataset(args: argparse.Namespace) -> None:
    """Generate the synthetic set unless both splits are already there."""
    marker = osp.join(args.data_root, 'lane3d_1000', 'validation')
    if osp.isdir(marker) and osp.isdir(osp.join(args.data_root, 'lane3d_1000', 'training')):
        print(f'==> using the synthetic dataset in {args.data_root}')
        return
    from projects.HSDF_Lane.hsdf_lane.datasets.synthetic import generate_synthetic_openlane
    print(f'==> generating the synthetic dataset into {args.data_root}')
    generate_synthetic_openlane(args.data_root, args.num_train, args.num_val, seed=args.seed,
                                image_size=tuple(args.image_size), workers=args.workers)


def flat_ground_mae(runner) -> float:
    """MAE of predicting height 0 everywhere, pooled over the valid GT cells of the val set."""
    dataset = runner.val_dataloader.dataset
    import numpy as np
    errors, count = 0.0, 0
    for index in range(len(dataset)):
        sample = dataset[index]['data_samples']
        height = sample.gt_height_map.height.numpy()
        mask = sample.gt_height_map.mask.numpy() > 0.5
        errors += float(np.abs(height[mask]).sum())
        count += int(mask.sum())
    return errors / max(count, 1)


def main() -> None:
    args = parse_args()
    os.chdir(REPO_ROOT)
    ensure_dataset(args)
    from mmengine.runner import Runner
    from lane_tool_common import load_config  # tools/ is on sys.path (this script's folder)
    cfg = load_config(argparse.Namespace(config=args.config, launcher='none', local_rank=0,
                                         cfg_options=args.cfg_options, work_dir=args.work_dir,
                                         data_root=args.data_root))
    runner = Runner.from_cfg(cfg)
    start = time.perf_counter()
    runner.train()
    train_seconds = time.perf_counter() - start
    checkpoint = osp.join(cfg.work_dir, f'epoch_{cfg.train_cfg.max_epochs}.pth')
    metrics = runner.val_loop.run()
    flat = flat_ground_mae(runner)
    summary = {key: float(metrics[f'openlane/{key}']) for key in SUMMARY_KEYS}
    summary.update(
        height_mae=float(metrics['height_map/MAE']),
        height_rmse=float(metrics['height_map/RMSE']),
        flat_ground_height_mae=flat,
        train_seconds=train_seconds,
        checkpoint=checkpoint,
        work_dir=cfg.work_dir)
    with open(osp.join(cfg.work_dir, 'summary.json'), 'w') as handle:
        json.dump(summary, handle, indent=2)
    print('\n==> HSDF-Lane CPU demo on the synthetic OpenLane validation split')
    for key, value in summary.items():
        text = f'{value:.4f}' if isinstance(value, float) else str(value)
        print(f'  {key:<24} {text}')
    ratio = summary['height_mae'] / max(flat, 1e-9)
    print(f'  height MAE / flat-ground MAE = {ratio:.3f}')
    print(f'==> wrote {osp.join(cfg.work_dir, "summary.json")}')


if __name__ == '__main__':
    main()
