# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""The evaluation CLIs' process settings: one BLAS thread unless the user chose, the glibc
heap pad applied without error, and nothing but the standard library imported for it."""
import json
import os
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[3]
PROBE = ('import json, os, sys\n'
         'from projects.HSDF_Lane.hsdf_lane_core.cli_process import configure_evaluation_process\n'
         'configure_evaluation_process()\n'
         'configure_evaluation_process()  # twice is harmless\n'
         'print(json.dumps([os.environ.get("OPENBLAS_NUM_THREADS"),\n'
         '                  os.environ.get("OMP_NUM_THREADS"), "numpy" in sys.modules]))\n')


def _probe(**env_changes):
    env = {key: value for key, value in os.environ.items()
           if key not in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')}
    env.update(env_changes)
    done = subprocess.run([sys.executable, '-c', PROBE], capture_output=True, text=True,
                          cwd=REPO_ROOT, env=env, timeout=60)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_one_blas_thread_by_default_and_no_numpy_imported():
    assert _probe() == ['1', '1', False]


def test_a_thread_count_the_user_set_is_kept():
    assert _probe(OPENBLAS_NUM_THREADS='4') == ['4', '1', False]
