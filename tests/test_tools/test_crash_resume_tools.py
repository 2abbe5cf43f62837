# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Crashes for real, on the CPU demo config and a tiny synthetic set (subprocesses):

* a training killed with SIGKILL in the middle of an epoch, whose latest checkpoint is then
  truncated, resumes with ``--resume`` (naming the corrupt file and falling back to the one
  before) and ends with exactly the weights of an uninterrupted run, its log continuing the
  iteration count;
* a NaN injected through a loss weight stops ``tools/train.py`` naming the loss term and the
  batch's files, without writing a checkpoint;
* under ``torchrun`` with 2 gloo processes, a rank that meets an unreadable image makes the
  whole job exit non-zero with the error (no hang), and a 2-process evaluation of a 3-frame
  set equals the 1-process one.
"""
import glob
import json
import os
import os.path as osp
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from projects.HSDF_Lane.synthetic_openlane import generate_synthetic_openlane
from projects.HSDF_Lane.hsdf_lane.engine.mmengine_compat import load_local_checkpoint

# one pytest-xdist worker runs this file (its module fixtures train once there)
pytestmark = pytest.mark.xdist_group('crash_resume')

REPO_ROOT = Path(__file__).resolve().parents[2]
CONFIG = 'configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py'
ITERS_PER_EPOCH = 6


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def _env(**extra):
    return dict(os.environ, PYTHONPATH=str(REPO_ROOT), OMP_NUM_THREADS='1',
                CUDA_VISIBLE_DEVICES='', **extra)


def _options(data_root, max_epochs, batch_size=1, val_interval=100):
    return [
        f'train_dataloader.dataset.data_root={data_root}',
        f'val_dataloader.dataset.data_root={data_root}',
        f'test_dataloader.dataset.data_root={data_root}',
        f'val_evaluator.0.data_root={data_root}', f'test_evaluator.0.data_root={data_root}',
        f'train_dataloader.batch_size={batch_size}', 'train_dataloader.num_workers=0',
        'train_dataloader.persistent_workers=False', 'val_dataloader.num_workers=0',
        'val_dataloader.persistent_workers=False', 'test_dataloader.num_workers=0',
        'test_dataloader.persistent_workers=False', f'train_cfg.max_epochs={max_epochs}',
        f'train_cfg.val_interval={val_interval}', 'default_hooks.checkpoint.interval=1',
        'default_hooks.logger.interval=1', 'randomness.deterministic=True',
        'env_cfg.dist_cfg.backend=gloo'
    ]


def _train_cmd(work_dir, data_root, *extra, max_epochs=3, options=()):
    return [sys.executable, 'tools/train.py', CONFIG, '--work-dir', str(work_dir), *extra,
            '--cfg-options', *_options(data_root, max_epochs), *options]


def _run(args, expect_ok=True, timeout=900, **env):
    proc = subprocess.run(args, cwd=REPO_ROOT, env=_env(**env), capture_output=True, text=True,
                          timeout=timeout)
    if expect_ok:
        assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    return proc


def _state_dict(path):
    return load_local_checkpoint(str(path), map_location='cpu')['state_dict']


def _max_abs_diff(path_a, path_b) -> float:
    a, b = _state_dict(path_a), _state_dict(path_b)
    assert a.keys() == b.keys()
    return max((a[k].double() - b[k].double()).abs().max().item() for k in a if a[k].numel())


def _train_records(work_dir):
    """(timestamp folder, train records of its scalars.json) per run, oldest first."""
    runs = []
    for path in sorted(glob.glob(osp.join(str(work_dir), '*', 'vis_data', 'scalars.json'))):
        with open(path) as handle:
            records = [json.loads(line) for line in handle]
        runs.append((path, [r for r in records if 'loss' in r]))
    return runs


@pytest.fixture(scope='module')
def data_root(tmp_path_factory):
    root = str(tmp_path_factory.mktemp('synthetic_crash'))
    generate_synthetic_openlane(root, ITERS_PER_EPOCH, 3, seed=5, image_size=(320, 224),
                                progress=False)
    return root


@pytest.fixture(scope='module')
def straight(data_root, tmp_path_factory):
    """The work dir of an uninterrupted 3-epoch training (the killed run's reference; its
    ``epoch_1.pth`` is the checkpoint the evaluation test reads)."""
    work_dir = tmp_path_factory.mktemp('straight')
    _run(_train_cmd(work_dir, data_root))
    return work_dir


@pytest.mark.slow
def test_sigkill_mid_epoch_then_resume_with_a_corrupt_latest_equals_uninterrupted(
        tmp_path, data_root, straight):
    start = time.perf_counter()
    killed = tmp_path / 'killed'
    killed.mkdir()
    console = killed / 'console.txt'
    mid_epoch = re.compile(r'Epoch\(train\)\s+\[3\]\[\s*2/%d\]' % ITERS_PER_EPOCH)
    with open(console, 'w') as out:
        proc = subprocess.Popen(_train_cmd(killed, data_root), cwd=REPO_ROOT, env=_env(),
                                stdout=out, stderr=subprocess.STDOUT)
        deadline = time.time() + 600
        while not mid_epoch.search(console.read_text()):
            assert proc.poll() is None, console.read_text()[-3000:]
            assert time.time() < deadline, 'training never reached epoch 3'
            time.sleep(0.2)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert (killed / 'epoch_2.pth').is_file() and not (killed / 'epoch_3.pth').exists()
    corrupt = killed / 'epoch_2.pth'
    data = corrupt.read_bytes()
    corrupt.write_bytes(data[:len(data) // 3])  # as if the disk filled up during the save
    resumed = _run(_train_cmd(killed, data_root, '--resume'))
    output = resumed.stdout + resumed.stderr
    assert f'cannot resume from {corrupt}: checkpoint file cannot be read' in output
    assert f'resuming from {killed / "epoch_1.pth"}' in output
    diff = _max_abs_diff(straight / 'epoch_3.pth', killed / 'epoch_3.pth')
    elapsed = time.perf_counter() - start
    print(f'\nkill-and-resume: max |weight difference| = {diff:.3g}, {elapsed:.1f} s in all')
    assert diff == 0.0
    runs = _train_records(killed)
    assert len(runs) == 2
    killed_iters = [r['iter'] for r in runs[0][1]]
    resumed_iters = [r['iter'] for r in runs[1][1]]
    assert killed_iters[:2 * ITERS_PER_EPOCH + 2] == list(range(1, 2 * ITERS_PER_EPOCH + 3))
    assert resumed_iters == list(range(ITERS_PER_EPOCH + 1, 3 * ITERS_PER_EPOCH + 1))
    straight_loss = [r['loss'] for r in _train_records(straight)[0][1]]
    assert [r['loss'] for r in runs[1][1]] == straight_loss[ITERS_PER_EPOCH:]


@pytest.mark.slow
def test_nan_loss_stops_training_naming_the_term_and_files(tmp_path, data_root):
    work_dir = tmp_path / 'nan'
    proc = _run(_train_cmd(work_dir, data_root, max_epochs=1,
                           options=['model.lane_head.loss_embedding.loss_weight=nan']),
                expect_ok=False)
    output = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert 'FloatingPointError: LaneNumericGuardHook: non-finite values at iteration 1' in output
    assert re.search(r'loss terms: [^;]*loss_bev_embedding', output), output[-3000:]
    assert re.search(r'batch files: training/segment-\S+\.jpg', output)
    assert glob.glob(str(work_dir / '*.pth')) == []


def _copy_with_broken_image(data_root, tmp_path):
    root = tmp_path / 'broken_set'
    shutil.copytree(data_root, root)
    image = sorted((root / 'images' / 'training').rglob('*.jpg'))[0]
    image.write_bytes(image.read_bytes()[:200])
    return root, image


@pytest.mark.slow
def test_two_gloo_ranks_one_meets_a_bad_frame_the_job_fails_fast(tmp_path, data_root):
    root, image = _copy_with_broken_image(data_root, tmp_path)
    start = time.perf_counter()
    proc = _run(['bash', 'tools/dist_train.sh', CONFIG, '2', '--work-dir', str(tmp_path / 'dist'),
                 '--cfg-options', *_options(root, 1, batch_size=2)],
                expect_ok=False, timeout=600, PORT=str(_free_port()), PYTHON=sys.executable)
    output = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert f'{image}: image file (field "img_path") is a truncated JPEG' in output
    print(f'\n2-rank job with a bad frame exited {proc.returncode} after '
          f'{time.perf_counter() - start:.1f} s')


def _metrics(work_dir):
    files = glob.glob(osp.join(str(work_dir), '*', '*.json'))
    records = []
    for path in files:
        with open(path) as handle:
            records += [json.loads(line) for line in handle if 'openlane/F1' in line]
    assert len(records) == 1, records
    return records[0]


@pytest.mark.slow
def test_two_process_evaluation_equals_one_process_on_an_odd_set(tmp_path, data_root, straight):
    checkpoint = str(straight / 'epoch_1.pth')
    options = ['--cfg-options', *_options(data_root, 1)]
    _run([sys.executable, 'tools/test.py', CONFIG, checkpoint, '--work-dir',
          str(tmp_path / 'one'), *options])
    _run(['bash', 'tools/dist_test.sh', CONFIG, checkpoint, '2', '--work-dir',
          str(tmp_path / 'two'), *options], PORT=str(_free_port()), PYTHON=sys.executable)
    one, two = _metrics(tmp_path / 'one'), _metrics(tmp_path / 'two')
    keys = [key for key in one if key.startswith(('openlane/', 'height_map/'))]
    assert 'openlane/F1' in keys and 'height_map/MAE' in keys and two.keys() == one.keys()
    for key in keys:  # sums pooled over frames: a lost or doubled frame changes them
        if isinstance(one[key], float):
            assert two[key] == pytest.approx(one[key], abs=1e-6, nan_ok=True), key
        else:
            assert two[key] == one[key], key
