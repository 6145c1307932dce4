#!/usr/bin/env bash
# The main job end to end on the embedded default object set: collect a small grasp, push
# and poke dataset, train the small multitask model, evaluate it closed loop against the
# baselines on novel objects, print the table. Output goes to demo/ (override: OUT=dir).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL=${MUJOCO_GL:-egl}
OUT=${OUT:-demo}
B=.venv/bin
$B/collect --task grasp --n 2000 --out "$OUT/data"
$B/collect --task grasp --n 400 --out "$OUT/data" --split test
$B/collect --task push --n 600 --out "$OUT/data"
$B/collect --task push --n 150 --out "$OUT/data" --split test
$B/collect --task poke --n 400 --out "$OUT/data"
$B/collect --task poke --n 100 --out "$OUT/data" --split test
$B/train-mtl --data "$OUT/data" --n-grasp 1900 --n-push 500 --n-poke 380 --arch small --iters 600 \
  --eval-every 100 --out "$OUT/run"
$B/evaluate-in-sim --checkpoint "$OUT/run" --task all --episodes 60 --out "$OUT/eval"
echo "results: $OUT/eval/results.json, plot: $OUT/eval/results.png, rollouts: $OUT/eval/rollouts_*.png"
