#!/usr/bin/env bash
# MuJoCo 4.1 against the 4.0 line every dataset was collected on: collection speed and labels
# on the same seeded episodes.
#   bash benchmarks/mujoco_versions.sh [N] [SEED] [TASK]     (default 1,000 grasps, seed 500)
# MuJoCo 4.1 no longer reads the fingers' geom solmix (robot.xml: the finger's stiff solref
# wins the contact's mixing, so a light soft object resists the squeeze), so the workcell needs
# another way to give a finger contact the finger's parameters before 4.1 can run it. The
# variant measured: the finger geoms with priority 1 (a contact then takes the higher-priority
# geom's solref, solimp, friction and condim), condim 6 and rolling friction 0.002, which is what
# the mixing gave a finger-object contact (condim and friction are the pair's maxima).
# Collections, one worker each, one after another, nothing else should run:
#   40-solmix   this checkout on mujoco 4.0 (the data of record)
#   40-none     solmix removed, on 4.0 (what robot.xml gives without it)
#   40-prio     the priority variant on 4.0;  41-prio  the same on 4.1;  then both again
# The 4.1 environment is a venv of its own (mujoco 4.1.0 and collect's runtime packages, from
# the registry). Prints each run's episodes/s and mj_step ms per episode, then label agreement.
set -euo pipefail
n=${1:-1000}; seed=${2:-500}; task=${3:-grasp}
here=$(realpath "$(dirname "$0")"); root=$(dirname "$here")
py="$root/.venv/bin/python"  # not resolved: the venv is known by this path
work=$(mktemp -d)
export MUJOCO_GL=${MUJOCO_GL:-egl}
finger='<geom type="box" friction="1.5 0.02 0.001" condim="4" solref="0.004 1" solmix="100"'
grep -q "$finger" "$root/assets/baxter/robot.xml" || { echo "robot.xml's finger geom is not the one this script edits" >&2; exit 1; }
for variant in none prio; do
  git -C "$root" worktree add -q --detach "$work/tree-$variant" HEAD
  case $variant in
    none) new='<geom type="box" friction="1.5 0.02 0.001" condim="4" solref="0.004 1"' ;;
    prio) new='<geom type="box" friction="1.5 0.02 0.002" condim="6" solref="0.004 1" priority="1"' ;;
  esac
  sed -i "s|$finger|$new|" "$work/tree-$variant/assets/baxter/robot.xml"
  "$py" -m pip install -q --no-deps --no-build-isolation --target "$work/site-$variant" "$work/tree-$variant"
  git -C "$root" worktree remove --force "$work/tree-$variant"
done
python3 -m venv "$work/v41"
"$work/v41/bin/pip" install -q mujoco==4.1.0 numpy trimesh scipy shapely h5py opencv-python-headless tqdm
cd "$work"  # not the checkout's root, where `python -m` would import the checkout's own package first
collect() {  # NAME PYTHON SITE(empty: this checkout)
  local name=$1 python=$2 site=$3
  rm -rf "$work/$name"
  env ${site:+PYTHONPATH=$site} "$python" -m pushgrasp.collect.cli --task "$task" --n "$n" --seed "$seed" \
    --workers 1 --out "$work/$name" > /dev/null 2>&1
  "$py" -c "import json, sys; d = json.load(open(sys.argv[1])); print(sys.argv[2], 'mujoco', d['mujoco'], \
f\"{d['episodes_per_second']:.1f} episodes/s\", f\"{d['physics_seconds'] / d['written'] * 1000:.1f} ms mj_step/episode\", \
f\"success {d['success_rate']:.1%}\" if d['success_rate'] is not None else '')" \
    "$work/$name/summary-$task-train.json" "$name"
}
collect 40-solmix "$py" ""
collect 40-none "$py" "$work/site-none"
collect 40-prio "$py" "$work/site-prio"
collect 41-prio "$work/v41/bin/python" "$work/site-prio"
mv "$work/41-prio" "$work/41-prio-first"; mv "$work/40-prio" "$work/40-prio-first"
collect 41-prio "$work/v41/bin/python" "$work/site-prio"
collect 40-prio "$py" "$work/site-prio"
for pair in "40-solmix 40-none" "40-solmix 40-prio" "40-solmix 41-prio" "40-prio 41-prio" "40-prio 40-prio-first" \
            "41-prio 41-prio-first"; do
  "$py" "$here/label_agreement.py" $pair --task "$task"
done
rm -rf "$work"
