# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Which interpreter the launch scripts run: ``$PYTHON``, else the repository's ``.venv``, else
``python3`` from ``PATH``. Each script is copied into a scratch repository whose interpreters
only print their name and arguments."""
import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = {
    'dist_train.sh': ['CONFIG', '2'],
    'dist_test.sh': ['CONFIG', 'CKPT', '2'],
    'slurm_train.sh': ['PART', 'JOB', 'CONFIG', 'WORK'],
    'slurm_test.sh': ['PART', 'JOB', 'CONFIG', 'CKPT'],
}


def _fake(path: Path, name: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f'#!/bin/sh\necho "{name} $*"\n')
    path.chmod(0o755)


def _run(tmp_path, script, with_venv, **env):
    repo = tmp_path / 'repo'
    (repo / 'tools').mkdir(parents=True, exist_ok=True)
    shutil.copy(REPO_ROOT / 'tools' / script, repo / 'tools' / script)
    if with_venv:
        _fake(repo / '.venv' / 'bin' / 'python', 'venv-python')
    bin_dir = tmp_path / 'bin'
    _fake(bin_dir / 'python3', 'path-python3')
    _fake(bin_dir / 'srun', 'srun')  # prints the command it would start
    environ = {key: value for key, value in os.environ.items() if key != 'PYTHON'}
    environ.update(env, PATH=f'{bin_dir}:/usr/bin:/bin')
    done = subprocess.run(['bash', str(repo / 'tools' / script), *SCRIPTS[script]],
                          capture_output=True, text=True, env=environ, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stdout


@pytest.mark.parametrize('script', sorted(SCRIPTS))
def test_interpreter_choice(tmp_path, script):
    venv = str(tmp_path / 'repo' / '.venv' / 'bin' / 'python')
    out = _run(tmp_path, script, with_venv=True)
    assert out.startswith('venv-python ') or f' {venv} ' in out, out
    out = _run(tmp_path, script, with_venv=True, PYTHON=str(tmp_path / 'bin' / 'python3'))
    assert 'path-python3' in out or f'{tmp_path}/bin/python3' in out, out
    shutil.rmtree(tmp_path / 'repo' / '.venv')
    out = _run(tmp_path, script, with_venv=False)
    assert out.startswith('path-python3 ') or ' python3 ' in out, out
    assert 'tools/' in out
