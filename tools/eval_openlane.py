# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Evaluate OpenLane 3D-lane predictions with the official protocol (or the BEV-LaneDet one).

Example::

    python tools/eval_openlane.py --gt-dir data/openlane/lane3d_1000 \\
        --pred-dir work_dirs/preds --test-list data/openlane/lane3d_1000/test/1000_curve.txt \\
        --workers 2 --out work_dirs/curve.json

``--gt-dir`` and ``--pred-dir`` hold ``<split>/segment-.../<timestamp>.json`` files with the
same relative paths; ``--test-list`` takes OpenLane's list format (one
``validation/segment-.../<timestamp>.jpg`` per line, relative to both roots). Without it every
GT JSON is evaluated and every prediction must have a GT. The output JSON has F1, recall,
precision, category_accuracy (fractions), x/z_error_close/far (metres), the raw sums
(recall_tp, precision_tp, category_hits, gt_count, pred_count, match_count), frames and the
mode. ``--gt-cache`` keeps the decoded GT in one ``.npz`` for repeated evaluations against the
same GT (``docs/evaluation.md``).

Only the torch-free core (:mod:`projects.HSDF_Lane.hsdf_lane_core`) is imported: no torch,
mmengine or mmdet3d, so the CLI and its workers start in a fraction of a second.
"""
import argparse
import json
import os
import os.path as osp
import sys

REPO_ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))

# One BLAS thread per process (set before NumPy is imported): the evaluation's matrices are
# small and every worker is a process of its own.
for _variable in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_variable, '1')

from projects.HSDF_Lane.hsdf_lane_core.evaluation.cli_output import (format_table,  # noqa: E402
                                                                     write_metrics_json)
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_dir_eval import \
    evaluate_openlane_dirs  # noqa: E402
from projects.HSDF_Lane.hsdf_lane_core.evaluation.openlane_protocol import (  # noqa: E402
    EVAL_MODES, OFFICIAL_MODE, LaneInputError)

RATE_KEYS = ('F1', 'recall', 'precision', 'category_accuracy')
METRE_KEYS = ('x_error_close', 'x_error_far', 'z_error_close', 'z_error_far')
COUNT_KEYS = ('recall_tp', 'precision_tp', 'category_hits', 'gt_count', 'pred_count', 'match_count',
              'frames')


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--gt-dir', required=True, help='root of the GT JSON files')
    parser.add_argument('--pred-dir', required=True, help='root of the prediction JSON files')
    parser.add_argument('--test-list',
                        help='OpenLane list file (lines relative to the roots); selects the '
                        'frames, e.g. the validation split or a scenario list')
    parser.add_argument('--mode',
                        choices=EVAL_MODES,
                        default=OFFICIAL_MODE,
                        help='official OpenLane kit (default) or the BEV-LaneDet/HeightLane/'
                        'HSDF-Lane variant of their papers')
    parser.add_argument('--workers',
                        type=int,
                        default=0,
                        help='worker processes: 0 (default) evaluates in this process, N >= 1 '
                        'starts N worker processes')
    parser.add_argument('--chunk-size',
                        type=int,
                        default=32,
                        help='frames read and scored together (one task of a worker)')
    parser.add_argument('--per-frame', help='also write one JSON line per frame to this file')
    parser.add_argument('--gt-cache',
                        metavar='FILE.npz',
                        help='keep the decoded GT in this file and read it instead of the GT '
                        'JSON while every listed GT file keeps its size and modification time '
                        '(repeated evaluations against one GT; docs/evaluation.md)')
    parser.add_argument('--no-progress', action='store_true', help='hide the progress bar')
    parser.add_argument('--out', required=True, help='output JSON file')
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    per_frame = open(args.per_frame, 'w', encoding='utf-8') if args.per_frame else None

    def write_frame(frame, result):
        record = dict(frame=frame)
        for key, value in vars(result).items():
            record[key] = value.tolist() if hasattr(value, 'tolist') else value
        per_frame.write(json.dumps(record) + '\n')

    try:
        metrics, plan = evaluate_openlane_dirs(args.gt_dir,
                                               args.pred_dir,
                                               args.test_list,
                                               mode=args.mode,
                                               workers=args.workers,
                                               chunk_size=args.chunk_size,
                                               progress=not args.no_progress,
                                               on_frame=write_frame if per_frame else None,
                                               gt_cache=args.gt_cache)
    except (LaneInputError, ValueError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    finally:
        if per_frame is not None:
            per_frame.close()
    if plan.ignored_predictions:
        print(
            f'note: {len(plan.ignored_predictions)} prediction files are not in '
            f'{args.test_list} and were ignored',
            file=sys.stderr)
    if plan.gt_cache is not None:
        reason = f' ({plan.gt_cache.reason})' if plan.gt_cache.reason else ''
        print(f'GT cache {args.gt_cache}: {plan.gt_cache.action}{reason}', file=sys.stderr)
    metrics = dict(metrics, mode=args.mode)
    print(format_table(metrics, RATE_KEYS, METRE_KEYS, COUNT_KEYS))
    write_metrics_json(metrics, args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
