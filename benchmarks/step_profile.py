"""Where `mj_step` spends its time in grasp episodes: MuJoCo's own timers by stage, and the
constraint solver's iterations and the contacts per step.

    $ .venv/bin/python benchmarks/step_profile.py --episodes 60 --seed 100 --schedule short

Episodes are drawn as `collect --task grasp` draws them (object, pose and random grasp from
episode_seed(seed, "grasp", i), training objects). Every physics step runs on its own, so the
solver's iteration count and the contacts are read after each; MuJoCo's timers (mjTIMER_*,
filled through mjcb_time) give each stage's share of the step's time. Shares, not timings:
the callback and single steps slow the step itself, and other work on the machine slows
every stage alike.
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np


def main() -> None:
    from pushgrasp import headless

    headless()
    import mujoco

    from pushgrasp.assets.index import load_objects
    from pushgrasp.envs.primitives import SCHEDULES
    from pushgrasp.envs.workcell import Workcell, WorkcellCache
    from pushgrasp.episodes.policies import make
    from pushgrasp.episodes.scene import Discard, observe
    from pushgrasp.episodes.tasks import draw_episode, execute_grasp

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=60)
    p.add_argument("--seed", type=int, default=100)
    p.add_argument("--schedule", choices=sorted(SCHEDULES), default="short")
    a = p.parse_args()

    iterations, contacts = [], []
    stepped = Workcell.step

    def one_at_a_time(cell: Workcell, n: int) -> None:
        for _ in range(n):
            stepped(cell, 1)
            iterations.append(int(cell.data.solver_niter[0]))
            contacts.append(int(cell.data.ncon))

    Workcell.step = one_at_a_time
    mujoco.set_mjcb_time(time.perf_counter)
    try:
        objects = load_objects(None).split("train")
        cells, policy, schedule = WorkcellCache(), make("grasp", "random"), SCHEDULES[a.schedule]
        stages: collections.Counter = collections.Counter()
        for i in range(a.episodes):
            _, rng, k = draw_episode(a.seed, "grasp", i, len(objects))
            cell = cells.get(objects[k])
            for t in range(mujoco.mjtTimer.mjNTIMER.value):
                cell.data.timer[t].duration = 0.0
            try:
                settle, still = schedule.settle_phases()
                obs = observe(cell, rng, still=still, settle=settle)
                execute_grasp(cell, policy(obs, rng), schedule)
            except Discard:
                pass
            for t in range(mujoco.mjtTimer.mjNTIMER.value):
                stages[mujoco.mjtTimer(t).name] += cell.data.timer[t].duration
    finally:
        mujoco.set_mjcb_time(None)
        Workcell.step = stepped
    it = np.asarray(iterations)
    print(f"{a.episodes} grasp episodes (seed {a.seed}, {a.schedule} schedule), {len(it)} physics steps")
    print(f"  solver iterations per step: mean {it.mean():.2f}, median / 90th / 99th percentile / max "
          f"{' / '.join(f'{q:g}' for q in np.percentile(it, [50, 90, 99, 100]))}")
    print(f"  contacts per step: mean {np.mean(contacts):.1f}")
    total = stages.pop("mjTIMER_STEP")
    print("  share of mj_step's time by stage (stages nest: forward holds position, velocity, constraint ...)")
    for name, seconds in stages.most_common():
        if seconds > 0:
            print(f"    {name.removeprefix('mjTIMER_').lower():16s} {seconds / total:6.1%}")


if __name__ == "__main__":
    main()
