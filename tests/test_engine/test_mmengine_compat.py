# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from mmengine.runner.checkpoint import _load_checkpoint

from projects.HSDF_Lane.hsdf_lane.engine.mmengine_compat import TRUST_ENV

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


def test_two_process_gloo_training(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), OMP_NUM_THREADS='1',
               CUDA_VISIBLE_DEVICES='')
    command = [sys.executable, '-m', 'torch.distributed.run', '--nproc_per_node=2',
               '--master_port=29517', str(Path(__file__).parent / 'tiny_runner.py'),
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
