#!/usr/bin/env bash
# Peak memory (maximum resident set size) of collect and train-mtl, two builds side by side:
#   bash benchmarks/memory.sh OLD_TREE NEW_TREE OBJECTS [collect]
# OBJECTS: an object set (e.g. `build-assets --source procedural --n 100 --out OBJECTS`, or a
# wide one from benchmarks/wide_set.py); collect runs 2,000 grasps on its training objects in
# one worker, which meets most of them; train-mtl trains --n-grasp 50 on 1,000 grasps
# collected with --save-images (left out with "collect"), or on the folder TRAIN_DATA names
# (e.g. 40,000 grasps from `collect --task grasp --n 40000 --save-images`, and test grasps).
set -euo pipefail
here=$(realpath "$(dirname "$0")")
py="$(cd "$here/.." && pwd)/.venv/bin/python"  # not resolved: the venv is known by this path
objects=$(realpath "$3")
work=$(mktemp -d)
export MUJOCO_GL=${MUJOCO_GL:-egl}
peak() { /usr/bin/time -f "%M" "$@" 2>&1 >/dev/null | tail -1; }
for side in old new; do
  tree=$(realpath "$([ $side = old ] && echo "$1" || echo "$2")")
  "$py" -m pip install -q --no-deps --no-build-isolation --target "$work/site-$side" "$tree" 2>/dev/null
done
for side in old new; do
  export PYTHONPATH=$work/site-$side
  kb=$(peak "$py" -m pushgrasp.collect.cli --task grasp --n 2000 --objects "$objects" --workers 1 \
       --out "$work/c-$side")
  met=$("$py" -c "import h5py, glob, sys; print(len({x for p in glob.glob(sys.argv[1] + '/*.h5') \
for x in h5py.File(p)['object_id'][()]}))" "$work/c-$side")
  echo "$side collect 2000 grasps, 1 worker, $met training objects met: peak $((kb / 1024)) MB"
done
if [ "${4:-}" = collect ]; then rm -rf "$work"; exit 0; fi
data=${TRAIN_DATA:-$work/img}
if [ -z "${TRAIN_DATA:-}" ]; then
  PYTHONPATH=$work/site-new "$py" -m pushgrasp.collect.cli --task grasp --n 1000 --save-images --out "$data" \
    > /dev/null 2>&1
  PYTHONPATH=$work/site-new "$py" -m pushgrasp.collect.cli --task grasp --n 200 --split test --out "$data" \
    > /dev/null 2>&1
fi
rows=$("$py" -c "import json, sys; print(json.load(open(sys.argv[1]))['written'])" "$data/summary-grasp-train.json")
for side in old new; do
  export PYTHONPATH=$work/site-$side
  kb=$(peak "$py" -m pushgrasp.learn.train --data "$data" --n-grasp 50 --iters 2 --batch 8 \
       --out "$work/r-$side" --threads 1)
  echo "$side train-mtl --n-grasp 50 on $rows training grasps (--save-images): peak $((kb / 1024)) MB"
done
rm -rf "$work"
