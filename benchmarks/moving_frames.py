"""Frames drawn while the object still moved, in pairs of collections made with and without
``collect --still``: how many, what became of their episodes, what the wait costs.

    .venv/bin/python benchmarks/moving_frames.py --task grasp --split train --pair shipped NOW REST [--pair ...]

NOW and REST are the ``--out`` folders of the same ``collect`` command without and with
``--still S``. Per pair it prints the rows, the frames drawn while the object moved (the
settle's test of rest, ``envs.workcell.moving``; and by speed alone), the success rates (grasps)
or pushes that missed (pushes) of both, of NOW's moving and resting frames, and each
collection's physics steps per episode; and checks that the episodes whose frame was at rest
in NOW are the same rows in REST (the wait only runs while the object moves). Episodes written
in one folder only (discarded in the other: an object can roll off the table while it waits)
are left out of every figure but the steps.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from pushgrasp.dataset import schema as S
from pushgrasp.dataset.reader import load_task
from pushgrasp.envs.workcell import moving
from pushgrasp.evaluate.stats import difference_by_object, mcnemar, wilson

IMAGE = {"grasp": S.PATCH, "push": S.IMAGE_BEGIN}


def outcome(task: str, d: dict) -> np.ndarray:
    """Per row: grasp held (1/0), or push made contact (1/0)."""
    return d[S.SUCCESS].astype(int) if task == "grasp" else d[S.CONTACT].astype(int)


def rate(x: np.ndarray) -> str:
    if not len(x):
        return "-"
    lo, hi = wilson(int(x.sum()), len(x))
    return f"{x.mean():.1%} [{lo:.1%}, {hi:.1%}] of {len(x)}"


def pair(task: str, split: str, now_dir: Path, rest_dir: Path) -> dict:
    now, rest = (load_task([d], task, split) for d in (now_dir, rest_dir))
    both = np.intersect1d(now[S.EPISODE_INDEX], rest[S.EPISODE_INDEX])  # an episode may be discarded in one only
    only = len(now[S.EPISODE_INDEX]) + len(rest[S.EPISODE_INDEX]) - 2 * len(both)
    now, rest = ({k: v[np.isin(d[S.EPISODE_INDEX], both)] for k, v in d.items()} for d in (now, rest))
    moved = moving(now[S.OBJECT_VELOCITY])
    fast = moving(now[S.OBJECT_VELOCITY], spin=np.inf)  # by speed alone
    same = all(np.array_equal(now[k][~moved], rest[k][~moved]) for k in (IMAGE[task], S.OBJECT_POSE))
    steps = [json.loads((d / f"summary-{task}-{split}.json").read_text())["physics_steps_per_episode"]
             for d in (now_dir, rest_dir)]
    o_now, o_rest = outcome(task, now), outcome(task, rest)
    paired = mcnemar(list(o_rest), list(o_now)) | difference_by_object(
        list(o_rest), list(o_now), [o.decode() for o in now[S.OBJECT_ID]])
    return {"rows": len(moved), "only": only, "moving": int(moved.sum()), "fast": int(fast.sum()),
            "moving_rest": int(moving(rest[S.OBJECT_VELOCITY]).sum()),
            "now": rate(o_now), "rest": rate(o_rest), "now_moving": rate(o_now[moved]),
            "now_resting": rate(o_now[~moved]), "rest_moving": rate(o_rest[moved]),
            "steps": steps, "resting_rows_the_same": same, "paired": paired}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", choices=sorted(IMAGE), default="grasp")
    p.add_argument("--split", default="train")
    p.add_argument("--pair", nargs=3, action="append", metavar=("NAME", "NOW", "REST"), required=True)
    a = p.parse_args()
    what = "success" if a.task == "grasp" else "contact"
    print(f"| {a.task} episodes ({a.split}) | rows | frames moving (test of rest / speed alone) | still moving after the wait "
          f"| {what} at 0.2 s | {what} at rest | at 0.2 s: moving frames / resting frames | moving frames' episodes at "
          f"rest | at rest minus at 0.2 s [95% over objects], McNemar | physics steps, 0.2 s / at rest "
          f"| resting rows the same |")
    print("| --- " * 11 + "|")
    for name, now, rest in a.pair:
        r = pair(a.task, a.split, Path(now), Path(rest))
        print(f"| {name} | {r['rows']} ({r['only']} in one only) | {r['moving']} ({r['moving'] / r['rows']:.1%}) / {r['fast']} "
              f"({r['fast'] / r['rows']:.1%}) | {r['moving_rest']} | {r['now']} | {r['rest']} | {r['now_moving']} / "
              f"{r['now_resting']} | {r['rest_moving']} | {r['paired']['difference']:+.1%} "
              f"[{r['paired']['ci95_by_object'][0]:+.1%}, {r['paired']['ci95_by_object'][1]:+.1%}], "
              f"{r['paired']['model_only']} won, {r['paired']['baseline_only']} lost, p = {r['paired']['p_value']:.2g} | "
              f"{r['steps'][0]:.0f} / {r['steps'][1]:.0f} | "
              f"{'yes' if r['resting_rows_the_same'] else 'NO'} |")


if __name__ == "__main__":
    main()
