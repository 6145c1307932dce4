"""The short grasp schedule against the long one on the same seeded grasps: physics steps per
episode and label agreement.

    $ .venv/bin/python benchmarks/grasp_schedule.py --episodes 2000 --seed 200
    $ .venv/bin/python benchmarks/grasp_schedule.py --episodes 1000 --seed 100 --set hold=0.04
    $ .venv/bin/python benchmarks/grasp_schedule.py --episodes 1000 --seed 300 --against long --jitter 0.0005
    $ .venv/bin/python benchmarks/grasp_schedule.py --episodes 150 --seed 100 --against long --timestep 0.004
    $ .venv/bin/python benchmarks/grasp_schedule.py --episodes 1000 --seed 200 --against long --sleep
    $ .venv/bin/python benchmarks/grasp_schedule.py --episodes 1000 --seed 200 --against long --sleep --objects out_of_family --split all

Each episode is drawn as `collect --task grasp` draws it (object, pose and the random grasp
from episode_seed(seed, "grasp", i), training objects unless ``--objects SET --split S``) and run with the long schedule; then
the same scene is set up again from the same seed with the short schedule's settle, and
the same grasp (table point and angle) is run with the short schedule. A label agrees when
both say success or both say failure. ``--set KEY=VALUE`` changes a field of the short
schedule (choose on one --seed, report on another). ``--against long`` runs the long
schedule twice, and ``--jitter M`` moves the second run's grasp point M metres in a seeded
random direction: with both, the agreement is the labels' own noise floor, how often a
label flips when the grasp moves by a fraction of a patch pixel (2.1 mm). ``--timestep S``
runs the second run's physics at S seconds a step instead of the scene's 2 ms (MuJoCo then
softens any contact whose timeconst is below twice S, as it does for every model, unless
``--no-refsafe`` turns that safeguard off and keeps every contact's own). ``--sleep`` runs
the second run with MuJoCo's sleeping on (the object, once at rest, is not simulated until
the fingers touch it; ``Workcell(sleep=True)``). Prints steps per episode, agreement with its
Wilson interval, the disagreements by reason, and the wall time and ``mj_step`` time per
episode.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import sys
import time

import numpy as np


def main() -> None:
    from pushgrasp import headless

    headless()
    import mujoco
    from tqdm import tqdm

    from pushgrasp.assets.index import load_objects
    from pushgrasp.envs.primitives import SCHEDULES
    from pushgrasp.envs.workcell import WorkcellCache
    from pushgrasp.episodes.policies import make
    from pushgrasp.episodes.scene import Discard, observe
    from pushgrasp.episodes.tasks import draw_episode, execute_grasp
    from pushgrasp.evaluate.stats import wilson

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=200)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--against", choices=sorted(SCHEDULES), default="short", help="the second run's schedule")
    p.add_argument("--jitter", type=float, default=0.0, help="m the second run's grasp point moves")
    p.add_argument("--timestep", type=float, default=None, help="s per physics step of the second run")
    p.add_argument("--no-refsafe", action="store_true",
                   help="the second run keeps contacts' timeconst below twice the step (MuJoCo's refsafe off)")
    p.add_argument("--sleep", action="store_true", help="the second run with MuJoCo's sleeping on")
    p.add_argument("--objects", default=None, help="object set folder (default: the shipped set)")
    p.add_argument("--split", default="train", choices=("train", "test", "all"), help="which of its objects")
    a = p.parse_args()
    if a.timestep is not None and a.timestep <= 0:
        p.error(f"--timestep must be > 0, got {a.timestep}")
    long = SCHEDULES["long"]
    other = SCHEDULES[a.against]
    for kv in a.set:
        key, value = kv.split("=", 1)
        kind = type(getattr(other, key))
        if value == "None":
            parsed = None
        elif kind is bool:
            parsed = value == "True"
        else:
            parsed = float(value) if kind is type(None) else kind(value)
        other = dataclasses.replace(other, **{key: parsed})
    objects = load_objects(a.objects).split(a.split)
    if not objects:
        p.error(f"the object set has no {a.split!r} objects")
    cells = {"long": WorkcellCache(), "second": WorkcellCache(sleep=a.sleep)}
    policy = make("grasp", "random")
    steps = {"long": [], "second": []}
    seconds = {"long": 0.0, "second": 0.0}
    step_seconds = {"long": 0.0, "second": 0.0}
    agree, pairs = 0, collections.Counter()
    for i in tqdm(range(a.episodes), mininterval=10, file=sys.stderr):
        outcomes = {}
        action = None
        for name, schedule in (("long", long), ("second", other)):
            _, rng, k = draw_episode(a.seed, "grasp", i, len(objects))
            cell = cells[name].get(objects[k])
            if name == "second" and a.timestep:
                cell.model.opt.timestep = a.timestep  # the servo targets still change every 20 ms
            if name == "second" and a.no_refsafe:
                cell.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_REFSAFE
            n0, s0, t0 = cell.n_steps, cell.step_seconds, time.perf_counter()
            try:
                settle, still = schedule.settle_phases()
                obs = observe(cell, rng, still=still, settle=settle)
                if action is None:
                    action = policy(obs, rng)
                elif a.jitter:
                    turn = np.random.default_rng([a.seed, i, 1]).uniform(0, 2 * np.pi)
                    action = dataclasses.replace(action, xy=action.xy + a.jitter * np.array([np.cos(turn), np.sin(turn)]))
                outcomes[name] = execute_grasp(cell, action, schedule)
            except Discard:
                break
            finally:
                seconds[name] += time.perf_counter() - t0
                step_seconds[name] += cell.step_seconds - s0
            steps[name].append(cell.n_steps - n0)
        if len(outcomes) < 2:
            continue
        lo, sh = outcomes["long"], outcomes["second"]
        agree += lo.success == sh.success
        pairs[(lo.reason, sh.reason)] += 1
    n = sum(pairs.values())
    lo_ci, hi_ci = wilson(agree, n)
    print(f"second run: {a.against} schedule {other}, grasp point moved {1000 * a.jitter:g} mm, "
          + (f"at {1000 * a.timestep:g} ms a step" if a.timestep else "at the scene's timestep")
          + (", refsafe off" if a.no_refsafe else "") + (", sleeping on" if a.sleep else ""))
    print(f"{n} grasps (seed {a.seed}) on {a.split!r} objects of {a.objects or 'the shipped set'}, both schedules run")
    for name in ("long", "second"):
        print(f"  {name:6s}: {np.mean(steps[name]):.0f} physics steps per episode (scene and grasp), "
              f"{1000 * seconds[name] / max(1, len(steps[name])):.1f} ms per episode, "
              f"{1000 * step_seconds[name] / max(1, len(steps[name])):.1f} ms of it in mj_step")
    print(f"  labels agree on {agree} of {n}: {agree / n:.2%} [{lo_ci:.2%}, {hi_ci:.2%}]")
    succ = {k: sum(v for (x, y), v in pairs.items() if (x if k == 'long' else y) == 'held') / n for k in ('long', 'second')}
    print(f"  success rate: long {succ['long']:.1%}, second {succ['second']:.1%}")
    for (x, y), v in sorted(pairs.items(), key=lambda kv: -kv[1]):
        print(f"    long {x:18s} second {y:18s} {v}")


if __name__ == "__main__":
    main()
