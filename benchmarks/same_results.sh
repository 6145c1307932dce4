#!/usr/bin/env bash
# Do two builds of pushgrasp give the same data, weights and figures? A small run of every
# command (collect of each task and split, train-mtl with validation, collect --model,
# evaluate-in-sim) with each build, then every shard array, checkpoint tensor, metric and
# evaluation result compared:
#   bash benchmarks/same_results.sh OLD_TREE NEW_TREE      (git worktrees, e.g. of two commits)
# Each tree is installed without dependencies into a folder of its own and run with this
# checkout's .venv. Prints "identical" or each difference.
set -euo pipefail
here=$(realpath "$(dirname "$0")")
py="$(cd "$here/.." && pwd)/.venv/bin/python"  # not resolved: the venv is known by this path
work=$(mktemp -d)
export MUJOCO_GL=${MUJOCO_GL:-egl}
for side in old new; do
  tree=$(realpath "$([ $side = old ] && echo "$1" || echo "$2")")
  "$py" -m pip install -q --no-deps --no-build-isolation --target "$work/site-$side" "$tree" 2>/dev/null
  mkdir -p "$work/$side" && cd "$work/$side"
  export PYTHONPATH=$work/site-$side
  c() { "$py" -m pushgrasp.collect.cli "$@" --out d --workers 1 --shard-size 20 > /dev/null 2>&1; }
  c --task grasp --n 60 --seed 3; c --task push --n 40 --seed 3; c --task poke --n 30 --seed 3
  c --task grasp --n 30 --split test --seed 3; c --task push --n 20 --split test --seed 3
  c --task poke --n 20 --split test --seed 3
  "$py" -m pushgrasp.learn.train --data d --out r --n-grasp 40 --n-push 25 --n-poke 15 --iters 30 \
    --eval-every 10 --batch 16 --threads 1 --val-share 0.2 > /dev/null 2>&1
  "$py" -m pushgrasp.collect.cli --task grasp --n 12 --seed 4 --out s --workers 1 --shard-size 6 --model r \
    > /dev/null 2>&1
  "$py" -m pushgrasp.evaluate.cli --checkpoint r --episodes 6 --out e > /dev/null 2>&1 || true  # results.json comes first
done
unset PYTHONPATH
"$py" "$here/same_results_compare.py" "$work/old" "$work/new"
rm -rf "$work"
