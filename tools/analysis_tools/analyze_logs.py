# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Plot training/validation curves and compute the training time from mmengine JSON logs.

The interface is mmdet3d's ``tools/analysis_tools/analyze_logs.py``::

    python tools/analysis_tools/analyze_logs.py plot_curve LOG.json [LOG2.json ...] \\
        --keys loss openlane/F1 [--legend A B] [--title T] [--out curves.png]
    python tools/analysis_tools/analyze_logs.py cal_train_time LOG.json [--include-outliers]

``LOG.json`` is the scalar log mmengine writes to ``<work_dir>/<timestamp>/vis_data/`` (the
``<timestamp>.json`` of the LoggerHook or ``scalars.json``): one JSON object per line, training
lines with ``epoch``, ``iter``, ``step`` (global iteration), ``time`` and the losses, validation
lines with the metrics (``openlane/F1``, ``height_map/MAE``, ...) at ``step`` = epoch.
Each key gets its own panel: training keys over the iteration, validation keys over the epoch.
Without ``--out`` the curves open in a window; where matplotlib has no interactive backend
(no display, e.g. over SSH or in CI) they are written to ``curves.png`` next to the first log
instead, and the tool prints where.
"""
import argparse
import json
import os.path as osp
from collections import defaultdict
from typing import Dict, List

import numpy as np


def load_json_log(path: str) -> Dict[str, List[dict]]:
    """Split an mmengine scalar log into ``train`` and ``val`` records.

    Returns:
        dict: ``train`` (records with ``iter``) and ``val`` (records with a metric key that
        contains ``/``), in file order.
    """
    if not osp.isfile(path):
        raise FileNotFoundError(f'{path}: log file does not exist')
    records = dict(train=[], val=[])
    with open(path, encoding='utf-8') as handle:
        for number, line in enumerate(handle, start=1):
            line = line.strip()
            if not line:
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError as err:
                raise ValueError(f'{path}:{number}: not a JSON line ({err})') from None
            if any('/' in key for key in record):
                records['val'].append(record)
            elif 'iter' in record or 'epoch' in record:
                records['train'].append(record)
    return records


def curve(records: Dict[str, List[dict]], key: str):
    """(x, y, x label) of ``key``: training keys over ``step``, validation keys over epochs."""
    split = 'val' if '/' in key else 'train'
    points = [(r.get('step', r.get('iter')), r[key]) for r in records[split] if key in r]
    if not points:
        return None
    x, y = zip(*points)
    return np.asarray(x, float), np.asarray(y, float), 'epoch' if split == 'val' else 'iteration'


#: matplotlib backends that cannot open a window.
NON_INTERACTIVE = ('agg', 'cairo', 'pdf', 'pgf', 'ps', 'svg', 'template')


def plot_curve(args: argparse.Namespace) -> str:
    """One panel per key, one line per log; writes ``args.out`` or shows the figure.

    Returns:
        str: the file written, None when the figure was shown in a window.
    """
    import matplotlib.pyplot as plt  # only this task draws (and pays for the import)
    if args.backend or args.out:
        plt.switch_backend(args.backend or 'Agg')
    out = args.out
    if not out and plt.get_backend().lower() in NON_INTERACTIVE:
        out = osp.join(osp.dirname(osp.abspath(args.json_logs[0])), 'curves.png')
        print(f'matplotlib backend {plt.get_backend()!r} cannot open a window (no display); '
              f'writing the curves to a file instead (--out chooses it)')

    logs = [load_json_log(path) for path in args.json_logs]
    legends = args.legend or [osp.basename(osp.dirname(osp.dirname(osp.abspath(path))))
                              or path for path in args.json_logs]
    if len(legends) != len(logs):
        raise ValueError(f'{len(logs)} logs but {len(legends)} legend entries')
    plt.style.use(args.style)
    fig, axes = plt.subplots(1, len(args.keys), figsize=(5 * len(args.keys), 4), squeeze=False)
    for ax, key in zip(axes[0], args.keys):
        found = False
        for records, legend in zip(logs, legends):
            data = curve(records, key)
            if data is None:
                continue
            found = True
            ax.plot(data[0], data[1], marker='o' if data[2] == 'epoch' else None,
                    label=legend, linewidth=1.2)
            ax.set_xlabel(data[2])
        if not found:
            raise KeyError(f'key {key!r} is in none of the logs {args.json_logs}')
        ax.set_title(key)
        ax.grid(True, linewidth=0.3)
        ax.legend()
    if args.title:
        fig.suptitle(args.title)
    fig.tight_layout()
    if out:
        fig.savefig(out, dpi=100)
        print(f'saved the curves to {out}')
    else:
        plt.show()
    plt.close(fig)
    return out


def cal_train_time(args: argparse.Namespace) -> List[dict]:
    """Average seconds per iteration per epoch (first logged record of each epoch excluded)."""
    summaries = []
    for path in args.json_logs:
        by_epoch = defaultdict(list)
        for record in load_json_log(path)['train']:
            if 'time' in record:
                by_epoch[record.get('epoch', 1)].append(float(record['time']))
        if not by_epoch:
            raise ValueError(f'{path}: no training record has a "time" field')
        means = {}
        for epoch, times in sorted(by_epoch.items()):
            kept = times if args.include_outliers or len(times) < 2 else times[1:]
            means[epoch] = float(np.mean(kept))
        values = np.array(list(means.values()))
        slowest, fastest = max(means, key=means.get), min(means, key=means.get)
        print(f'-----Analyze train time of {path}-----')
        print(f'slowest epoch {slowest}, average time is {means[slowest]:.4f} s/iter')
        print(f'fastest epoch {fastest}, average time is {means[fastest]:.4f} s/iter')
        print(f'time std over epochs is {values.std():.4f}')
        print(f'average iter time: {values.mean():.4f} s/iter')
        summaries.append(dict(log=path, per_epoch=means, mean=float(values.mean()),
                              std=float(values.std())))
    return summaries


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description='Analyze mmengine JSON logs')
    sub = parser.add_subparsers(dest='task', required=True)
    plot = sub.add_parser('plot_curve', help='plot curves of keys')
    plot.add_argument('json_logs', nargs='+', help='path of the JSON logs')
    plot.add_argument('--keys', nargs='+', default=['loss'], help='keys to plot')
    plot.add_argument('--title', help='figure title')
    plot.add_argument('--legend', nargs='+', help='legend of each log')
    plot.add_argument('--backend', help='matplotlib backend (default: Agg with --out)')
    plot.add_argument('--style', default='default', help='matplotlib style')
    plot.add_argument('--out', help='output image file (without it: a window, or curves.png next '
                      'to the first log where no window can open)')
    train_time = sub.add_parser('cal_train_time', help='compute the time per iteration')
    train_time.add_argument('json_logs', nargs='+', help='path of the JSON logs')
    train_time.add_argument('--include-outliers', action='store_true',
                            help='keep the first record of every epoch')
    return parser.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    if args.task == 'plot_curve':
        return plot_curve(args)
    return cal_train_time(args)


if __name__ == '__main__':
    main()
