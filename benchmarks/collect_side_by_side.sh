#!/usr/bin/env bash
# Collection speed of two checkouts of pushgrasp, measured side by side, alternating, twice:
#   bash benchmarks/collect_side_by_side.sh OLD_TREE NEW_TREE TASK N [COLLECT_ARGS...]
# Each tree is a git worktree (e.g. `git worktree add ../old <commit>`); both run with this
# checkout's .venv, each tree's own code (a tree with the `pushgrasp` package is installed,
# without dependencies, into a folder of its own first), into a fresh output folder under $TMPDIR.
# COLLECT_ARGS go to every collect (e.g. --objects SET --seed 7; a relative SET is resolved here).
# Prints episodes/s, worker time over mj_step time and mj_step ms per written episode.
# NEW_ARGS="--sleep" adds arguments to the second tree's collect only, so one tree given twice
# times an option against its absence; KEEP=DIR keeps the last round's two folders as DIR/old
# and DIR/new (for benchmarks/label_agreement.py).
set -euo pipefail
old=$(realpath "$1"); new=$(realpath "$2"); task=$3; n=$4; shift 4
extra=()
while [ $# -gt 0 ]; do
  if [ "$1" = --objects ]; then extra+=("$1" "$(realpath "$2")"); shift 2; else extra+=("$1"); shift; fi
done
py="$(cd "$(dirname "$0")/.." && pwd)/.venv/bin/python"  # not resolved: the venv is known by this path
out=$(mktemp -d)
export MUJOCO_GL=${MUJOCO_GL:-egl}
site=$(mktemp -d)
for tree in "$old" "$new"; do  # how each tree's collect is started
  if [ -f "$tree/pushgrasp/__init__.py" ] && [ ! -d "$site/$(basename "$tree")" ]; then
    "$py" -m pip install -q --no-deps --no-build-isolation --target "$site/$(basename "$tree")" "$tree"
  fi
done
run_collect() {
  local tree=$1; shift
  if [ -f "$tree/pushgrasp/__init__.py" ]; then
    PYTHONPATH="$site/$(basename "$tree")" "$py" -m pushgrasp.collect.cli "$@"
  else
    (cd "$tree" && PYTHONPATH="$tree" "$py" -m collect.cli "$@")
  fi
}
cd "$out"  # not a checkout's root, where `python -m` would import that checkout's package first
read -r -a new_args <<< "${NEW_ARGS:-}"
for rep in 1 2; do
  for side in old new; do
    if [ $side = old ]; then tree=$old; args=(); else tree=$new; args=("${new_args[@]}"); fi
    rm -rf "$out/$side"
    run_collect "$tree" --task "$task" --n "$n" --out "$out/$side" --workers 2 "${extra[@]}" "${args[@]}" > /dev/null 2>&1
    "$py" -c "import json, sys; d = json.load(open(sys.argv[1])); print(sys.argv[2], sys.argv[3], sys.argv[4], \
f\"{d['episodes_per_second']:.1f} episodes/s\", f\"{d['worker_time_over_physics']:.2f}x\", \
f\"{d['physics_seconds'] / d['written'] * 1000:.2f} ms physics/episode\")" \
      "$out/$side/summary-$task-train.json" "$tree" "$(git -C "$tree" rev-parse --short HEAD)" "${args[*]:-}"
  done
done
if [ -n "${KEEP:-}" ]; then mkdir -p "$KEEP" && rm -rf "$KEEP/old" "$KEEP/new" && mv "$out/old" "$out/new" "$KEEP/"; fi
rm -rf "$out" "$site"
