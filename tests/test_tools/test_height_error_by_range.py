# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/analysis_tools/height_error_by_range.py: the config it runs (split list, binned metric
on the model grid), the table, and a run of a random demo model on a tiny generated set with
its style-shifted split."""
import json
import math
import runpy
from pathlib import Path
from types import SimpleNamespace

import pytest

from projects.HSDF_Lane.hsdf_lane_core import tool_config as common

REPO_ROOT = Path(__file__).resolve().parents[2]
tool = SimpleNamespace(**runpy.run_path(
    str(REPO_ROOT / 'tools' / 'analysis_tools' / 'height_error_by_range.py'),
    run_name='height_error_by_range'))

DEMO = 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'
BINS = ('3-20', '20-40', '40-60', '60-80', '80-103')


def _load(data_root, **extra):
    args = tool.parse_args([str(REPO_ROOT / DEMO), 'ckpt.pth', '--data-root', str(data_root)] +
                           [item for key, value in extra.items() for item in (key, value)])
    return args, common.load_config(args)


def _lists(root, *splits):
    folder = root / 'lane3d_1000' / 'test'
    folder.mkdir(parents=True)
    for split in splits:
        (folder / f'{split}.txt').write_text('validation/segment-0/0.jpg\n')


def test_configure_points_the_test_loop_at_the_split_and_bins(tmp_path):
    _lists(tmp_path, 'validation_shifted')
    args, cfg = _load(tmp_path, **{'--split-list': 'lane3d_1000/test/validation_shifted.txt'})
    assert tool.configure(cfg, args) == 'validation_shifted'
    dataset = cfg.test_dataloader.dataset
    assert dataset.scenario_list == 'lane3d_1000/test/validation_shifted.txt'
    assert dataset.data_root == str(tmp_path)
    (metric, ) = cfg.test_evaluator
    assert metric['type'] == 'HeightMapMetric'
    assert metric['range_bins'] == [3.0, 20.0, 40.0, 60.0, 80.0, 103.0]
    assert metric['bev_grid'] == dict(cfg.model.bev_grid) and metric['bev_grid']['resolution'] == 1
    assert cfg.load_from == 'ckpt.pth' and cfg.default_hooks.visualization.draw is False
    # the bare split name and an absolute path name the same list
    assert tool.split_from_list('validation_shifted', str(tmp_path)) == 'validation_shifted'
    absolute = str(tmp_path / 'lane3d_1000' / 'test' / 'validation_shifted.txt')
    assert tool.split_from_list(absolute, str(tmp_path)) == 'validation_shifted'
    # without --split-list the config's test loader stays
    args, cfg = _load(tmp_path)
    assert tool.configure(cfg, args) == 'test_dataloader'
    assert 'scenario_list' not in cfg.test_dataloader.dataset


def test_bad_split_lists_and_bins_are_named(tmp_path, capsys):
    _lists(tmp_path, 'validation')
    with pytest.raises(SystemExit, match='no frame list .*other.txt'):
        tool.split_from_list('other', str(tmp_path))
    with pytest.raises(SystemExit, match='reads a split.s list as lane3d_1000/test/<split>.txt'):
        tool.split_from_list('lists/validation.txt', str(tmp_path))
    with pytest.raises(SystemExit):
        tool.parse_args([DEMO, 'ckpt.pth', '--bins', '3', '3', '20'])
    assert 'strictly increasing' in capsys.readouterr().err


def test_table_rows_and_missing_values():
    metrics = {f'height_map/range_0-2/{key}': value for key, value in
               dict(MAE=0.5, RMSE=0.6, cells=4, flat_MAE=1.0, bias=-0.25, slope=0.4,
                    intercept=0.3, corr=float('nan')).items()}
    metrics.update({f'height_map/range_2-5/{key}': value for key, value in
                    dict(MAE=0.0, RMSE=0.0, cells=0, flat_MAE=0.0, bias=0.0,
                         slope=float('nan'), intercept=float('nan'),
                         corr=float('nan')).items()})
    rows = tool.range_rows(metrics, [0.0, 2.0, 5.0])
    assert [row['bin'] for row in rows] == ['0-2', '2-5'] and rows[0]['slope'] == 0.4
    header, first, second = tool.format_table(rows).splitlines()
    assert header.split() == ['bin', '(m)', 'cells', 'MAE', 'RMSE', 'flat', 'MAE', 'MAE/flat',
                              'bias', 'slope', 'corr']
    assert first.split() == ['0-2', '4', '0.500', '0.600', '1.000', '0.50', '-0.250', '0.400',
                             'n/a']
    assert second.split() == ['2-5', '0', '0.000', '0.000', '0.000', 'n/a', '+0.000', 'n/a',
                              'n/a']


@pytest.mark.slow
def test_run_on_a_tiny_set_and_its_shifted_split(tmp_path, capsys):
    """About 6 s on 2 cores (in this process): 4 training / 4 validation / 2 shifted frames at
    192 x 128, a randomly initialised demo model."""
    import torch

    from projects.HSDF_Lane.hsdf_lane.apis import init_lane_model
    from projects.HSDF_Lane.synthetic_openlane import (generate_synthetic_openlane,
                                                       style_config)
    root = tmp_path / 'data'
    generate_synthetic_openlane(str(root), 4, 4, seed=1, image_size=(192, 128), progress=False)
    generate_synthetic_openlane(str(root), 0, 2, seed=1, image_size=(192, 128), progress=False,
                                scene_config=style_config('shifted'),
                                val_split='validation_shifted')
    torch.manual_seed(0)
    checkpoint = tmp_path / 'random.pth'
    torch.save(dict(state_dict=init_lane_model(str(REPO_ROOT / DEMO)).state_dict(), meta={}),
               checkpoint)
    out = tmp_path / 'ranges.json'
    capsys.readouterr()
    tool.main([str(REPO_ROOT / DEMO), str(checkpoint), '--data-root', str(root), '--work-dir',
               str(tmp_path / 'work'), '--split-list', 'validation_shifted', '--out', str(out),
               '--cfg-options', 'test_dataloader.num_workers=0', 'val_dataloader.num_workers=0'])
    printed = capsys.readouterr().out
    lines = printed.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith('bin (m)'))
    assert 'split validation_shifted, 2 frames' in lines[start - 1]
    assert [line.split()[0] for line in lines[start + 1:start + 6]] == list(BINS)
    report = json.loads(out.read_text())
    assert report['split'] == 'validation_shifted' and report['frames'] == 2
    assert [row['bin'] for row in report['rows']] == list(BINS)
    cells = 0
    for name in BINS:
        for key in tool.RANGE_KEYS:
            assert f'height_map/range_{name}/{key}' in report['metrics']
        row = report['rows'][BINS.index(name)]
        assert row['cells'] > 0 and math.isfinite(row['slope'])
        assert row['MAE'] == report['metrics'][f'height_map/range_{name}/MAE']
        cells += row['cells']
    assert cells == report['metrics']['height_map/cells']  # the bins tile the 3-103 m grid
