#!/usr/bin/env bash
# The figures only a GPU gives (training speed, the paper preset's schedule, MuJoCo Warp's
# throughput), in one run of a few minutes on one CUDA card:
#
#   bash benchmarks/gpu.sh --make-data DATA     # once, on any machine with the project (CPU, ~3 min)
#   bash benchmarks/gpu.sh DATA OUT             # on the GPU machine
#
# --make-data collects a small three-task dataset (about 17 MB) for the run below; the run
# itself needs torch, numpy, h5py and safetensors, not MuJoCo, so DATA can be made elsewhere
# and copied. The run writes OUT/NAME.log for each step and prints every figure:
#
#   device.log          the GPU, its driver and torch's view of it
#   step-bf16.log       benchmarks/train.py, both presets, bf16 autocast (train-mtl's default on a GPU)
#   step-fp32.log       the same for `paper` in float32
#   step-compile.log    the same for `paper` with torch.compile
#   small-run.log       train-mtl --arch small on DATA's three tasks, SMALL_ITERS iterations: its
#                       figures beside the same run's on a CPU (docs/benchmarks.md), so the GPU
#                       path (bf16 autocast, channels-last) is seen to learn as the CPU path does
#   paper-run.log       train-mtl --arch paper on DATA's three tasks, ITERS iterations with
#                       evaluations: seconds per iteration of the whole run (data path and
#                       evaluations included), what the paper's 20K iterations would take at
#                       that rate, and whether the preset's recipe leaves the coin flip there
#   warp.log            benchmarks/warp_backend.py, only when mujoco_warp imports
#
# Settings (environment): PYTHON (default .venv/bin/python, else python3), DEVICE (cuda),
# ITERS (paper-run iterations, 2000), SMALL_ITERS (small-run iterations, 1000), STEP_ITERS
# (timed iterations per step benchmark, 50), WARP_WORLDS ("64 512 4096"; "4 16" on a CPU),
# WARP_EPISODES (4096; 32 on a CPU), STEPS (the names above to run, default all). A step that
# fails is reported and the next one runs; the exit status is the number of failed steps.
# With DEVICE=cpu and small ITERS and STEP_ITERS the script checks itself on a CPU (its
# figures then say nothing of a GPU).
set -uo pipefail
cd "$(dirname "$0")/.."
if [ -n "${PYTHON:-}" ]; then PY=$PYTHON; elif [ -x .venv/bin/python ]; then PY=.venv/bin/python; else PY=python3; fi
export MUJOCO_GL=${MUJOCO_GL:-egl} PYTHONUNBUFFERED=1

# Training counts of the small and paper runs; --make-data collects enough of each beside the 8 held-out
# objects (--val-share 0.1): about 1 push in 12 misses, 1 poke in 15 finds no spot.
N_GRASP=2000 N_PUSH=900 N_POKE=600

if [ "${1:-}" = "--make-data" ]; then
  [ $# -eq 2 ] || { echo "usage: bash benchmarks/gpu.sh --make-data DATA" >&2; exit 2; }
  d=$2
  for args in "grasp --n 2500" "grasp --n 500 --split test" "push --n 1200" "push --n 300 --split test" \
              "poke --n 800" "poke --n 200 --split test"; do
    # shellcheck disable=SC2086
    $PY -m pushgrasp.collect.cli --task $args --seed 11 --out "$d" || exit 1
  done
  echo "gpu.sh: data in $d ($(du -sh "$d" | cut -f1)); next, on the GPU machine: bash benchmarks/gpu.sh $d OUT"
  exit 0
fi

[ $# -eq 2 ] || { echo "usage: bash benchmarks/gpu.sh DATA OUT   (or --make-data DATA)" >&2; exit 2; }
DATA=$1 OUT=$2
[ -d "$DATA" ] || { echo "gpu.sh: no data folder $DATA: make it with bash benchmarks/gpu.sh --make-data $DATA" >&2; exit 2; }
mkdir -p "$OUT" || exit 2
DEVICE=${DEVICE:-cuda} ITERS=${ITERS:-2000} STEP_ITERS=${STEP_ITERS:-50}
failed=0

STEPS=${STEPS:-device step-bf16 step-fp32 step-compile small-run paper-run warp}

step() {  # step NAME COMMAND...: run it, its output to OUT/NAME.log and here, its time after it
  local name=$1; shift
  [[ " $STEPS " == *" $name "* ]] || return 0
  echo "== $name: $*"
  local t0=$SECONDS
  "$@" 2>&1 | tee "$OUT/$name.log"
  local rc=${PIPESTATUS[0]}
  echo "== $name: exit $rc after $((SECONDS - t0)) s"
  [ "$rc" -eq 0 ] || failed=$((failed + 1))
}

device_info() {
  command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv
  $PY - "$DEVICE" <<'EOF'
import sys, torch
d = torch.device(sys.argv[1])
print(f"torch {torch.__version__}, cuda {torch.version.cuda}, cudnn {torch.backends.cudnn.version()}")
if d.type == "cuda":
    p = torch.cuda.get_device_properties(d)
    print(f"{p.name}: {p.multi_processor_count} SMs, {p.total_memory / 2**30:.1f} GiB, capability {p.major}.{p.minor}, "
          f"bf16 {torch.cuda.is_bf16_supported()}")
else:
    print(f"CPU, {torch.get_num_threads()} threads: these figures say nothing of a GPU")
EOF
}

preset_run() {  # preset_run ARCH ITERS: train-mtl on DATA's three tasks, then its figures
  local arch=$1 iters=$2 run=$OUT/$1-run
  rm -rf "$run"  # a fresh run every time: train-mtl would resume or skip a run of the same configuration
  $PY -m pushgrasp.learn.train --data "$DATA" --n-grasp $N_GRASP --n-push $N_PUSH --n-poke $N_POKE --arch "$arch" \
    --val-share 0.1 --iters "$iters" --eval-every $((iters / 4 > 0 ? iters / 4 : 1)) --device "$DEVICE" --seed 0 \
    --out "$run" || return 1
  $PY - "$run" "$arch" <<'EOF'
import csv, json, sys
from pathlib import Path
run, arch = Path(sys.argv[1]), sys.argv[2]
m = json.loads((run / "metrics.json").read_text())
rows = list(csv.DictReader((run / "metrics.csv").open()))
s = m["seconds"] / m["iterations"]
print(f"{arch}, three tasks: {m['iterations']} iterations in {m['seconds']:.1f} s, {s:.4f} s an iteration with "
      f"the data path and {len(rows)} evaluations; 20,000 iterations at that rate: {20000 * s / 60:.1f} min"
      + (" (goal for the paper's schedule: at most 10 min, 0.03 s an iteration)" if arch == "paper" else ""))
if len(rows) > 1:  # the rate between the first and the last evaluation, past the start's one-off costs
    it = [int(r["iteration"]) for r in rows]
    sec = [float(r["seconds"]) for r in rows]
    print(f"between iterations {it[0]} and {it[-1]}: {(sec[-1] - sec[0]) / (it[-1] - it[0]):.4f} s an iteration")
shown = [k for k in ("loss", "grasp_auc", "val_grasp_auc", "push_mse", "poke_mse") if rows[0].get(k)]
print("| iteration | " + " | ".join(k if k.startswith("val_") or k == "loss" else "test_" + k for k in shown) + " |")
for r in rows:
    print(f"| {r['iteration']} | " + " | ".join(f"{float(r[k]):.3f}" for k in shown) + " |")
for task, c in m["selected"].items():  # the iteration each task's validation figure chose, and its test figures
    print(f"{task}: chosen iteration {c['iteration']}; test " + ", ".join(
        f"{k} {c[k]:.3f}" for k in ("grasp_auc", "grasp_error", "push_mse", "poke_mse") if k in c))
EOF
}

warp_run() {  # benchmarks/warp_backend.py, a few worlds on a CPU (Warp's CPU device is slow); skipped without Warp
  if ! $PY -c "import mujoco_warp" 2>/dev/null; then
    echo "skipped: mujoco_warp does not import (pip install '.[gpu]')"
    return 0
  fi
  local dev=$DEVICE worlds episodes
  [ "$DEVICE" = cuda ] && dev=cuda:0
  if [ "$DEVICE" = cpu ]; then worlds=${WARP_WORLDS:-4 16} episodes=${WARP_EPISODES:-32}
  else worlds=${WARP_WORLDS:-64 512 4096} episodes=${WARP_EPISODES:-4096}; fi
  # shellcheck disable=SC2086
  $PY benchmarks/warp_backend.py --worlds $worlds --episodes "$episodes" --render cpu warp --device "$dev"
}

step device device_info
step step-bf16 $PY benchmarks/train.py --arch small paper --device "$DEVICE" --iters "$STEP_ITERS"
step step-fp32 $PY benchmarks/train.py --arch paper --device "$DEVICE" --iters "$STEP_ITERS" --precision fp32
step step-compile $PY benchmarks/train.py --arch paper --device "$DEVICE" --iters "$STEP_ITERS" --compile
step small-run preset_run small "${SMALL_ITERS:-1000}"
step paper-run preset_run paper "$ITERS"
step warp warp_run
echo "gpu.sh: $failed step(s) failed; logs in $OUT"
exit "$failed"
