"""How objects move after the drop that precedes a grasp episode's frame: toppling or rocking.

    $ .venv/bin/python benchmarks/rest_motion.py --objects out_of_family_val
    $ .venv/bin/python benchmarks/rest_motion.py --objects out_of_family_val --ids random_502 random_510 --solver

Every object of the set is dropped ``--drops`` times (seeds 0, 1, ...) as an episode drops it
and left 0.7 s with the arm still; prints how many objects rest as built with their
centre of mass off the polygon of the vertices within 1 mm of the table, and how many drops
are still moving by the test of rest (`Workcell.at_rest`) then. For the objects
named by ``--ids`` (any part of their id), each one's first drop from the frame (0.2 s) to
0.7 s: how far it turns and shifts, its mean spin, and how often its main spin axis changes
sign in 25 readings (rocking in place turns it often). ``--solver`` counts those objects'
drops still moving at 0.7 s under four other solver settings, one at a time. Counts, not timings.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

LATE = 0.7  # s after the drop: the 0.2 s settle and the 0.5 s `--still` wait
SOLVERS = ("as built", "elliptic cones", "1 ms step", "200 iterations", "10 no-slip iterations")


def solver(cell, name: str) -> None:
    import mujoco

    o = cell.model.opt
    if name == "elliptic cones":
        o.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    elif name == "1 ms step":
        o.timestep = 0.001
    elif name == "200 iterations":
        o.iterations, o.tolerance = 200, 1e-10
    elif name == "10 no-slip iterations":
        o.noslip_iterations = 10


def moving_late(cell, seed: int) -> bool:
    """Drop as an episode does; whether the object is still moving LATE s after the drop."""
    cell.reset(np.random.default_rng(seed), settle=LATE)
    return not cell.at_rest()


def closer_look(cell) -> str:
    """The first drop, from the frame (0.2 s) to 0.7 s."""
    from pushgrasp.envs.workcell import rotation_degrees

    cell.reset(np.random.default_rng(0), settle=0.2)
    before = cell.object_pose()
    spins = []
    for _ in range(25):
        cell.run(0.02)
        spins.append(cell.object_velocity()[3:])
    after = cell.object_pose()
    p0, p1 = before[:2], after[:2]
    spins = np.array(spins)
    turn = float(rotation_degrees(before[3:], after[3:]))
    main = spins[:, np.argmax(np.abs(spins).mean(axis=0))]
    flips = int((np.diff(np.sign(main)) != 0).sum())
    return (f"turns {turn:.1f} deg, shifts {1000 * np.linalg.norm(p1 - p0):.2f} mm, "
            f"spin {np.linalg.norm(spins, axis=1).mean():.3f} rad/s, main axis changes sign {flips} times")


def main(argv: list[str] | None = None) -> None:
    from pushgrasp import headless

    headless()
    import trimesh

    from pushgrasp.assets.build import off_support
    from pushgrasp.assets.index import load_objects
    from pushgrasp.envs.workcell import Workcell

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--objects", default=None, help="object set folder (default: the shipped set)")
    p.add_argument("--split", default="all", choices=("train", "test", "all"))
    p.add_argument("--drops", type=int, default=3)
    p.add_argument("--ids", nargs="*", default=[], help="objects to look at closer (parts of their ids)")
    p.add_argument("--solver", action="store_true", help="the --ids objects' drops under other solver settings")
    a = p.parse_args(argv)
    objects = load_objects(a.objects).split(a.split)
    if not objects:
        p.error(f"the object set has no {a.split!r} objects")
    off, late, late_objects = 0, 0, []
    for obj in objects:
        off += off_support(trimesh.load(obj.visual, force="mesh"), np.asarray(obj.com))
        cell = Workcell(obj)
        n = sum(moving_late(cell, k) for k in range(a.drops))
        cell.close()
        late += n
        if n:
            late_objects.append(obj.object_id)
    print(json.dumps({"objects": len(objects), "centre of mass off the support as built": off,
                      "drops": len(objects) * a.drops, f"moving {LATE} s after the drop": late,
                      "on objects": len(late_objects)}))
    chosen = [o for o in objects if any(i in o.object_id for i in a.ids)]
    for obj in chosen:
        cell = Workcell(obj)
        print(f"  {obj.object_id}: {closer_look(cell)}")
        cell.close()
    if a.solver and chosen:
        for name in SOLVERS:
            n = 0
            for obj in chosen:
                cell = Workcell(obj)
                solver(cell, name)
                n += sum(moving_late(cell, k) for k in range(a.drops))
                cell.close()
            print(f"  {name}: {n} of {len(chosen) * a.drops} drops moving {LATE} s after the drop")


if __name__ == "__main__":
    main()
