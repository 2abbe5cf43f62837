#!/usr/bin/env bash
# Set up the environment (idempotent; reuses the cached mmcv wheel) and run the test suite.
# Usage: bash tools/run_tests.sh [extra pytest args]
set -euo pipefail
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO_ROOT"
bash tools/setup_env.sh
export PYTHONPATH="${REPO_ROOT}${PYTHONPATH:+:${PYTHONPATH}}"
exec "${HSDF_PYTHON:-${REPO_ROOT}/.venv/bin/python}" -m pytest tests -q "$@"
