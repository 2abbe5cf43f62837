# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Throughput of the synthetic OpenLane generator, end to end (render + JPEG + JSON + npy).

Usage:
    python tools/benchmarks/benchmark_synthetic_generator.py [--num-frames 120] \\
        [--workers 0 2] [--image-size 960 640] [--seed 0]

Prints frames/s for each worker count (0: in this process); the output goes to a temporary
folder that is removed.
"""
import argparse
import os
import tempfile


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='Benchmark the synthetic OpenLane generator')
    parser.add_argument('--num-frames', type=int, default=120, help='frames per run')
    parser.add_argument('--workers',
                        type=int,
                        nargs='+',
                        default=(0, 2),
                        help='worker counts to measure (0: in this process)')
    parser.add_argument('--image-size', type=int, nargs=2, default=(960, 640), metavar=('W', 'H'))
    parser.add_argument('--seed', type=int, default=0)
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    for name in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ[name] = '1'  # before NumPy is imported
    import cv2

    from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane
    cv2.setNumThreads(1)
    width, height = args.image_size
    print(f'synthetic OpenLane generator, {width}x{height}, {args.num_frames} frames per run, '
          f'{os.cpu_count()} CPU cores visible')
    for workers in args.workers:
        with tempfile.TemporaryDirectory() as out_dir:
            summary = generate_synthetic_openlane(out_dir,
                                                  args.num_frames - args.num_frames // 4,
                                                  args.num_frames // 4,
                                                  seed=args.seed,
                                                  image_size=(width, height),
                                                  workers=workers,
                                                  progress=False)
        print(f'workers={workers}: {summary["frames_per_second"]:.1f} frames/s '
              f'({summary["seconds"]:.1f} s)')


if __name__ == '__main__':
    main()
