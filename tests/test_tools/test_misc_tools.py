# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/misc (print_config, browse_dataset), tools/analysis_tools (analyze_logs, get_flops),
tools/benchmarks/benchmark_model.py --config and tools/test.py --show-dir."""
import json
import os
import runpy
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch
from mmengine.registry import init_default_scope

from projects.HSDF_Lane.hsdf_lane.registry import MODELS
from projects.HSDF_Lane.hsdf_lane.testing import get_model_cfg
from projects.HSDF_Lane.hsdf_lane.utils.model_profiling import (latency_summary,
                                                                parameter_counts)

REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT / 'tests' / 'test_apis'))
from lane_api_fixtures import synthetic_frame, write_tiny_config  # noqa: E402


def _tool(path):
    """The functions of a command-line tool (its ``__main__`` block not run)."""
    return SimpleNamespace(**runpy.run_path(str(REPO_ROOT / 'tools' / path),
                                            run_name=Path(path).stem))


analyze_logs = _tool('analysis_tools/analyze_logs.py')
benchmark_model = _tool('benchmarks/benchmark_model.py')
browse_dataset = _tool('misc/browse_dataset.py')
get_flops = _tool('analysis_tools/get_flops.py')
print_config = _tool('misc/print_config.py')

init_default_scope('mmdet3d')
DEMO_CONFIG = 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'


@pytest.fixture(scope='module')
def tiny_config(tmp_path_factory):
    return write_tiny_config(tmp_path_factory.mktemp('config'))


def test_print_config(capsys, tmp_path):
    saved = tmp_path / 'merged.py'
    cfg = print_config.main([str(REPO_ROOT / DEMO_CONFIG), '--cfg-options',
                             'train_cfg.max_epochs=7', '--save-path', str(saved)])
    out = capsys.readouterr().out
    assert "type='HSDFLane'" in out and 'max_epochs=7' in out
    assert cfg.train_cfg.max_epochs == 7 and saved.is_file()


def _write_log(path):
    lines = [dict(lr=1e-3, loss=2.0, time=9.0, epoch=1, iter=10, step=10),
             dict(lr=1e-3, loss=1.5, time=1.0, epoch=1, iter=20, step=20),
             dict(lr=1e-3, loss=1.2, time=2.0, epoch=1, iter=30, step=30),
             {'openlane/F1': 0.3, 'height_map/MAE': 0.5, 'step': 1},
             dict(lr=1e-3, loss=1.0, time=5.0, epoch=2, iter=10, step=40),
             dict(lr=1e-3, loss=0.8, time=4.0, epoch=2, iter=20, step=50),
             {'openlane/F1': 0.5, 'height_map/MAE': 0.4, 'step': 2}]
    path.write_text('\n'.join(json.dumps(line) for line in lines) + '\n')
    return str(path)


def test_analyze_logs(tmp_path):
    log = _write_log(tmp_path / 'scalars.json')
    records = analyze_logs.load_json_log(log)
    assert len(records['train']) == 5 and len(records['val']) == 2
    x, y, label = analyze_logs.curve(records, 'openlane/F1')
    assert x.tolist() == [1, 2] and y.tolist() == [0.3, 0.5] and label == 'epoch'
    out = tmp_path / 'curves.png'
    analyze_logs.main(['plot_curve', log, '--keys', 'loss', 'openlane/F1', '--out', str(out)])
    assert cv2.imread(str(out)).shape[1] == 1000  # 2 panels x 5 in x 100 dpi
    summary = analyze_logs.main(['cal_train_time', log])[0]
    # first record of every epoch is left out: epoch 1 -> (1 + 2) / 2, epoch 2 -> 4
    assert summary['per_epoch'] == {1: 1.5, 2: 4.0}
    assert summary['mean'] == pytest.approx(2.75)
    with_outliers = analyze_logs.main(['cal_train_time', log, '--include-outliers'])[0]
    assert with_outliers['per_epoch'] == {1: 4.0, 2: 4.5}
    with pytest.raises(KeyError, match='nothing'):
        analyze_logs.main(['plot_curve', log, '--keys', 'nothing', '--out', str(out)])


def test_plot_curve_without_out_on_a_headless_machine(tmp_path):
    """No display, no --out: the curves go to curves.png next to the log, and it says so."""
    log = _write_log(tmp_path / 'scalars.json')
    env = {k: v for k, v in os.environ.items() if k not in ('DISPLAY', 'WAYLAND_DISPLAY')}
    env['MPLBACKEND'] = 'Agg'
    proc = subprocess.run([sys.executable, 'tools/analysis_tools/analyze_logs.py', 'plot_curve',
                           log, '--keys', 'loss'], cwd=REPO_ROOT, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    written = tmp_path / 'curves.png'
    assert 'cannot open a window' in proc.stdout and str(written) in proc.stdout
    assert cv2.imread(str(written)).shape[1] == 500  # 1 panel x 5 in x 100 dpi


@pytest.mark.parametrize('model_base, expected', [('hsdf-lane_r50.py', 28348082),
                                                  ('hsdf-lane_r50-fpn.py', 31253522)])
def test_thop_style_parameters_match_the_papers_table(model_base, expected):
    """thop.profile counts of the official models (28.35 M / 31.25 M in the paper's table)."""
    model = MODELS.build(get_model_cfg(model_base, official=True))
    counts = parameter_counts(model)
    assert counts['thop'] == expected
    aux = sum(p.numel() for p in model.aux_head_2d.parameters())
    assert counts['inference'] == counts['total'] - aux
    assert counts['thop_inference'] == expected - aux  # the 2D head is plain conv/BN layers


def test_get_flops_any_config(tiny_config):
    result = get_flops.main([tiny_config])
    with_aux = get_flops.main([tiny_config, '--with-aux-head'])
    assert 0 < result['macs'] < with_aux['macs']
    assert result['params']['total'] > result['params']['inference']


def test_benchmark_model_of_a_config(tiny_config, tmp_path, capsys):
    """"network" is the same predict runs less their post-processing, on the path timed."""
    out = tmp_path / 'bench.json'
    results = benchmark_model.main(['--config', tiny_config, '--paths', 'before', 'exact',
                                    '--warmup', '0', '--repeats', '3', '--threads', '1',
                                    '--out', str(out)])
    result = results[tiny_config]
    for row in result['paths'].values():
        predict, network = row['latency'], row['network']
        for key in ('mean_ms', 'p50_ms', 'p90_ms', 'p99_ms'):
            assert 0 < network[key] < predict[key]
        assert predict['p50_ms'] <= predict['p90_ms'] <= predict['p99_ms']
        assert predict['fps'] == pytest.approx(1e3 / predict['mean_ms'])
        assert row['stages']['post-processing'] > 0
    assert result['paths']['exact']['height_diff_before'] < 1e-3
    assert result['macs_training_graph'] == get_flops.main([tiny_config])['macs']
    assert result['params']['total'] > result['params']['inference']
    assert json.loads(out.read_text())[tiny_config]['input_size'] == result['input_size']
    printed = capsys.readouterr().out
    assert 'exact path, network (no post-processing)' in printed
    assert 'exact / before, same process' in printed


def test_latency_summary_by_hand():
    summary = latency_summary([0.1, 0.2, 0.3, 0.4])
    assert summary['fps'] == pytest.approx(4.0)
    assert summary['mean_ms'] == pytest.approx(250.0)
    assert summary['p50_ms'] == pytest.approx(250.0)


@pytest.fixture(scope='module')
def synthetic(tmp_path_factory):
    return synthetic_frame(tmp_path_factory.mktemp('synthetic'))


def _data_options(root):
    return [f'{split}_dataloader.dataset.data_root={root}' for split in ('train', 'val', 'test')] \
        + [f'val_evaluator.0.data_root={root}', f'test_evaluator.0.data_root={root}',
           'test_dataloader.num_workers=0', 'test_dataloader.persistent_workers=False',
           'val_dataloader.num_workers=0', 'val_dataloader.persistent_workers=False']


def test_browse_dataset(synthetic, tmp_path):
    written = browse_dataset.main([str(REPO_ROOT / DEMO_CONFIG), '--output-dir', str(tmp_path),
                                   '--split', 'val', '--cfg-options',
                                   *_data_options(synthetic['root'])])
    assert len(written) == 1
    assert written[0] == str(tmp_path / (os.path.splitext(synthetic['file_path'])[0] + '.png'))
    figure = cv2.imread(written[0])
    assert figure.shape[0] == 720 and figure.shape[2] == 3
    # GT lanes are drawn in red on the image panel
    red = (figure[..., 2] > 200) & (figure[..., 1] < 60) & (figure[..., 0] < 60)
    assert red.sum() > 50


@pytest.mark.slow
def test_test_py_show_dir(synthetic, tmp_path):
    from projects.HSDF_Lane.hsdf_lane.apis import init_lane_model
    torch.manual_seed(0)
    model = init_lane_model(str(REPO_ROOT / DEMO_CONFIG))
    checkpoint = tmp_path / 'random.pth'
    torch.save(dict(state_dict=model.state_dict(), meta=dict()), checkpoint)
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), OMP_NUM_THREADS='1',
               CUDA_VISIBLE_DEVICES='')
    proc = subprocess.run([
        sys.executable, 'tools/test.py', DEMO_CONFIG, str(checkpoint), '--work-dir',
        str(tmp_path / 'work'), '--show-dir', 'figures', '--show-interval', '1',
        '--cfg-options', *_data_options(synthetic['root'])
    ], cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    figures = list((tmp_path / 'work').glob('*/figures/**/*.png'))
    assert len(figures) == 1
    assert np.asarray(cv2.imread(str(figures[0]))).shape[0] == 720
    assert 'constrained_layout not applied' not in proc.stdout + proc.stderr
