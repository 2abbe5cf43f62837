# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Evaluate Apollo-Sim 3D-lane predictions with the Gen-LaneNet protocol (AP over thresholds).

Example::

    python tools/eval_apollo.py --gt-file data/apollo/test.json \\
        --pred-file work_dirs/apollo_pred.json --workers 2 --out work_dirs/apollo.json

Both files are Gen-LaneNet JSONL (one JSON object per line, joined by ``raw_file``): the GT
with ``laneLines``, ``laneLines_visibility``, ``cam_height``, ``cam_pitch``; the predictions
with ``laneLines`` and ``laneLines_prob``. Every frame is scored at the lane-probability
thresholds 0.05, 0.10, ..., 0.95; the output JSON has ``AP``, and at the threshold of the
best F (``prob_threshold``): ``F1``, ``recall``, ``precision``, ``x/z_error_close/far``
(metres) and the raw counts; ``curve`` holds recall, precision and F1 per threshold; plus
``frames``. See ``docs/evaluation.md``.

Only the torch-free core (:mod:`projects.HSDF_Lane.hsdf_lane_core`) is imported.
"""
import argparse
import os
import os.path as osp
import sys

REPO_ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))

# One BLAS thread per process (set before NumPy is imported): the evaluation's matrices are
# small and every worker is a process of its own.
for _variable in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_variable, '1')

from projects.HSDF_Lane.hsdf_lane_core.evaluation.apollo_files import \
    evaluate_apollo_files  # noqa: E402
from projects.HSDF_Lane.hsdf_lane_core.evaluation.cli_output import (format_table,  # noqa: E402
                                                                     write_metrics_json)
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_protocol import \
    LaneInputError  # noqa: E402

RATE_KEYS = ('AP', 'F1', 'recall', 'precision')
METRE_KEYS = ('x_error_close', 'x_error_far', 'z_error_close', 'z_error_far')
PLAIN_KEYS = ('prob_threshold', 'recall_tp', 'precision_tp', 'gt_count', 'pred_count',
              'match_count', 'frames')


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--gt-file', required=True, help='GT JSONL (Gen-LaneNet test.json)')
    parser.add_argument('--pred-file', required=True, help='prediction JSONL')
    parser.add_argument('--workers',
                        type=int,
                        default=0,
                        help='worker processes: 0 (default) evaluates in this process, N >= 1 '
                        'starts N worker processes')
    parser.add_argument('--allow-missing',
                        action='store_true',
                        help='score only the predicted frames when some GT frames have no '
                        'prediction (as the official evaluator does) instead of failing')
    parser.add_argument('--out', required=True, help='output JSON file')
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        metrics = evaluate_apollo_files(args.gt_file,
                                        args.pred_file,
                                        workers=args.workers,
                                        allow_missing=args.allow_missing)
    except (LaneInputError, ValueError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    if metrics['missing_predictions']:
        print(f'note: {metrics["missing_predictions"]} GT frames have no prediction and were '
              'not scored', file=sys.stderr)
    print(format_table(metrics, RATE_KEYS, METRE_KEYS, PLAIN_KEYS))
    write_metrics_json(metrics, args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
