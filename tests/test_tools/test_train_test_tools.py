# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/train.py, tools/test.py and tools/dist_train.sh on a tiny synthetic set (CPU).

* test.py on a training run's checkpoint reproduces the metrics that run printed;
* a run stopped after its first epoch and restarted with --resume ends with the metrics of an
  uninterrupted run (deterministic mode);
* a 2-process gloo run (dist_train.sh) trains without DDP's layout and deprecation warnings
  (no ``Grad strides do not match bucket view strides``: a gradient DDP would have to copy into
  its bucket every step; no ``broadcast_buffers`` FutureWarning), and its distributed
  evaluation equals a 1-process evaluation of its checkpoint;
* ``--data-root`` alone points every loader and metric at the data, ``num_workers=0`` works
  without ``persistent_workers=False``, and ``test.py --format-only --out-dir`` writes one
  official prediction JSON per validation frame.

The runs pin the cosine schedule to 2 epochs, so the first epoch of the 2-epoch run is what a
1-epoch run stopped there leaves (a plain ``train_cfg.max_epochs`` override would move the
schedule's end with it): the resumed run starts from a copy of that run's ``epoch_1.pth``.

The height-map MAE is compared besides F1: it depends on every weight, so equal values mean
equal models, also when the tiny model finds few lanes. Values agree to float noise (different
batch splits change the last bits of the convolutions).
"""
import glob
import json
import os
import os.path as osp
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
CONFIG = 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'
KEYS = ('openlane/F1', 'openlane/recall', 'openlane/precision', 'openlane/x_error_close',
        'height_map/MAE', 'height_map/RMSE')
DDP_WARNINGS = ('Grad strides do not match bucket view strides', 'broadcast_buffers')


@pytest.fixture(scope='module')
def data_root(synthetic_set):
    """The session's synthetic set: 4 training and 2 validation frames (tests/conftest.py)."""
    return synthetic_set


def _options(data_root, max_epochs=2):
    return [
        '--data-root', data_root, '--cfg-options', 'train_dataloader.batch_size=2',
        'train_dataloader.num_workers=0', 'val_dataloader.num_workers=0',
        'test_dataloader.num_workers=0', f'train_cfg.max_epochs={max_epochs}',
        'param_scheduler.1.end=2', 'param_scheduler.1.T_max=2',
        'default_hooks.checkpoint.interval=1', 'randomness.deterministic=True',
        'env_cfg.dist_cfg.backend=gloo'
    ]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def _run(args, **env):
    environment = dict(os.environ, PYTHONPATH=str(REPO_ROOT), OMP_NUM_THREADS='1',
                       CUDA_VISIBLE_DEVICES='', **env)
    proc = subprocess.run(args, cwd=REPO_ROOT, env=environment, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    return proc


def _last_metrics(work_dir):
    """The last logged record holding evaluation metrics (val or test) in the work dir."""
    files = sorted(glob.glob(osp.join(work_dir, '*', 'vis_data', 'scalars.json')) +
                   glob.glob(osp.join(work_dir, '*', '*.json')), key=osp.getmtime)
    records = []
    for path in files:
        with open(path) as handle:
            records += [json.loads(line) for line in handle if 'openlane/F1' in line]
    assert records, f'no metrics logged under {work_dir}'
    return {key: records[-1][key] for key in KEYS}


def _assert_same(actual, expected, tol=1e-6):
    """Equal metrics up to float noise of different batch splits (NaN equals NaN)."""
    assert actual.keys() == expected.keys()
    for key in expected:
        assert actual[key] == pytest.approx(expected[key], abs=tol, nan_ok=True), key


def _train(work_dir, data_root, *extra, max_epochs=2):
    return _run([sys.executable, 'tools/train.py', CONFIG, '--work-dir', str(work_dir),
                 *extra, *_options(data_root, max_epochs)])


def _test(work_dir, checkpoint, data_root):
    _run([sys.executable, 'tools/test.py', CONFIG, str(checkpoint), '--work-dir', str(work_dir),
          *_options(data_root)])
    return _last_metrics(str(work_dir))


@pytest.mark.slow
def test_test_tool_reproduces_training_metrics_and_resume_matches(tmp_path, data_root):
    straight = tmp_path / 'straight'
    _train(straight, data_root)
    trained = _last_metrics(str(straight))
    _assert_same(_test(tmp_path / 'test', straight / 'epoch_2.pth', data_root), trained)

    resumed = tmp_path / 'resumed'
    resumed.mkdir()
    shutil.copy(straight / 'epoch_1.pth', resumed / 'epoch_1.pth')  # stopped after epoch 1
    (resumed / 'last_checkpoint').write_text(str(resumed / 'epoch_1.pth'))
    _train(resumed, data_root, '--resume')
    assert (resumed / 'epoch_2.pth').is_file()
    _assert_same(_last_metrics(str(resumed)), trained)

    predictions = tmp_path / 'predictions'
    _run([sys.executable, 'tools/test.py', CONFIG, str(straight / 'epoch_2.pth'), '--format-only',
          '--out-dir', str(predictions), '--work-dir', str(tmp_path / 'format'),
          *_options(data_root)])
    written = sorted(osp.relpath(p, predictions)
                     for p in glob.glob(str(predictions / '**' / '*.json'), recursive=True))
    with open(osp.join(data_root, 'lane3d_1000', 'test', 'validation.txt')) as handle:
        frames = sorted(line.strip()[:-len('.jpg')] + '.json' for line in handle)
    assert written == frames
    with open(predictions / frames[0]) as handle:
        assert set(json.load(handle)) >= {'file_path', 'lane_lines'}


@pytest.mark.slow
def test_two_process_gloo_training_and_evaluation(tmp_path, data_root):
    work_dir = tmp_path / 'dist'
    proc = _run(['bash', 'tools/dist_train.sh', CONFIG, '2', '--work-dir', str(work_dir),
                 *_options(data_root)],
                PORT=str(_free_port()), PYTHON=sys.executable)
    output = proc.stdout + proc.stderr
    # both ranks ran their training iterations (4 frames, batch 2 per rank: 1 per epoch)
    assert (work_dir / 'epoch_2.pth').is_file(), output[-3000:]
    assert 'Epoch(train) [2][1/1]' in output, output[-3000:]
    for warning in DDP_WARNINGS:
        assert warning not in output, f'{warning!r} printed:\n' + '\n'.join(
            line for line in output.splitlines() if warning in line)
    distributed = _last_metrics(str(work_dir))
    single = _test(tmp_path / 'single', work_dir / 'epoch_2.pth', data_root)
    _assert_same(distributed, single)
