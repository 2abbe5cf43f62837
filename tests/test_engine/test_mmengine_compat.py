# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from mmengine.runner.checkpoint import _load_checkpoint

from projects.HSDF_Lane.hsdf_lane.engine.mmengine_compat import (COMPAT_ENV, TRUST_ENV,
                                                                 needed_fixes)

sys.path.insert(0, str(Path(__file__).parent))
from tiny_runner import TinyRegression, build_runner  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[2]


class _Foreign:
    """A class outside the checkpoint allow-list."""


def _weights(runner):
    return runner.model.linear.weight.detach().clone()


def test_runner_save_load_from_and_resume(tmp_path):
    straight = build_runner(str(tmp_path / 'straight'), max_iters=6)
    straight.train()
    interrupted = build_runner(str(tmp_path / 'resumed'), max_iters=4)
    interrupted.train()
    checkpoint = tmp_path / 'resumed' / 'iter_4.pth'
    assert checkpoint.is_file()

    loaded = build_runner(str(tmp_path / 'load_from'), max_iters=4, load_from=str(checkpoint))
    loaded.load_or_resume()
    torch.testing.assert_close(_weights(loaded), _weights(interrupted))

    resumed = build_runner(str(tmp_path / 'resumed'), max_iters=6, resume=True)
    resumed.train()
    assert resumed.iter == 6
    torch.testing.assert_close(_weights(resumed), _weights(straight))


def test_plain_state_dict_loads_with_weights_only(tmp_path):
    model = TinyRegression()
    path = tmp_path / 'state.pth'
    torch.save(model.state_dict(), path)
    state = _load_checkpoint(str(path))
    torch.testing.assert_close(state['linear.weight'], model.linear.weight)


def test_foreign_objects_are_refused_unless_trusted(tmp_path, monkeypatch):
    path = tmp_path / 'foreign.pth'
    torch.save(dict(state_dict={}, extra=_Foreign()), path)
    monkeypatch.delenv(TRUST_ENV, raising=False)
    with pytest.raises(RuntimeError, match=TRUST_ENV):
        _load_checkpoint(str(path))
    monkeypatch.setenv(TRUST_ENV, '1')
    assert isinstance(_load_checkpoint(str(path))['extra'], _Foreign)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


@pytest.mark.slow
def test_two_process_gloo_training(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), OMP_NUM_THREADS='1',
               CUDA_VISIBLE_DEVICES='')
    env.pop(COMPAT_ENV, None)
    command = [sys.executable, '-m', 'torch.distributed.run', '--nproc_per_node=2',
               f'--master_port={_free_port()}', str(Path(__file__).parent / 'tiny_runner.py'),
               str(tmp_path)]
    proc = subprocess.run(command, env=env, cwd=REPO_ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    result = json.loads((tmp_path / 'result.json').read_text())
    assert result['world_size'] == 2
    assert result['wrapper'] == 'LaneDistributedDataParallel'
    assert (tmp_path / 'iter_4.pth').is_file()
    # 4 SGD steps moved the weights away from their 0.5 initialisation
    assert all(abs(w - 0.5) > 1e-3 for w in result['weight'])


def test_needed_fixes_follow_the_versions():
    everything = ['checkpoint_weights_only', 'cpu_dist_init', 'cpu_ddp_wrapper']
    assert needed_fixes('2.13.0+cpu', '0.10.7') == everything
    assert needed_fixes('2.6.0', '0.10.4') == everything
    assert needed_fixes('2.5.1', '0.10.7') == ['cpu_dist_init', 'cpu_ddp_wrapper']
    assert needed_fixes('2.13.0', '0.11.0') == []


#: Imports the plugin and prints what is installed in mmengine.
_PROBE = """
import json
from mmengine.dist import utils as dist_utils
from mmengine.runner import checkpoint, runner
original = (checkpoint.CheckpointLoader._schemes[''], dist_utils._init_dist_pytorch,
            runner.MMDistributedDataParallel)
import projects.HSDF_Lane.hsdf_lane as plugin
from projects.HSDF_Lane.hsdf_lane.engine import mmengine_compat as compat
print('PROBE ' + json.dumps(dict(
    applied=compat.apply_mmengine_compat(),
    loader=checkpoint.CheckpointLoader._schemes[''] is compat.load_local_checkpoint,
    dist=dist_utils._init_dist_pytorch is compat._init_dist_pytorch,
    ddp=runner.MMDistributedDataParallel is compat.LaneDistributedDataParallel,
    loader_kept=checkpoint.CheckpointLoader._schemes[''] is original[0],
    dist_kept=dist_utils._init_dist_pytorch is original[1],
    ddp_kept=runner.MMDistributedDataParallel is original[2])))
"""


def _probe(compat_value):
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), OMP_NUM_THREADS='1')
    env.pop(COMPAT_ENV, None)
    if compat_value is not None:
        env[COMPAT_ENV] = compat_value
    proc = subprocess.run([sys.executable, '-c', _PROBE], env=env, cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(line for line in proc.stdout.splitlines() if line.startswith('PROBE '))
    return json.loads(line[len('PROBE '):]), proc.stdout + proc.stderr


@pytest.mark.slow
def test_import_applies_the_needed_fixes_and_logs_them_once():
    result, output = _probe(None)
    assert result['applied'] == needed_fixes()
    for name, key in (('checkpoint_weights_only', 'loader'), ('cpu_dist_init', 'dist'),
                      ('cpu_ddp_wrapper', 'ddp')):
        assert result[key] == (name in result['applied'])
        assert result[f'{key}_kept'] == (name not in result['applied'])
    if result['applied']:
        assert output.count('applied mmengine compatibility fixes') == 1
        assert ', '.join(result['applied']) in output


@pytest.mark.slow
def test_compat_env_zero_leaves_mmengine_untouched():
    result, output = _probe('0')
    assert result['applied'] == []
    assert result['loader_kept'] and result['dist_kept'] and result['ddp_kept']
    assert not (result['loader'] or result['dist'] or result['ddp'])
    assert f'turned off ({COMPAT_ENV}=0)' in output
