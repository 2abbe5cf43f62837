# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The shifted style taken apart: a checkpoint on the validation drives, one factor changed.

``tools/analysis_tools/style_factors.py`` is the command line and says what each split is.
:func:`ensure_split` generates a factor's split into a root of its own unless it is there
(the root's split record decides), :func:`evaluate_split` scores the checkpoint on a split
through the config's test loop with the main job's figures (``cpu_demo.split_summary``) and
the slope of predicted on GT height per forward range, and :func:`style_factors` does both for
every factor asked. Not imported by the plugin's ``__init__`` (it imports the generator).
"""
import copy
import os.path as osp
from typing import Dict, Optional, Sequence, Tuple

from mmengine.runner import Runner

from projects.HSDF_Lane.synthetic_openlane import (ExistingSetError, SyntheticSceneConfig,
                                                   apply_overrides, check_root,
                                                   generate_synthetic_openlane, planned_splits)
from projects.HSDF_Lane.synthetic_openlane.styles import SCENE_STYLES, SHIFTED_FACTORS
from projects.HSDF_Lane.hsdf_lane_core.tool_config import point_test_at_split
from .cpu_demo import split_summary

#: the rows beside one per factor group: the validation split itself, the image size alone,
#: the whole shifted style
VALIDATION, IMAGE_SIZE, ALL = 'validation', 'image_size', 'all'
SPLIT_PREFIX = 'factor_'
RANGE_BINS = (3.0, 20.0, 40.0, 60.0, 80.0, 103.0)
#: the printed columns: (header, summary key, format)
COLUMNS = (('F1', 'F1', '{:.3f}'), ('recall', 'recall', '{:.3f}'),
           ('precision', 'precision', '{:.3f}'), ('x close', 'x_error_close', '{:.3f}'),
           ('x far', 'x_error_far', '{:.3f}'), ('z close', 'z_error_close', '{:.3f}'),
           ('z far', 'z_error_far', '{:.3f}'), ('MAE', 'height_mae', '{:.3f}'),
           ('flat', 'flat_ground_height_mae', '{:.3f}'), ('MAE/flat', 'height_to_flat_ratio',
                                                          '{:.2f}'))


def factor_overrides() -> Dict[str, Optional[dict]]:
    """name -> the scene-config overrides of its split (None: the validation split as it is),
    in the printed order."""
    splits = {VALIDATION: None}
    splits.update(SHIFTED_FACTORS)
    splits[IMAGE_SIZE] = {}
    splits[ALL] = SCENE_STYLES['shifted']
    return splits


def ensure_split(factor_root: str, name: str, overrides: dict, num_frames: int,
                 image_size: Tuple[int, int], seed: int = 0, workers: int = 2) -> str:
    """Generate the split of factor ``name`` into ``factor_root`` unless it is there, made the
    same way (the root's split record; a split made otherwise is refused).

    Args:
        factor_root (str): root of the factor splits.
        name (str): the factor (a key of :func:`factor_overrides`).
        overrides (dict): its scene-config overrides.
        num_frames (int): frames of the split (those of the first validation drives).
        image_size (tuple[int, int]): (W, H) of its images.
        seed (int): the dataset seed.
        workers (int): generator processes.

    Returns:
        str: the split's name.
    """
    split = SPLIT_PREFIX + name
    options = dict(seed=seed, image_size=tuple(image_size),
                   scene_config=apply_overrides(SyntheticSceneConfig(), overrides),
                   val_split=split, val_seed_split=VALIDATION)
    try:
        there = check_root(factor_root, planned_splits(0, num_frames, **options))
    except ExistingSetError as error:
        raise SystemExit(f'style_factors.py: {error}; pass the same --num-frames/--image-size/'
                         '--seed or another --factor-root')
    if there:
        print(f'==> using {split} in {factor_root}')
        return split
    print(f'==> generating {split} ({num_frames} frames) into {factor_root}')
    generate_synthetic_openlane(factor_root, 0, num_frames, workers=workers, progress=False,
                                **options)
    return split


def point_at_root(cfg, root: str) -> None:
    """Make the test loader and the OpenLane metrics read ``root`` (a factor split's)."""
    cfg.test_dataloader.dataset['data_root'] = root
    for metric in cfg.test_evaluator:
        if 'data_root' in metric:
            metric['data_root'] = root


def evaluate_split(cfg, checkpoint: str, split: str, factor_root: str) -> dict:
    """The main job's summary figures of ``checkpoint`` on ``split`` (the validation split of
    the config's data root, or a split of ``factor_root``), plus ``slopes``: range -> slope of
    predicted on GT height. ``cfg`` is left as it is."""
    cfg = copy.deepcopy(cfg)
    cfg.load_from = checkpoint
    if split == VALIDATION:
        cfg.test_dataloader = copy.deepcopy(cfg.val_dataloader)
        cfg.test_evaluator = copy.deepcopy(cfg.val_evaluator)
    else:
        point_test_at_split(cfg, split)
    evaluators = [metric for metric in copy.deepcopy(cfg.test_evaluator)
                  if metric.get('type') != 'HeightMapMetric']
    cfg.test_evaluator = evaluators
    if split != VALIDATION:
        point_at_root(cfg, factor_root)
    evaluators.append(dict(type='HeightMapMetric', bev_grid=dict(cfg.model.bev_grid),
                           range_bins=list(RANGE_BINS), prefix='height_map'))
    cfg.test_evaluator = evaluators
    visualization = cfg.get('default_hooks', {}).get('visualization')
    if visualization is not None:
        visualization['draw'] = False
    runner = Runner.from_cfg(cfg)
    metrics = runner.test()
    summary = split_summary(metrics, runner.test_dataloader.dataset)
    summary['slopes'] = {
        f'{a:g}-{b:g}': metrics[f'height_map/range_{a:g}-{b:g}/slope']
        for a, b in zip(RANGE_BINS[:-1], RANGE_BINS[1:])}
    return summary


def style_factors(cfg, checkpoint: str, factors: Sequence[str], factor_root: Optional[str],
                  num_frames: int, image_size: Tuple[int, int],
                  shifted_image_size: Tuple[int, int], seed: int = 0,
                  workers: int = 2) -> dict:
    """Generate the factor splits asked (unless there) and evaluate the checkpoint on each.

    Args:
        cfg (Config): the loaded config (its validation loader names the data root).
        checkpoint (str): checkpoint file.
        factors (Sequence[str]): keys of :func:`factor_overrides`, in the order to report.
        factor_root (str, optional): root of the factor splits (default: the data root
            followed by ``_factors``); never the data root.
        num_frames (int): frames per factor split.
        image_size (tuple[int, int]): (W, H) of the factor splits.
        shifted_image_size (tuple[int, int]): (W, H) of the ``image_size`` split.
        seed (int): the dataset seed.
        workers (int): generator processes.

    Returns:
        dict: ``data_root``, ``factor_root``, ``splits`` (factor -> split name) and
        ``results`` (factor -> :func:`evaluate_split` figures).
    """
    data_root = cfg.val_dataloader.dataset.get('data_root') or cfg.get('data_root', '')
    factor_root = factor_root or data_root.rstrip('/\\') + '_factors'
    if osp.abspath(factor_root) == osp.abspath(data_root):
        raise SystemExit('style_factors.py: --factor-root must not be the data root '
                         f'{data_root} (the tool never writes into a set it did not make)')
    overrides = factor_overrides()
    splits = {name: VALIDATION if overrides[name] is None else
              ensure_split(factor_root, name, overrides[name], num_frames,
                           shifted_image_size if name == IMAGE_SIZE else image_size, seed,
                           workers) for name in factors}
    results = {name: evaluate_split(cfg, checkpoint, split, factor_root)
               for name, split in splits.items()}
    return dict(data_root=data_root, factor_root=factor_root, splits=splits, results=results)


def format_table(results: dict) -> str:
    """One row per split: the :data:`COLUMNS` and the per-range slopes."""
    bins = list(next(iter(results.values()))['slopes'])
    header = f'{"split":<15}' + ''.join(f'{h:>10}' for h, _, _ in COLUMNS)
    header += '  slopes ' + ' / '.join(bins) + ' m'
    lines = [header]
    for name, row in results.items():
        cells = ''.join(f'{fmt.format(row[key]):>10}' for _, key, fmt in COLUMNS)
        slopes = ' / '.join(f'{row["slopes"][b]:.2f}' for b in bins)
        lines.append(f'{name:<15}{cells}  {slopes}')
    return '\n'.join(lines)
