# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""CPU time of ``LanePostProcessor`` (clustering + lifting to 3D lanes) per frame.

Map sources (all on the grid and with the post-processor of a model base config):

* ``synthetic``: model-like maps made from the GT BEV targets and height maps of freshly
  generated synthetic OpenLane frames: segmentation logit +3 on lane cells, 0 on their left and
  right neighbours (a 3-cell-wide blur), -4 elsewhere, plus N(0, 1) noise (about 0.6 % of the
  background passes the base threshold of -1.5); embeddings at the vertices of a regular polygon
  of radius 10 (one per lane instance, the push margin) plus N(0, 1), N(0, 5) in the
  background; offset logit of the GT offset (clipped to [0.05, 0.95]) plus N(0, 0.3); the GT
  height plus N(0, 0.05) m;
* ``random``: every map N(0, 1) (a dense worst case: about 93 % of the cells pass -1.5);
* ``model``: the outputs of the model base itself with random weights on a random image (what
  ``tools/benchmarks/benchmark_model.py`` times; one forward pass of the model, slow).

Prints per source the lane pixels above the threshold, the clusters and lanes found and the
mean / median milliseconds of ``process_single`` (one thread, after one untimed pass).

Usage:
    python tools/benchmarks/benchmark_post_processing.py [--model-base hsdf-lane_r50.py]
        [--sources synthetic random model] [--frames 20] [--repeats 3] [--seed 0]
        [--cluster-order far_first|near_first]

torch, mmengine and the plugin are imported after the arguments are parsed (the timing is
``hsdf_lane/utils/post_processing_timing.py``).
"""
import argparse
import os


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--model-base', default='hsdf-lane_r50.py',
                        help='file under configs/_base_/models/ (grid, post-processor, model)')
    parser.add_argument('--sources', nargs='+', default=['synthetic', 'random', 'model'],
                        choices=['synthetic', 'random', 'model'])
    parser.add_argument('--frames', type=int, default=20)
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--cluster-order', choices=['far_first', 'near_first'])
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    for name in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ[name] = '1'  # one thread, set before NumPy and torch load
    from projects.HSDF_Lane.hsdf_lane.utils.post_processing_timing import \
        benchmark_post_processing
    benchmark_post_processing(args)


if __name__ == '__main__':
    main()
