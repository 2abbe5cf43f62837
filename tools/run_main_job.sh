#!/usr/bin/env bash
# Set up the environment (idempotent; reuses the cached mmcv wheel) and run the main job:
# generate the synthetic OpenLane set if missing, train the CPU demo, evaluate, write
# work_dirs/demo_synthetic/summary.json. Extra arguments go to tools/run_demo.py.
# Usage: bash tools/run_main_job.sh [--time-budget 15m] [--work-dir DIR] [--cfg-options ...]
set -euo pipefail
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO_ROOT"
bash tools/setup_env.sh
export PYTHONPATH="${REPO_ROOT}${PYTHONPATH:+:${PYTHONPATH}}"
exec "${HSDF_PYTHON:-${REPO_ROOT}/.venv/bin/python}" tools/run_demo.py "$@"
