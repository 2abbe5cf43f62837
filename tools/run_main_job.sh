#!/usr/bin/env bash
# Set up the environment (idempotent; reuses the cached mmcv wheel) and run the main job.
# Usage: bash tools/run_main_job.sh
set -euo pipefail
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO_ROOT"
bash tools/setup_env.sh
export PYTHONPATH="${REPO_ROOT}${PYTHONPATH:+:${PYTHONPATH}}"
PY="${HSDF_PYTHON:-${REPO_ROOT}/.venv/bin/python}"
for config in configs/hsdf_lane/hsdf-geometry_openlane-grid.py \
              configs/hsdf_lane/hsdf-geometry_openlane-grid_official.py; do
  echo "==> ${config}"
  "$PY" tools/check_geometry.py "$config"
done
