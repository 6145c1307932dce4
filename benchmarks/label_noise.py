"""How far a push's or a poke's label moves when the action itself moves by a fraction of a
millimetre: the labels' own noise, against which a change of physics can be judged.

    $ .venv/bin/python benchmarks/label_noise.py --task push --episodes 500 --seed 500 --jitter 0.0005
    $ .venv/bin/python benchmarks/label_noise.py --task poke --episodes 2000 --seed 7 --jitter 0.0001

Each episode is drawn as `collect --task T` draws it (object, pose and the random action
from episode_seed(seed, T, i), training objects) and run; then the same scene is set up
again from the same seed and the same action is run translated by ``--jitter`` metres in a
seeded random direction (a push's start and end alike, its height unchanged; a poke's point,
its probe pose found again there, and the episode left out when the moved point cannot be
poked). With ``--jitter 0`` the second run repeats the first, which shows the benchmark
itself is deterministic. Prints the figures `benchmarks/label_agreement.py --task T` prints
for two collections: for pushes how far apart the object ends (table plane, mm: median,
90th percentile, largest) beside how far the push moved it, and how many "missed" flags
agree; for pokes how far apart the slopes of force against depth are (N/mm) where both
touched, and how many "touched" flags agree.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np


def main() -> None:
    from pushgrasp import headless

    headless()
    from label_agreement import agreement, poke_figures, spread  # the same figures as for two collections
    from tqdm import tqdm

    from pushgrasp.assets.index import load_objects
    from pushgrasp.envs.primitives import poke, poke_pose
    from pushgrasp.envs.workcell import WorkcellCache
    from pushgrasp.episodes.policies import make
    from pushgrasp.episodes.scene import Discard, check_on_table, guarded, observe
    from pushgrasp.episodes.tasks import POKE_STILL, draw_episode, execute_push, first_spot

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="push", choices=("push", "poke"))
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--seed", type=int, default=500)
    p.add_argument("--jitter", type=float, default=0.0005, help="m the second run's action moves")
    a = p.parse_args()
    objects = load_objects(None).split("train")
    cells = WorkcellCache()
    policy = make(a.task, "random")

    pairs, moved, unpokable = [], [], 0
    for i in tqdm(range(a.episodes), mininterval=10, file=sys.stderr):
        outcomes, action = [], None
        for _ in range(2):
            _, rng, k = draw_episode(a.seed, a.task, i, len(objects))
            cell = cells.get(objects[k])
            turn = np.random.default_rng([a.seed, i, 1]).uniform(0, 2 * np.pi)
            shift = a.jitter * np.array([np.cos(turn), np.sin(turn)])
            try:
                if a.task == "push":
                    obs = observe(cell, rng)
                    before = cell.object_pose()
                    action = policy(obs, rng) if action is None else \
                        dataclasses.replace(action, start=action.start + shift, final=action.final + shift)
                    outcomes.append(execute_push(cell, action))
                else:
                    obs = observe(cell, rng, still=POKE_STILL)
                    if action is None:
                        action, spot = first_spot(cell, obs, rng, policy)  # as a poke episode picks it
                    else:
                        action = action + shift
                        spot = poke_pose(cell, float(action[0]), float(action[1]), obs.height)
                        if spot is None:
                            unpokable += 1
                            break
                    outcomes.append(guarded(poke, cell, float(action[0]), float(action[1]), spot))
                check_on_table(cell)  # as collect: an episode that sends the object off the table is discarded
            except Discard:
                break
        if len(outcomes) < 2:
            continue
        first, second = outcomes
        if a.task == "push":
            pairs.append((1000 * np.linalg.norm(first.pose_after[:2] - second.pose_after[:2]),
                          first.contact, second.contact))
            moved.append(1000 * np.linalg.norm(first.pose_after[:2] - before[:2]))
        else:
            pairs.append((first.response[0], second.response[0], first.contact, second.contact))
    rows = np.array(pairs, dtype=float)
    noun = {"push": "pushes", "poke": "pokes"}[a.task]
    head = f"{len(rows)} {noun} (seed {a.seed}), the second moved {1000 * a.jitter:g} mm:"
    if a.task == "push":
        print(f"{head} the object ends {spread(rows[:, 0])} mm apart; the push moved it median "
              f"{np.median(moved):.1f} mm; 'missed' agrees on {agreement(rows[:, 1], rows[:, 2])}")
    else:
        print(f"{head} {poke_figures(rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3])}; "
              f"{unpokable} moved points could not be poked")


if __name__ == "__main__":
    main()
