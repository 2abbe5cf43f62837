#!/usr/bin/env bash
# One-shot environment setup for the HSDF-Lane mmdet3d plugin.
#
# Usage: bash tools/setup_env.sh [--venv DIR | --current-python]
#
#   --venv DIR         create/reuse a virtual environment at DIR (default: .venv in the repo root)
#   --current-python   install into the interpreter named by $PYTHON (default: python3), e.g. an
#                      existing conda env on a GPU machine that already has torch and mmcv.
#
# Order and pins (explained in docs/get_started.md): torch (CPU wheel unless a torch is
# already installed) -> build tools + numpy + headless OpenCV -> mmcv 2.1.0 built with ops
# (wheel cached in $HSDF_WHEEL_CACHE, built only when missing) -> mmengine, mmdet, mmdet3d runtime
# deps -> mmdet3d --no-deps -> headless OpenCV reinstall -> the plugin (editable, --no-deps).
# Packages that are already satisfied are not reinstalled. Every later pip call gets a constraints
# file that pins the installed torch, so pip can never pull a CUDA torch.
set -euo pipefail

REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV_DIR="${REPO_ROOT}/.venv"
USE_CURRENT=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --venv) VENV_DIR="$2"; shift 2 ;;
    --current-python) USE_CURRENT=1; shift ;;
    -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
    *) echo "setup_env: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done

WHEEL_CACHE="${HSDF_WHEEL_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/hsdf_lane/wheels}"
TORCH_VERSION="${HSDF_TORCH_VERSION:-2.13.0}"
MMCV_VERSION="2.1.0"
STEP="start"
START_TIME=$SECONDS

fail() { echo "setup_env: FAILED at step '${STEP}'. See the messages above." >&2; }
trap fail ERR
step() { STEP="$1"; echo "==> [$(( SECONDS - START_TIME ))s] ${STEP}"; }

step "python interpreter"
if [[ $USE_CURRENT -eq 1 ]]; then
  PY="${PYTHON:-python3}"
else
  if [[ ! -x "${VENV_DIR}/bin/python" ]]; then
    "${PYTHON:-python3}" -m venv "${VENV_DIR}"
  fi
  PY="${VENV_DIR}/bin/python"
fi
"$PY" -c 'import sys; assert sys.version_info >= (3, 8), sys.version' \
  || { echo "setup_env: Python >= 3.8 is required" >&2; false; }
PIP=("$PY" -m pip --disable-pip-version-check)

have() { "$PY" - "$@" <<'PYEOF' 2>/dev/null
import sys
from importlib import metadata
name, spec = sys.argv[1], (sys.argv[2] if len(sys.argv) > 2 else '')
try:
    version = metadata.version(name)
except metadata.PackageNotFoundError:
    sys.exit(1)
if spec:
    from packaging.specifiers import SpecifierSet
    from packaging.version import Version
    sys.exit(0 if Version(version) in SpecifierSet(spec, prereleases=True) else 1)
PYEOF
}

step "torch"
if "$PY" -c 'import torch' 2>/dev/null; then
  echo "torch $("$PY" -c 'import torch; print(torch.__version__)') already installed: kept"
else
  "${PIP[@]}" install "torch==${TORCH_VERSION}"
fi
INSTALLED_TORCH="$("$PY" -c 'import torch; print(torch.__version__.split("+")[0])')"

CONSTRAINTS="$(mktemp -t hsdf_constraints.XXXXXX.txt)"
trap 'rm -f "$CONSTRAINTS"' EXIT
cat > "$CONSTRAINTS" <<CEOF
torch==${INSTALLED_TORCH}
setuptools>=77.0.3,<81
numpy==1.26.4
opencv-python-headless==4.11.0.86
mmcv>=2.0.0rc4,<2.2.0
mmengine==0.10.7
mmdet==3.3.0
mmdet3d==1.4.0
pandas<3.1
CEOF
PIPC=("${PIP[@]}" install -c "$CONSTRAINTS")

step "build tools, numpy, OpenCV"
"${PIPC[@]}" "setuptools>=77.0.3,<81" wheel ninja packaging numpy==1.26.4 opencv-python-headless==4.11.0.86

step "mmcv ${MMCV_VERSION} with compiled ops"
if "$PY" -c 'import mmcv, mmcv.ops; from mmcv.ops import MultiScaleDeformableAttention' 2>/dev/null \
   && have mmcv ">=2.0.0rc4,<2.2.0"; then
  echo "mmcv $("$PY" -c 'import mmcv; print(mmcv.__version__)') with ops already installed: kept"
else
  mkdir -p "$WHEEL_CACHE"
  TORCH_TAG="torch${INSTALLED_TORCH}"
  CACHE_DIR="${WHEEL_CACHE}/${TORCH_TAG}-$("$PY" -c 'import sys; print(f"py{sys.version_info[0]}{sys.version_info[1]}")')"
  mkdir -p "$CACHE_DIR"
  if ! ls "$CACHE_DIR"/mmcv-${MMCV_VERSION}-*.whl >/dev/null 2>&1; then
    echo "no cached mmcv wheel in ${CACHE_DIR}: building it (about 12-16 min on 2 cores)"
    MMCV_WITH_OPS=1 MAX_JOBS="${MAX_JOBS:-$(nproc)}" "${PIP[@]}" wheel --no-deps --no-build-isolation \
      -c "$CONSTRAINTS" -w "$CACHE_DIR" "mmcv==${MMCV_VERSION}"
  else
    echo "reusing cached wheel $(ls "$CACHE_DIR"/mmcv-${MMCV_VERSION}-*.whl)"
  fi
  "${PIPC[@]}" "$CACHE_DIR"/mmcv-${MMCV_VERSION}-*.whl
fi

step "mmengine, mmdet and mmdet3d runtime dependencies"
"${PIPC[@]}" -r "${REPO_ROOT}/requirements/runtime.txt"

step "mmdet3d (no deps) and its data kits (no deps)"
if have mmdet3d "==1.4.0"; then
  echo "mmdet3d 1.4.0 already installed: kept"
else
  "${PIPC[@]}" --no-deps mmdet3d==1.4.0
fi
"${PIPC[@]}" --no-deps nuscenes-devkit==1.2.0 lyft-dataset-sdk==0.0.8

step "headless OpenCV as the live cv2"
"${PIP[@]}" install -c "$CONSTRAINTS" --force-reinstall --no-deps opencv-python-headless==4.11.0.86

step "test tools"
"${PIPC[@]}" -r "${REPO_ROOT}/requirements/tests.txt"
# onnx + onnxruntime (about 37 MB of wheels) so the ONNX export test runs instead of skipping
"${PIPC[@]}" -r "${REPO_ROOT}/requirements/deploy.txt"

step "the HSDF-Lane plugin (editable)"
# compat mode: a plain path entry in a .pth file. The default (strict finder) mode installs an
# import hook that loads pathlib, urllib and re at *every* interpreter start (see
# python -X importtime; paid by every tool, tools/eval_openlane.py included).
"${PIPC[@]}" --no-deps --no-build-isolation -e "${REPO_ROOT}" \
  --config-settings editable_mode=compat

step "verify"
"$PY" - <<'PYEOF'
import cv2, mmcv, mmdet, mmdet3d, mmengine, numpy, torch
from mmcv.ops import MultiScaleDeformableAttention  # noqa: F401  (needs compiled mmcv._ext)
import mmcv._ext  # noqa: F401
import projects.HSDF_Lane.hsdf_lane  # noqa: F401
import projects.HSDF_Lane.hsdf_lane_core.evaluation  # noqa: F401  (numpy, simdjson, msgspec)
print(f'torch {torch.__version__}, mmcv {mmcv.__version__} (ops ok), mmengine {mmengine.__version__}, '
      f'mmdet {mmdet.__version__}, mmdet3d {mmdet3d.__version__}, numpy {numpy.__version__}, '
      f'cv2 {cv2.__version__}')
PYEOF
trap - ERR
echo "==> setup finished in $(( SECONDS - START_TIME ))s; interpreter: ${PY}"
