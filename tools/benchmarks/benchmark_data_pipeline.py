# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Time the OpenLane data pipeline per frame on one CPU core: each transform, the training
targets alone (height map + BEV + 2D) and the whole pipeline.

The dataset (its BEV grid, the grid of the height-map files) and the training pipeline are those
of a config's ``train_dataloader`` (default ``configs/_base_/datasets/openlane-1000.py``; an
experiment config such as the CPU demo's works too); ``--size`` overrides its ``LaneResize``.

Usage (on a synthetic set from ``tools/create_synthetic_openlane.py`` or real OpenLane):
    python tools/benchmarks/benchmark_data_pipeline.py DATA_ROOT [--split training] \
        [--ann-file openlane_lane3d_1000_infos_training.pkl] [--num-frames 50] [--repeats 3] \
        [--config configs/_base_/datasets/openlane-1000.py] [--size H W]
"""
import os

for _name in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_name] = '1'  # one core: set before NumPy and torch are imported

import argparse  # noqa: E402
import copy  # noqa: E402
import os.path as osp  # noqa: E402
import time  # noqa: E402
from collections import OrderedDict  # noqa: E402
from typing import List, Optional, Tuple  # noqa: E402

import numpy as np  # noqa: E402

from projects.HSDF_Lane.hsdf_lane_core.tool_config import (  # noqa: E402
    add_config_args, load_config)

TARGET_STAGES = ('LoadLaneHeightMap', 'GenerateBEVLaneTargets', 'GenerateImageLaneTargets')
DEFAULT_CONFIG = osp.join(osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__)))),
                          'configs', '_base_', 'datasets', 'openlane-1000.py')


def train_pipeline(dataset_cfg, size: Optional[Tuple[int, int]]) -> List[dict]:
    """The training dataset's pipeline, with ``LaneResize`` set to ``size`` if given."""
    pipeline = copy.deepcopy(dataset_cfg.pipeline)
    for step in pipeline:
        if step['type'] == 'LaneResize' and size is not None:
            step['size'] = size
    return pipeline


def dataset_config(cfg, args: argparse.Namespace) -> dict:
    """The config's training dataset pointed at ``args`` (root, split, info file), no pipeline."""
    dataset = copy.deepcopy(cfg.train_dataloader.dataset)
    if dataset.get('type') != 'OpenLaneDataset':
        raise SystemExit(f'{args.config}: the training dataset is {dataset.get("type")}, this '
                         'benchmark reads OpenLane-layout data (OpenLaneDataset)')
    dataset.update(data_root=args.data_root, split=args.split, version=args.version,
                   ann_file=args.ann_file, pipeline=[])
    return dataset


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='Benchmark the lane data pipeline')
    parser.add_argument('data_root', help='OpenLane-layout root')
    parser.add_argument('--split', default='training')
    parser.add_argument('--version', default='lane3d_1000')
    parser.add_argument('--ann-file', default='', help='info file (default: scan the JSONs)')
    parser.add_argument('--num-frames', type=int, default=50)
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--config', default=DEFAULT_CONFIG,
                        help='config whose train_dataloader gives the dataset (grids) and the '
                        'training pipeline')
    parser.add_argument('--size', type=int, nargs=2, help='network input h w (default: the '
                        "config's)")
    add_config_args(parser, data_root=False)
    return parser.parse_args()


def time_stages(dataset, transforms: list, num_frames: int, repeats: int):
    """Milliseconds of ``get_data_info`` and every transform, per frame and repeat.

    Returns:
        tuple: name -> list of ms, lanes per frame, and the original image shape.
    """
    names = ['get_data_info'] + [type(t).__name__ for t in transforms]
    times = OrderedDict((name, []) for name in names)
    lanes_per_frame, image_shape = [], None
    for repeat in range(repeats + 1):  # the first pass warms caches and is not counted
        for index in range(num_frames):
            tick = time.perf_counter()
            results = dataset.get_data_info(index)
            stage_times = [time.perf_counter() - tick]
            for transform in transforms:
                tick = time.perf_counter()
                results = transform(results)
                stage_times.append(time.perf_counter() - tick)
            if repeat > 0:
                for name, value in zip(names, stage_times):
                    times[name].append(value * 1e3)
                if repeat == 1:
                    lanes_per_frame.append(len(results['data_samples'].gt_lanes_3d))
                    image_shape = results['data_samples'].ori_shape
    return times, lanes_per_frame, image_shape


def main() -> None:
    args = parse_args()
    cfg = load_config(args)
    # OpenCV and the plugin (torch, with OMP_NUM_THREADS=1 one thread) load after the arguments
    import cv2

    from projects.HSDF_Lane.hsdf_lane.registry import DATASETS, TRANSFORMS
    dataset_cfg = dataset_config(cfg, args)
    pipeline = train_pipeline(cfg.train_dataloader.dataset, tuple(args.size) if args.size else None)
    input_size = next(step['size'] for step in pipeline if step['type'] == 'LaneResize')
    cv2.setNumThreads(1)
    start = time.perf_counter()
    dataset = DATASETS.build(dataset_cfg)
    startup = time.perf_counter() - start
    transforms = [TRANSFORMS.build(step) for step in pipeline]
    num_frames = min(args.num_frames, len(dataset))
    if num_frames == 0:
        raise SystemExit(f'no frames under {args.data_root}')
    np.random.seed(0)
    times, lanes_per_frame, image_shape = time_stages(dataset, transforms, num_frames,
                                                      args.repeats)
    per_frame = {name: np.asarray(values) for name, values in times.items()}
    targets = sum(per_frame[name] for name in TARGET_STAGES)
    total = sum(per_frame.values())
    print(f'data_root={args.data_root} split={args.split} frames={num_frames} '
          f'repeats={args.repeats} lanes/frame={np.mean(lanes_per_frame):.1f} '
          f'image={image_shape} -> {tuple(input_size)} '
          f'threads=1 startup={startup * 1e3:.0f} ms ({len(dataset)} frames)')
    print(f'{"stage":<28}{"mean ms":>10}{"median ms":>11}')
    for name, values in per_frame.items():
        print(f'{name:<28}{values.mean():>10.3f}{np.median(values):>11.3f}')
    print(f'{"targets (height+BEV+2D)":<28}{targets.mean():>10.3f}{np.median(targets):>11.3f}')
    print(f'{"whole pipeline":<28}{total.mean():>10.3f}{np.median(total):>11.3f}')


if __name__ == '__main__':
    main()
