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
$B/collect --task grasp --n 8000 --out "$OUT/data"
$B/collect --task grasp --n 1000 --out "$OUT/data" --split test
$B/collect --task push --n 1500 --out "$OUT/data"
$B/collect --task push --n 300 --out "$OUT/data" --split test
$B/collect --task poke --n 800 --out "$OUT/data"
$B/collect --task poke --n 200 --out "$OUT/data" --split test
# Fewer pokes than episodes: about 1 poke in 15 finds no spot to press and is discarded.
$B/train-mtl --data "$OUT/data" --n-grasp 7500 --n-push 1400 --n-poke 700 --arch small --iters 1200 \
  --eval-every 200 --out "$OUT/run"
$B/evaluate-in-sim --checkpoint "$OUT/run" --task all --episodes 100 --out "$OUT/eval"
echo "results: $OUT/eval/results.json, plots: $OUT/eval/results.png and objects_grasp.png, rollouts: $OUT/eval/rollouts_*.png"
