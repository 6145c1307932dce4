"""How much of an episode MuJoCo's sleeping spares: when each object falls asleep after its
drop, and the share of a grasp's physics steps the object spends asleep.

    $ .venv/bin/python benchmarks/sleep_share.py
    $ .venv/bin/python benchmarks/sleep_share.py --objects out_of_family --split all

Drops: every object of the split is reset three times (seeds 0 to 2), left the long
schedule's 0.2 s settle, then watched with the arm still for up to 0.5 s more. An object is
"asleep by the settle's end" if it sleeps by then after every drop, "never" if it has not
slept 0.7 s after any of them. Grasps: ``--grasps N`` random grasps drawn as `collect --task
grasp` draws them (seed ``--seed``), run with the ``--schedule`` given in workcells with
sleeping on, one physics step at a time so that each step's state can be read (the same
states as stepping in chunks); prints the share of steps the object was asleep. Counts, not
timings.
"""

from __future__ import annotations

import argparse
import collections

import numpy as np


def main(argv: list[str] | None = None) -> None:
    from pushgrasp import headless

    headless()
    from pushgrasp.assets.index import load_objects
    from pushgrasp.envs.primitives import SCHEDULES
    from pushgrasp.envs.workcell import Workcell, WorkcellCache
    from pushgrasp.episodes.policies import make
    from pushgrasp.episodes.scene import Discard, observe
    from pushgrasp.episodes.tasks import draw_episode, execute_grasp

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--objects", default=None, help="object set folder (default: the shipped set)")
    p.add_argument("--split", default="all", choices=("train", "test", "all"))
    p.add_argument("--grasps", type=int, default=60)
    p.add_argument("--seed", type=int, default=100)
    p.add_argument("--schedule", choices=sorted(SCHEDULES), default="long")
    a = p.parse_args(argv)
    objects = load_objects(a.objects).split(a.split)
    if not objects:
        p.error(f"the object set has no {a.split!r} objects")

    kinds, late = collections.Counter(), []
    for obj in objects:
        cell = Workcell(obj, sleep=True)
        tree = cell.model.body_treeid[cell.object_body]
        when = []
        for k in range(3):
            cell.reset(np.random.default_rng(k), settle=0.2)
            steps = 0
            while cell.data.tree_asleep[tree] < 0 and steps < cell.ticks(0.5):
                cell.step(1)
                steps += 1
            when.append(steps if cell.data.tree_asleep[tree] >= 0 else None)
        cell.close()
        kind = "never" if all(w is None for w in when) else "settle" if all(w == 0 for w in when) else "later"
        kinds[kind] += 1
        if kind == "never":
            late.append(obj.object_id)
    print(f"{len(objects)} objects ({a.split!r} of {a.objects or 'the shipped set'}), three drops each:")
    print(f"  asleep by the end of the 0.2 s settle after every drop: {kinds['settle']}")
    print(f"  later after some drop: {kinds['later']}")
    print(f"  not asleep 0.7 s after any drop: {kinds['never']}" + (f" ({', '.join(late)})" if late else ""))

    cells = WorkcellCache(sleep=True)
    policy, schedule = make("grasp", "random"), SCHEDULES[a.schedule]
    asleep = total = done = 0
    for i in range(a.grasps):
        _, rng, k = draw_episode(a.seed, "grasp", i, len(objects))
        cell = cells.get(objects[k])
        tree = cell.model.body_treeid[cell.object_body]
        step = cell.step

        def counted(n: int, step=step, cell=cell, tree=tree) -> None:
            nonlocal asleep, total
            for _ in range(n):
                step(1)
                asleep += int(cell.data.tree_asleep[tree] >= 0)
                total += 1

        cell.step = counted
        try:
            settle, still = schedule.settle_phases()
            obs = observe(cell, rng, still=still, settle=settle)
            execute_grasp(cell, policy(obs, rng), schedule)
            done += 1
        except Discard:
            pass
        finally:
            del cell.step
    print(f"{done} grasps (seed {a.seed}, {a.schedule} schedule): the object asleep in "
          f"{asleep / max(1, total):.0%} of {total} physics steps")


if __name__ == "__main__":
    main()
