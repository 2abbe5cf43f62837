# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The paper's ablation tables at the CPU-demo scale: the rows, their configs and the table.

``tools/analysis_tools/run_ablation.py`` is the command line and says what each table holds.
:data:`TABLES` lists every row (its full-scale config, the switches of
``configs/_base_/ablations/hsdf-lane_ablation-switches.py`` it applies and the numbers the paper
reports); :func:`row_config` builds a row's small-scale config from the demo config,
:func:`run_row` trains and evaluates it, :func:`run_ablation` runs the rows asked and writes
their metrics and the table (:func:`format_table`) under the work dir.
"""
import json
import os
import os.path as osp
import re
import time
from argparse import Namespace
from typing import Callable, Dict, List, Optional, Tuple

from mmengine.config import Config
from mmengine.runner import Runner

SWITCHES = 'configs/_base_/ablations/hsdf-lane_ablation-switches.py'
ABLATIONS = 'configs/hsdf_lane/ablations/'
P300 = ABLATIONS + 'hsdf-lane_r50_8xb4-24e_openlane-300_'
P1000 = ABLATIONS + 'hsdf-lane_r50_8xb4-24e_openlane-1000_'

#: metric columns: (header, key in the evaluator output, format)
LANE_COLUMNS = [('F1', 'openlane/F1', '{:.3f}'), ('x near', 'openlane/x_error_close', '{:.3f}'),
                ('x far', 'openlane/x_error_far', '{:.3f}'),
                ('z near', 'openlane/z_error_close', '{:.3f}'),
                ('z far', 'openlane/z_error_far', '{:.3f}')]
HEIGHT_COLUMNS = [('MAE', 'height_map/MAE', '{:.3f}'), ('RMSE', 'height_map/RMSE', '{:.3f}')]
HEIGHT_RANGE_COLUMNS = [('close MAE', 'height_map/close/MAE', '{:.3f}'),
                        ('close RMSE', 'height_map/close/RMSE', '{:.3f}'),
                        ('far MAE', 'height_map/far/MAE', '{:.3f}'),
                        ('far RMSE', 'height_map/far/RMSE', '{:.3f}')]

Row = Tuple[str, str, List[str], Dict[str, float]]  # name, config, switches, paper numbers


def direct_regression(cfg: Config) -> dict:
    """Model override replacing the HSDF by DirectHeightViewTransform at this config's scale."""
    view = cfg.model.view_transform
    return dict(view_transform=dict(
        _delete_=True, type='DirectHeightViewTransform', in_channels=view.in_channels,
        sampler=view.sampler.to_dict(), loss_render=view.loss_render.to_dict(),
        compress_channels=view.field.compress_channels,
        hidden_channels=view.field.hidden_channels))


#: table -> rows; the paper's numbers as reported (F1 in %, metres)
TABLES: Dict[str, dict] = dict(
    components=dict(
        title='Component ablation (paper: OpenLane-300)',
        columns=LANE_COLUMNS + HEIGHT_COLUMNS,
        rows=[
            ('A: L_eik only', P300 + 'abl-a.py', ['no_lspe', 'no_height_loss'],
             dict(F1=71.8, MAE=0.512, RMSE=0.648)),
            ('B: L_H only', P300 + 'abl-b.py', ['no_lspe', 'no_eikonal'],
             dict(F1=74.2, MAE=0.161, RMSE=0.333)),
            ('C: L_eik + L_H', P300 + 'abl-c.py', ['no_lspe'], dict(F1=74.7, MAE=0.157,
                                                                    RMSE=0.286)),
            ('D: + LSPE (full)', P300 + 'abl-d.py', [], dict(F1=75.6, MAE=0.158, RMSE=0.326)),
        ]),
    lspe=dict(
        title='LSPE design ablation (paper: full OpenLane)',
        columns=LANE_COLUMNS + HEIGHT_COLUMNS,
        rows=[
            ('A: no LSPE', P1000 + 'lspe-a-none.py', ['no_lspe'], dict(F1=65.9)),
            ('B: MLP', P1000 + 'lspe-b-mlp.py', ['lspe_mlp'], dict(F1=65.7)),
            ('C: concat', P1000 + 'lspe-c-concat.py', ['lspe_concat'], dict(F1=66.0)),
            ('D: vector (ours)', P1000 + 'lspe-d-vector.py', [], dict(F1=66.3)),
        ]),
    height=dict(
        title='HSDF formulation ablation, height supervision only (paper: full OpenLane)',
        columns=HEIGHT_COLUMNS + HEIGHT_RANGE_COLUMNS,
        rows=[
            ('Direct regression', P1000 + 'height-only_direct-regression.py',
             ['height_supervision_only', direct_regression],
             {'MAE': 0.183, 'RMSE': 0.524, 'close MAE': 0.144, 'close RMSE': 0.244,
              'far MAE': 0.231, 'far RMSE': 0.737}),
            ('HSDF w/o L_eik', P1000 + 'height-only_hsdf-no-eikonal.py',
             ['height_supervision_only', 'no_eikonal'],
             {'MAE': 0.159, 'RMSE': 0.347, 'close MAE': 0.123, 'close RMSE': 0.208,
              'far MAE': 0.204, 'far RMSE': 0.465}),
            ('HSDF (ours)', P1000 + 'height-only_hsdf.py', ['height_supervision_only'],
             {'MAE': 0.157, 'RMSE': 0.331, 'close MAE': 0.124, 'close RMSE': 0.210,
              'far MAE': 0.199, 'far RMSE': 0.436}),
        ]),
)


def row_config(args: Namespace, switches: Config, overrides: list,
               work_dir: str) -> Config:
    """The small-scale config of one row."""
    cfg = Config.fromfile(args.config)
    cfg.merge_from_dict(dict(model=switches.full_scale_forms.to_dict()))
    if args.cfg_options:
        cfg.merge_from_dict(args.cfg_options)
    data_root = args.data.rstrip('/') + '/'
    for loader in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        cfg[loader].dataset.data_root = data_root
    for metric in cfg.val_evaluator:
        if 'data_root' in metric:
            metric.data_root = data_root
    cfg.test_evaluator = cfg.val_evaluator
    if args.num_train_frames:
        cfg.train_dataloader.dataset.indices = args.num_train_frames
    if args.num_val_frames:
        cfg.val_dataloader.dataset.indices = args.num_val_frames
    if args.epochs:
        set_epochs(cfg, args.epochs)
    # no validation inside the training loop: the final evaluation is run explicitly after it
    cfg.train_cfg.val_interval = cfg.train_cfg.max_epochs + 1
    cfg.train_cfg.val_begin = cfg.train_cfg.max_epochs + 1
    for override in overrides:
        model = override(cfg) if callable(override) else switches[override].to_dict()
        cfg.merge_from_dict(dict(model=model))
    cfg.work_dir = work_dir
    cfg.launcher = 'none'
    return cfg


def set_epochs(cfg: Config, epochs: int) -> None:
    """Shorten the schedule: epoch count, epoch-based scheduler ends, checkpoint interval."""
    cfg.train_cfg.max_epochs = epochs
    for scheduler in cfg.param_scheduler:
        if scheduler.get('by_epoch', True):
            scheduler.end = epochs
            if 'T_max' in scheduler:
                scheduler.T_max = epochs
    cfg.default_hooks.checkpoint.interval = epochs


def run_row(cfg: Config) -> Dict[str, float]:
    """Train, evaluate and return the metrics (plus ``train_seconds``)."""
    runner = Runner.from_cfg(cfg)
    start = time.perf_counter()
    runner.train()
    seconds = time.perf_counter() - start
    metrics = {key: float(value) for key, value in runner.val_loop.run().items()
               if isinstance(value, (int, float))}
    metrics['train_seconds'] = seconds
    return metrics


def format_table(table: dict, results: List[Tuple[str, Dict[str, float]]]) -> str:
    """Markdown table: every row measured, then the same row as reported by the paper."""
    columns = table['columns']
    header = '| row | source | ' + ' | '.join(name for name, _, _ in columns) + ' |'
    lines = [header, '|' + '---|' * (len(columns) + 2)]
    paper = {name: numbers for name, _, _, numbers in table['rows']}
    for name, metrics in results:
        cells = []
        for col, key, fmt in columns:
            value = metrics.get(key)
            if col == 'F1' and value is not None:
                value = 100.0 * value
                fmt = '{:.1f}'
            cells.append(fmt.format(value) if value is not None else '-')
        lines.append(f'| {name} | this run | ' + ' | '.join(cells) + ' |')
        reported = [str(paper[name].get(col, '-')) for col, _, _ in columns]
        lines.append(f'| {name} | paper (reported) | ' + ' | '.join(reported) + ' |')
    return '\n'.join(lines)


def select_rows(rows: List[Row], wanted: Optional[List[str]]) -> List[Row]:
    """The rows whose names start with one of ``wanted`` (every row when it is empty)."""
    if not wanted:
        return rows
    picked = [row for row in rows if any(row[0].startswith(w) for w in wanted)]
    if not picked:
        raise SystemExit(f'--rows {wanted} matches none of {[row[0] for row in rows]}')
    return picked


def run_ablation(args: Namespace,
                 runner_fn: Callable[[Config], Dict[str, float]] = run_row) -> List[tuple]:
    """Build, run (``runner_fn``) and report every row of ``args.table`` that ``args.rows``
    selects; paths are relative to the working directory (the tool runs from the repository).

    Args:
        args (Namespace): ``table``, ``data``, ``config``, ``epochs``, ``num_train_frames``,
            ``num_val_frames``, ``rows``, ``work_dir`` and ``cfg_options`` (a dict) of the tool.
        runner_fn (Callable): config -> metrics of the row.

    Returns:
        list[tuple[str, dict]]: (row name, metrics) per row run.
    """
    table = TABLES[args.table]
    switches = Config.fromfile(SWITCHES)
    results = []
    for name, config, overrides, _ in select_rows(table['rows'], args.rows):
        slug = re.sub(r'[^a-z0-9]+', '-', name.split(':')[0].lower()).strip('-')
        work_dir = osp.join(args.work_dir, args.table, slug)
        cfg = row_config(args, switches, overrides, work_dir)
        print(f'==> {args.table} row "{name}" (full-scale config: {config}) -> {work_dir}')
        metrics = runner_fn(cfg)
        results.append((name, metrics))
        os.makedirs(work_dir, exist_ok=True)
        with open(osp.join(work_dir, 'metrics.json'), 'w') as handle:
            json.dump(dict(row=name, config=config, metrics=metrics), handle, indent=2)
    text = format_table(table, results)
    out = osp.join(args.work_dir, f'{args.table}.md')
    with open(out, 'w') as handle:
        handle.write(f'{table["title"]}\n\n{text}\n')
    print(f'\n==> {table["title"]}; this run: {args.config} on {args.data}, '
          f'{args.epochs or "config"} epoch(s)\n{text}\n==> wrote {out}')
    return results
