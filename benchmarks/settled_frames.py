"""How often the object is still moving when a grasp episode's frame is drawn.

    $ .venv/bin/python benchmarks/settled_frames.py
    $ .venv/bin/python benchmarks/settled_frames.py --objects out_of_family

Every object of the split is dropped ``--drops`` times (seeds 0, 1, ...) as `collect --task
grasp` and `evaluate-in-sim` drop it, and left the long schedule's 0.2 s settle, the moment
the overhead frame that chooses the grasp is drawn; then the arm stays still for 0.4 s more
(about when the fingers of a grasp reach the object). Prints how many drops leave the object
moving faster than 5 mm/s at the frame (`REST_SPEED`, the speed below which `Workcell.settle` calls it at rest), how many
see it move more than 2 mm (about a patch pixel) in the 0.4 s after, and the objects that
did. Counts, not timings.
"""

from __future__ import annotations

import argparse

import numpy as np

PIXEL = 0.002  # m, about a 64-pixel patch's pixel (2.1 mm)


def main(argv: list[str] | None = None) -> None:
    from pushgrasp import headless

    headless()
    from pushgrasp.assets.index import load_objects
    from pushgrasp.envs.workcell import REST_SPEED, Workcell

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--objects", default=None, help="object set folder (default: the shipped set)")
    p.add_argument("--split", default="all", choices=("train", "test", "all"))
    p.add_argument("--drops", type=int, default=5)
    a = p.parse_args(argv)
    objects = load_objects(a.objects).split(a.split)
    if not objects:
        p.error(f"the object set has no {a.split!r} objects")
    moving, moved, who = 0, 0, {}
    for obj in objects:
        cell = Workcell(obj)
        for k in range(a.drops):
            cell.reset(np.random.default_rng(k), settle=0.2)
            speed = float(np.linalg.norm(cell.object_velocity()[:3]))
            start = cell.object_pose()[:2]
            cell.run(0.4)
            shift = float(np.linalg.norm(cell.object_pose()[:2] - start))
            moving += speed > REST_SPEED
            if shift > PIXEL:
                moved += 1
                who[obj.object_id] = who.get(obj.object_id, 0) + 1
        cell.close()
    n = len(objects) * a.drops
    print(f"{len(objects)} objects ({a.split!r} of {a.objects or 'the shipped set'}), {a.drops} drops each, {n} in all:")
    print(f"  moving faster than {1000 * REST_SPEED:g} mm/s when the frame is drawn: {moving} ({moving / n:.1%})")
    print(f"  moved more than {1000 * PIXEL:g} mm in the 0.4 s after: {moved} ({moved / n:.1%}), on {len(who)} objects"
          + (": " + ", ".join(f"{k} ({v})" for k, v in sorted(who.items())) if who else ""))


if __name__ == "__main__":
    main()
