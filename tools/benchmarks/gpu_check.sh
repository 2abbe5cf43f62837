#!/usr/bin/env bash
# GPU check of HSDF-Lane, for a machine with CUDA (docs/deployment.md "GPU check"):
#   1. the CUDA-vs-CPU deformable-attention parity tests (pytest -k cuda, none may skip);
#   2. the latency benchmark of predict at fp32 and at fp16 (autocast), base and FPN, batch 1,
#      600 x 800, 100 warm-up and 500 timed iterations (the paper's protocol, Table S-eff);
#   3. a 200-iteration training smoke run of the CPU demo config on a fresh synthetic set
#      (160 training frames, batch 4, 5 epochs), with its validation;
# then prints one summary. Without CUDA it stops at once with a message saying why.
#
# Usage: bash tools/benchmarks/gpu_check.sh [--work-dir DIR] [--quick]
#   --work-dir DIR  logs, synthetic data and the training run (default work_dirs/gpu_check)
#   --quick         10 warm-up / 50 timed iterations and a 40-iteration run (a dry run)
# Environment: PYTHON (default: .venv/bin/python if present, else python).
set -uo pipefail
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$REPO_ROOT"
WORK_DIR=work_dirs/gpu_check
WARMUP=100
ITERS=500
TRAIN_FRAMES=160
while [[ $# -gt 0 ]]; do
  case "$1" in
    --work-dir) WORK_DIR=$2; shift 2 ;;
    --quick) WARMUP=10; ITERS=50; TRAIN_FRAMES=32; shift ;;
    -h|--help) sed -n 2,16p "$0"; exit 0 ;;
    *) echo "gpu_check: unknown argument $1" >&2; exit 2 ;;
  esac
done
if [[ -z "${PYTHON:-}" ]]; then
  if [[ -x .venv/bin/python ]]; then PYTHON=.venv/bin/python; else PYTHON=python; fi
fi
export PYTHONPATH="${REPO_ROOT}${PYTHONPATH:+:${PYTHONPATH}}"
LOGS="${WORK_DIR}/logs"
mkdir -p "$LOGS"

# ---- 0. fail fast without CUDA (torch and mmcv's compiled deformable-attention kernel)
if ! "$PYTHON" - <<'PYEOF' 2>"${LOGS}/cuda.log"
import sys
import torch
if not torch.cuda.is_available():
    sys.exit(f'gpu_check: CUDA is not available to torch {torch.__version__} '
             f'(built for CUDA {torch.version.cuda}; CUDA_VISIBLE_DEVICES and the driver decide '
             'what it sees). Run this script on a machine with an NVIDIA GPU, a CUDA build of '
             'torch and mmcv compiled with CUDA ops.')
from mmcv.ops.multi_scale_deform_attn import MultiScaleDeformableAttnFunction
value = torch.zeros(1, 4, 1, 2, device='cuda')
shapes = torch.tensor([[2, 2]], device='cuda')
start = torch.zeros(1, dtype=torch.long, device='cuda')
loc = torch.full((1, 1, 1, 1, 1, 2), 0.5, device='cuda')
weight = torch.ones(1, 1, 1, 1, 1, device='cuda')
MultiScaleDeformableAttnFunction.apply(value, shapes, start, loc, weight, 64)
torch.cuda.synchronize()
print(f'{torch.cuda.get_device_name(0)}, torch {torch.__version__}, CUDA {torch.version.cuda}')
PYEOF
then
  cat "${LOGS}/cuda.log" >&2
  echo "gpu_check: stopped before running anything (log: ${LOGS}/cuda.log)" >&2
  exit 2
fi
DEVICE="$("$PYTHON" -c 'import torch; print(torch.cuda.get_device_name(0))')"
FAILED=()
run_step() {  # run_step NAME LOG COMMAND...: run, keep the log, remember failures
  local name=$1 log=$2; shift 2
  echo "==> ${name} (log: ${log})"
  local start=$SECONDS
  if "$@" >"$log" 2>&1; then
    echo "    ok in $(( SECONDS - start )) s"
  else
    echo "    FAILED in $(( SECONDS - start )) s; last lines:"; tail -15 "$log" | sed 's/^/    /'
    FAILED+=("$name")
    return 1
  fi
}

# ---- 1. CUDA-vs-CPU parity of the deformable attention (kernel, layer, transformer)
run_step "deformable-attention CUDA vs CPU parity" "${LOGS}/parity.log" \
  "$PYTHON" -m pytest -q -rs -p no:cacheprovider tests/test_models/test_layers -k cuda || true
if grep -q "skipped" "${LOGS}/parity.log"; then FAILED+=("parity tests skipped"); fi

# ---- 2. latency at fp32 and fp16 (the model benchmark of the repository)
BENCH=(tools/benchmarks/benchmark_model.py)
for precision in fp32 fp16; do
  extra=()
  [[ $precision == fp16 ]] && extra=(--fp16)
  run_step "benchmark ${precision} (${BENCH[0]})" "${LOGS}/benchmark_${precision}.log" \
    "$PYTHON" "${BENCH[@]}" --models base fpn --device cuda --warmup "$WARMUP" \
    --repeats "$ITERS" "${extra[@]}" || true
done

# ---- 3. 200-iteration training smoke run (5 epochs x TRAIN_FRAMES / 4 iterations)
DATA="${WORK_DIR}/synthetic"
CONFIG=configs/hsdf_lane/hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py
if [[ ! -f "${DATA}/.complete" ]]; then
  run_step "synthetic set (${TRAIN_FRAMES} + 20 frames)" "${LOGS}/synthetic.log" \
    "$PYTHON" tools/create_synthetic_openlane.py --out-dir "$DATA" --num-train "$TRAIN_FRAMES" \
    --num-val 20 --seed 0 --workers 8 && touch "${DATA}/.complete"
fi
rm -rf "${WORK_DIR}/train"
run_step "training smoke run" "${LOGS}/train.log" \
  "$PYTHON" tools/train.py "$CONFIG" --work-dir "${WORK_DIR}/train" --cfg-options \
  "train_dataloader.dataset.data_root=${DATA}" "val_dataloader.dataset.data_root=${DATA}" \
  "test_dataloader.dataset.data_root=${DATA}" "val_evaluator.0.data_root=${DATA}" \
  "test_evaluator.0.data_root=${DATA}" train_cfg.val_interval=5 || true

# ---- summary
echo
echo "================ gpu_check summary: ${DEVICE} ================"
"$PYTHON" - "$LOGS" "${WORK_DIR}/train" <<'PYEOF'
import glob
import json
import os.path as osp
import re
import sys

logs, train_dir = sys.argv[1:3]


def read(name):
    path = osp.join(logs, name)
    return open(path).read() if osp.isfile(path) else ''


parity = re.findall(r'^=*\s*(\d+ passed.*?)\s*=*$', read('parity.log'), re.M)
print(f'parity (CUDA vs CPU deformable attention): {parity[-1] if parity else "no result"}')
for precision in ('fp32', 'fp16'):
    text = read(f'benchmark_{precision}.log')
    for model, latency in re.findall(r'^== (\w+) .*?\n.*?median ([\d.]+ s \([\d.]+ FPS\))', text, re.S | re.M):
        print(f'benchmark {precision} {model:<5} predict median {latency}')
scalars = sorted(glob.glob(osp.join(train_dir, '*', 'vis_data', 'scalars.json')))
records = [json.loads(line) for line in open(scalars[-1])] if scalars else []
train = [r for r in records if 'loss' in r]
if train:
    times = [r['time'] for r in train if 'time' in r]
    print(f"training: {train[-1]['iter']} iterations, loss {train[0]['loss']:.3f} -> "
          f"{train[-1]['loss']:.3f}, {sum(times) / max(len(times), 1):.3f} s/iter (logged)")
metrics = [r for r in records if 'openlane/F1' in r]
if metrics:
    print(f"validation after training: F1 {metrics[-1]['openlane/F1']:.3f}, "
          f"height MAE {metrics[-1].get('height_map/MAE', float('nan')):.3f} m")
if not train:
    print('training: no logged iterations')
PYEOF
if [[ ${#FAILED[@]} -gt 0 ]]; then
  echo "FAILED: ${FAILED[*]}"
  exit 1
fi
echo "all steps passed"
