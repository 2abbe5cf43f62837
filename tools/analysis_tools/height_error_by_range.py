# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Height-map errors by forward range, with the slope of predicted vs GT height.

Runs the config's test loop on a checkpoint (built as tools/test.py builds it) with the test
evaluator replaced by one ``HeightMapMetric`` on the model's BEV grid with forward-range bins,
and prints per bin: cells, MAE, RMSE, the flat-ground MAE (predicting height 0), MAE / flat,
the bias (mean pred - gt), the least-squares slope of predicted on GT height (below 1: heights
shrunk toward flat ground) and Pearson's correlation. docs/cpu_demo.md, "Height error by
range"; the keys: docs/evaluation.md, "Height maps".

Examples:
    python tools/analysis_tools/height_error_by_range.py CONFIG CHECKPOINT
    python tools/analysis_tools/height_error_by_range.py CONFIG CHECKPOINT \\
        --split-list lane3d_1000/test/validation_shifted.txt --out ranges_shifted.json
"""
import argparse
import json
import math
import os.path as osp


from projects.HSDF_Lane.hsdf_lane_core.evaluation.height_map_eval import range_bin_name
from projects.HSDF_Lane.hsdf_lane_core.tool_config import (add_common_args, load_config,
                                                          point_test_at_split)

DEFAULT_BINS = (3.0, 20.0, 40.0, 60.0, 80.0, 103.0)
PREFIX = 'height_map'
#: (header, metric key or None for MAE / flat, format) of the printed table.
COLUMNS = (('cells', 'cells', '{:d}'), ('MAE', 'MAE', '{:.3f}'), ('RMSE', 'RMSE', '{:.3f}'),
           ('flat MAE', 'flat_MAE', '{:.3f}'), ('MAE/flat', None, '{:.2f}'),
           ('bias', 'bias', '{:+.3f}'), ('slope', 'slope', '{:.3f}'),
           ('corr', 'corr', '{:.3f}'))
RANGE_KEYS = ('MAE', 'RMSE', 'cells', 'flat_MAE', 'bias', 'slope', 'intercept', 'corr')
LIST_FOLDER = 'lane3d_1000/test'


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description='Height-map MAE, bias and slope of predicted vs GT height by forward range')
    parser.add_argument('config', help='config file')
    parser.add_argument('checkpoint', help='checkpoint file')
    parser.add_argument('--split-list', metavar='LIST',
                        help='evaluate another split of the data root instead of the test '
                        f'loader\'s: its frame list {LIST_FOLDER}/<split>.txt (relative to the '
                        'data root, or absolute) or just <split>, e.g. validation_shifted')
    parser.add_argument('--bins', type=float, nargs='+', default=list(DEFAULT_BINS),
                        metavar='M', help='forward-range bin edges in metres, strictly '
                        'increasing; bins [a, b), the last one closed (default: %(default)s)')
    parser.add_argument('--out', metavar='FILE.json',
                        help='also write the bins and all height-map metrics as JSON')
    add_common_args(parser)
    args = parser.parse_args(argv)
    if len(args.bins) < 2 or any(b <= a for a, b in zip(args.bins[:-1], args.bins[1:])):
        parser.error(f'--bins needs at least two strictly increasing edges, got {args.bins}')
    return args


def split_from_list(split_list: str, data_root: str) -> str:
    """The split name of ``--split-list`` after checking that its list file exists.

    Args:
        split_list (str): ``lane3d_1000/test/<split>.txt`` (relative to ``data_root`` or
            absolute) or a bare ``<split>``.
        data_root (str): the data root of the test loader.

    Returns:
        str: ``<split>``.

    Raises:
        SystemExit: if the list is elsewhere or missing (the message names it).
    """
    if '/' not in split_list and not split_list.endswith('.txt'):
        split = split_list
    else:
        path = split_list if osp.isabs(split_list) else osp.join(data_root, split_list)
        folder, name = osp.split(osp.normpath(path))
        split = osp.splitext(name)[0]
        expected = osp.normpath(osp.join(data_root, LIST_FOLDER))
        if not name.endswith('.txt') or osp.abspath(folder) != osp.abspath(expected):
            raise SystemExit(f'--split-list {split_list}: the test loop reads a split\'s list '
                             f'as {LIST_FOLDER}/<split>.txt of the data root {data_root}')
    path = osp.join(data_root, LIST_FOLDER, f'{split}.txt')
    if not osp.isfile(path):
        raise SystemExit(f'--split-list {split_list}: no frame list {path} (make the split with '
                         'tools/create_synthetic_openlane.py --split-name, '
                         'docs/data_preparation.md)')
    return split


def model_grid(cfg) -> dict:
    """The BEV grid of the model's height maps (``model.bev_grid``, else the grid of a
    ``HeightMapMetric`` of the test or validation evaluator)."""
    grid = cfg.get('model', {}).get('bev_grid')
    if grid is not None:
        return dict(grid)
    for name in ('test_evaluator', 'val_evaluator'):
        evaluator = cfg.get(name) or []
        for metric in [evaluator] if isinstance(evaluator, dict) else evaluator:
            if metric.get('type') == 'HeightMapMetric' and 'bev_grid' in metric:
                return dict(metric['bev_grid'])
    raise SystemExit(f'{cfg.filename}: neither model.bev_grid nor a HeightMapMetric bev_grid '
                     'in the test/validation evaluator')


def configure(cfg, args: argparse.Namespace) -> str:
    """Point the config's test loop at the checkpoint, the split and the binned metric.

    Returns:
        str: the evaluated split (``--split-list``) or ``'test_dataloader'``.
    """
    cfg.load_from = args.checkpoint
    split = 'test_dataloader'
    if args.split_list:
        data_root = cfg.val_dataloader.dataset.get('data_root') or cfg.get('data_root', '')
        split = split_from_list(args.split_list, data_root)
        point_test_at_split(cfg, split)
    cfg.test_evaluator = [dict(type='HeightMapMetric', bev_grid=model_grid(cfg),
                               range_bins=list(args.bins), prefix=PREFIX)]
    visualization = cfg.get('default_hooks', {}).get('visualization')
    if visualization is not None:
        visualization['draw'] = False  # figures are not what this tool is for
    return split


def range_rows(metrics: dict, bins) -> list:
    """One dict per bin: ``bin`` and the :data:`RANGE_KEYS` of ``metrics``."""
    rows = []
    for start, end in zip(bins[:-1], bins[1:]):
        stem = f'{PREFIX}/{range_bin_name(start, end)}/'
        row = {'bin': f'{start:g}-{end:g}'}
        row.update({key: metrics[stem + key] for key in RANGE_KEYS})
        rows.append(row)
    return rows


def _cell(value, fmt: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return 'n/a'
    return fmt.format(int(value) if fmt == '{:d}' else value)


def format_table(rows: list) -> str:
    """The per-bin table (``n/a``: no cells, or no GT / prediction variance for slope and
    corr)."""
    lines = [f'{"bin (m)":<10}' + ''.join(f'{header:>10}' for header, _, _ in COLUMNS)]
    for row in rows:
        cells = []
        for _, key, fmt in COLUMNS:
            if key is None:
                value = row['MAE'] / row['flat_MAE'] if row['flat_MAE'] > 0 else None
            else:
                value = row[key]
            cells.append(f'{_cell(value, fmt):>10}')
        lines.append(f'{row["bin"]:<10}' + ''.join(cells))
    return '\n'.join(lines)


def _json_value(value):
    return None if isinstance(value, float) and math.isnan(value) else value


def main(argv=None) -> None:
    args = parse_args(argv)
    cfg = load_config(args)
    split = configure(cfg, args)
    from mmengine.runner import Runner  # after the arguments: --help answers at once
    runner = Runner.from_cfg(cfg)
    metrics = runner.test()
    if runner.rank != 0:
        return
    rows = range_rows(metrics, args.bins)
    print(f'Height-map errors by forward range (m): {args.config}, {args.checkpoint}, '
          f'split {split}, {len(runner.test_dataloader.dataset)} frames')
    print(format_table(rows))
    print(f'whole grid: MAE {metrics[PREFIX + "/MAE"]:.3f}, RMSE {metrics[PREFIX + "/RMSE"]:.3f}'
          f', {metrics[PREFIX + "/cells"]} cells; slope < 1: heights shrunk toward flat ground')
    if args.out:
        report = dict(config=args.config, checkpoint=args.checkpoint, split=split,
                      frames=len(runner.test_dataloader.dataset), bins=list(args.bins),
                      rows=[{k: _json_value(v) for k, v in row.items()} for row in rows],
                      metrics={k: _json_value(v) for k, v in metrics.items()})
        with open(args.out, 'w') as handle:
            json.dump(report, handle, indent=2)
        print(f'wrote {args.out}')


if __name__ == '__main__':
    main()
