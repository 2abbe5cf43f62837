#!/usr/bin/env bash
# Set up the environment (idempotent; reuses the cached mmcv wheel) and run the test suite.
# Usage: bash tools/run_tests.sh [pytest args]: the arguments go to pytest as they are; without a
# file or folder among them pytest collects setup.cfg's testpaths (tests/), with one only that
# (bash tools/run_tests.sh tests/test_apis/test_cpu_demo.py -k budget). The tests run in one
# pytest-xdist worker per core (HSDF_TEST_WORKERS=N sets the number; -n 0 in the arguments runs
# them in this process). --dist loadgroup hands the tests out one at a time in collection order
# (tests/conftest.py puts the long ones first, --no-loadscope-reorder keeps that order), so the
# long tests spread over the workers; a file marked xdist_group runs whole on one worker, which
# builds its costly fixtures once.
set -euo pipefail
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO_ROOT"
bash tools/setup_env.sh
export PYTHONPATH="${REPO_ROOT}${PYTHONPATH:+:${PYTHONPATH}}"
exec "${HSDF_PYTHON:-${REPO_ROOT}/.venv/bin/python}" -m pytest -q -n "${HSDF_TEST_WORKERS:-$(nproc)}" --dist loadgroup --no-loadscope-reorder "$@"
