# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""tools/benchmarks/benchmark_openlane_eval.py: the ``--workers`` rule and a tiny end-to-end run."""
import os
import os.path as osp
import subprocess
import sys

import pytest

REPO_ROOT = osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__))))
SCRIPT = osp.join(REPO_ROOT, 'tools', 'benchmarks', 'benchmark_openlane_eval.py')
sys.path.insert(0, osp.dirname(SCRIPT))

import benchmark_openlane_eval as bench  # noqa: E402


@pytest.mark.parametrize('workers, baseline, label', [(0, False, 'in-process'),
                                                      (1, False, '1 worker'),
                                                      (2, False, '2 workers'),
                                                      (0, True, '0 workers')])
def test_workers_label(workers, baseline, label):
    assert bench.workers_label(workers, baseline) == label


def test_cli_command_passes_workers(tmp_path):
    command = bench.cli_command(str(tmp_path), 0, str(tmp_path / 'out.json'))
    assert command[command.index('--workers') + 1] == '0'
    assert command[command.index('--gt-dir') + 1] == str(tmp_path / 'gt')


def test_tiny_run_prints_rows_and_labels_quoted_kit(tmp_path):
    """Three frames, in-process and one worker: same metrics (the script checks), both rows
    printed, and without --kit the kit line says it has no measured figure."""
    env = dict(os.environ, PYTHONPATH=REPO_ROOT)
    done = subprocess.run([sys.executable, SCRIPT, '--frames', '3', '--workers', '0', '1',
                           '--repeats', '1', '--work-dir', str(tmp_path)],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                          timeout=300)
    assert done.returncode == 0, done.stdout
    assert 'QUOTED' in done.stdout
    rows = [line for line in done.stdout.splitlines() if line.strip().startswith('3 ')]
    labels = sorted(row.split()[2] for row in rows)
    assert len(rows) == 4  # both settings, printed live and in the final table
    assert labels.count('in-process') == 2
    assert 'F1 of this set 1.0000' in done.stdout


def test_gt_cache_settings_are_timed_after_the_run_that_writes_the_cache(tmp_path):
    """--gt-cache: the cached settings give the same metrics (the script checks) and the
    writing run is a row of its own."""
    env = dict(os.environ, PYTHONPATH=REPO_ROOT)
    done = subprocess.run([sys.executable, SCRIPT, '--frames', '3', '--workers', '0',
                           '--repeats', '1', '--work-dir', str(tmp_path), '--gt-cache'],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                          timeout=300)
    assert done.returncode == 0, done.stdout
    rows = [line for line in done.stdout.splitlines() if line.strip().startswith('3 ')]
    labels = [row.split()[2] for row in rows]
    assert labels.count('in-process') == labels.count('in-process+cache') == 2
    assert labels.count('writes') == 2  # "writes cache"
    assert (tmp_path / 'frames_3' / 'gt_cache.npz').is_file()
    assert bench.cli_command(str(tmp_path), 0, 'out.json', gt_cache=True)[-2:] == [
        '--gt-cache', str(tmp_path / 'gt_cache.npz')]


def test_timed_runs_may_write_bytecode_and_the_caches_are_written_first(tmp_path, monkeypatch):
    monkeypatch.setenv('PYTHONDONTWRITEBYTECODE', '1')
    env = bench.run_env()
    assert 'PYTHONDONTWRITEBYTECODE' not in env and env['PYTHONPATH'] == REPO_ROOT
    (tmp_path / 'pkg').mkdir()
    (tmp_path / 'pkg' / 'module.py').write_text('VALUE = 1\n')
    bench.precompile([str(tmp_path / 'pkg')])
    assert [path.name for path in (tmp_path / 'pkg' / '__pycache__').iterdir()] == [
        f'module.{sys.implementation.cache_tag}.pyc']
