# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Generate a synthetic OpenLane-format dataset (images, 3D lanes, height maps, case lists).

Usage:
    python tools/create_synthetic_openlane.py --out-dir data/synthetic_openlane \
        --num-train 400 --num-val 100 --seed 0 [--image-size 960 640] [--workers 2] \
        [--frames-per-segment 5]

The layout is OpenLane's (``images/``, ``lane3d_1000/``, ``lane3d_1000/test/1000_<case>.txt``)
plus ``heightmap_<split>/``; see ``projects/HSDF_Lane/hsdf_lane/datasets/synthetic``.
"""
import argparse
from dataclasses import replace

from projects.HSDF_Lane.hsdf_lane.datasets.synthetic import (SyntheticSceneConfig,
                                                             generate_synthetic_openlane)


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='Generate a synthetic OpenLane-format dataset')
    parser.add_argument('--out-dir', required=True, help='output root')
    parser.add_argument('--num-train', type=int, required=True, help='training frames')
    parser.add_argument('--num-val', type=int, required=True, help='validation frames')
    parser.add_argument('--seed', type=int, default=0, help='dataset seed')
    parser.add_argument('--image-size',
                        type=int,
                        nargs=2,
                        default=(960, 640),
                        metavar=('W', 'H'),
                        help='image width and height (OpenLane: 1920 1280)')
    parser.add_argument('--workers', type=int, default=1, help='worker processes')
    parser.add_argument('--frames-per-segment',
                        type=int,
                        default=None,
                        help='consecutive frames per drive (default: the scene config)')
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    config = SyntheticSceneConfig()
    if args.frames_per_segment is not None:
        config = replace(config, frames_per_segment=args.frames_per_segment)
    generate_synthetic_openlane(args.out_dir,
                                args.num_train,
                                args.num_val,
                                seed=args.seed,
                                image_size=args.image_size,
                                workers=args.workers,
                                scene_config=config)


if __name__ == '__main__':
    main()
