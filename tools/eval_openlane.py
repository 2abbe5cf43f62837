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
(recall_tp, precision_tp, category_hits, gt_count, pred_count, match_count) and frames.
"""
import argparse
import json
import math
import os
import os.path as osp
import sys
import types

# One BLAS thread per process: the evaluation's matrices are tiny and every worker is a
# process of its own (set before NumPy is imported).
for _variable in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_variable, '1')

_REPO_ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))


def _register_bare_packages() -> None:
    """Make the plugin's evaluation core importable without its package ``__init__`` files.

    Those register the models and import torch, mmengine and mmdet3d (about 4 s and 400 MB
    per process), none of which the NumPy evaluation core needs. Registering the parent
    packages as bare modules keeps this CLI and its worker processes light; ``functional``
    too, so that only the OpenLane modules load (not the Apollo-Sim and height-map ones).
    """
    packages = ('projects', 'projects/HSDF_Lane', 'projects/HSDF_Lane/hsdf_lane',
                'projects/HSDF_Lane/hsdf_lane/evaluation',
                'projects/HSDF_Lane/hsdf_lane/evaluation/functional',
                'projects/HSDF_Lane/hsdf_lane/structures')
    for package in packages:
        name = package.replace('/', '.')
        if name not in sys.modules:
            module = types.ModuleType(name)
            module.__path__ = [osp.join(_REPO_ROOT, package)]
            sys.modules[name] = module


_register_bare_packages()

from projects.HSDF_Lane.hsdf_lane.evaluation.functional.openlane_dir_eval import (  # noqa: E402
    evaluate_openlane_dirs)
from projects.HSDF_Lane.hsdf_lane.evaluation.functional.openlane_gt_reader import (  # noqa: E402
    JSON_DECODERS)
from projects.HSDF_Lane.hsdf_lane.evaluation.functional.openlane_protocol import (  # noqa: E402
    EVAL_MODES, OFFICIAL_MODE, OpenLaneInputError)

TABLE_KEYS = ('F1', 'recall', 'precision', 'category_accuracy', 'x_error_close', 'x_error_far',
              'z_error_close', 'z_error_far')
COUNT_KEYS = ('recall_tp', 'precision_tp', 'category_hits', 'gt_count', 'pred_count', 'match_count',
              'frames')


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--gt-dir', required=True, help='root of the GT JSON files')
    parser.add_argument('--pred-dir', required=True, help='root of the prediction JSON files')
    parser.add_argument('--test-list', help='OpenLane list file (lines relative to the roots)')
    parser.add_argument('--mode',
                        choices=EVAL_MODES,
                        default=OFFICIAL_MODE,
                        help='official OpenLane kit (default) or the BEV-LaneDet/HeightLane/'
                        'HSDF-Lane variant of their papers')
    parser.add_argument('--workers', type=int, default=1, help='worker processes')
    parser.add_argument('--chunk-size',
                        type=int,
                        default=32,
                        help='frames read and scored together (one task of a worker)')
    parser.add_argument('--json-decoder',
                        choices=JSON_DECODERS,
                        default='fast',
                        help="GT decoder: 'fast' (msgspec on the visible points only) or "
                        "'stdlib' (json; parses, and so validates, every value)")
    parser.add_argument('--per-frame', help='also write one JSON line per frame to this file')
    parser.add_argument('--no-progress', action='store_true', help='hide the progress bar')
    parser.add_argument('--out', required=True, help='output JSON file')
    return parser.parse_args(argv)


def format_table(metrics: dict) -> str:
    """The metrics as a two-column text table (rates in %, errors in metres)."""
    rows = []
    for key in TABLE_KEYS:
        value = metrics[key]
        if value is None:
            text = '-'
        elif key.endswith(('close', 'far')):
            text = f'{value:.4f} m'
        else:
            text = f'{100 * value:.2f} %'
        rows.append((key, text))
    rows += [(key, str(metrics[key])) for key in COUNT_KEYS]
    width = max(len(key) for key, _ in rows)
    return '\n'.join(f'{key:<{width}}  {text}' for key, text in rows)


def _json_ready(metrics: dict) -> dict:
    return {
        key: (None if isinstance(value, float) and not math.isfinite(value) else value)
        for key, value in metrics.items()
    }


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
                                               decoder=args.json_decoder,
                                               chunk_size=args.chunk_size,
                                               progress=not args.no_progress,
                                               on_frame=write_frame if per_frame else None)
    except OpenLaneInputError as err:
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
    metrics = dict(metrics, mode=args.mode)
    print(format_table(metrics))
    out_dir = osp.dirname(osp.abspath(args.out))
    os.makedirs(out_dir, exist_ok=True)
    with open(args.out, 'w', encoding='utf-8') as handle:
        json.dump(_json_ready(metrics), handle, indent=2)
    return 0


if __name__ == '__main__':
    exit_code = main()
    # Everything is written and closed: skip the interpreter's teardown of NumPy, OR-Tools
    # and co. (~25 ms, a tenth of a 200-frame run).
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(exit_code)
