"""How far a push's outcome moves when the push itself moves by a fraction of a millimetre:
the push labels' own noise, against which a change of physics can be judged.

    $ .venv/bin/python benchmarks/push_noise.py --episodes 500 --seed 500 --jitter 0.0005

Each episode is drawn as `collect --task push` draws it (object, pose and the random push
from episode_seed(seed, "push", i), training objects) and run; then the same scene is set
up again from the same seed and the same push is run translated by ``--jitter`` metres in a
seeded random direction (start and end alike, height unchanged). With ``--jitter 0`` the
second run repeats the first, which shows the benchmark itself is deterministic. Prints
how far apart the object ends (table plane, mm: median, 90th percentile, largest) beside
how far the push moved it, and how many "missed" flags agree: the figures
`benchmarks/label_agreement.py --task push` prints for two collections.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np


def main() -> None:
    from pushgrasp import headless

    headless()
    from label_agreement import agreement, spread  # the same figures as for two collections
    from tqdm import tqdm

    from pushgrasp.assets.index import load_objects
    from pushgrasp.envs.workcell import WorkcellCache
    from pushgrasp.episodes.policies import make
    from pushgrasp.episodes.scene import Discard, check_on_table, observe
    from pushgrasp.episodes.tasks import draw_episode, execute_push

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--seed", type=int, default=500)
    p.add_argument("--jitter", type=float, default=0.0005, help="m the second run's push moves")
    a = p.parse_args()
    objects = load_objects(None).split("train")
    cells = WorkcellCache()
    policy = make("push", "random")
    apart, moved, contacts = [], [], []
    for i in tqdm(range(a.episodes), mininterval=10, file=sys.stderr):
        outcomes, action = [], None
        for _ in range(2):
            _, rng, k = draw_episode(a.seed, "push", i, len(objects))
            cell = cells.get(objects[k])
            try:
                obs = observe(cell, rng)
                before = cell.object_pose()
                if action is None:
                    action = policy(obs, rng)
                else:
                    turn = np.random.default_rng([a.seed, i, 1]).uniform(0, 2 * np.pi)
                    shift = a.jitter * np.array([np.cos(turn), np.sin(turn)])
                    action = dataclasses.replace(action, start=action.start + shift, final=action.final + shift)
                outcomes.append(execute_push(cell, action))
                check_on_table(cell)  # as collect: a push that sends the object off the table is discarded
            except Discard:
                break
        if len(outcomes) < 2:
            continue
        first, second = outcomes
        apart.append(1000 * np.linalg.norm(first.pose_after[:2] - second.pose_after[:2]))
        moved.append(1000 * np.linalg.norm(first.pose_after[:2] - before[:2]))
        contacts.append((first.contact, second.contact))
    contact = np.array(contacts)
    print(f"{len(apart)} pushes (seed {a.seed}), the second moved {1000 * a.jitter:g} mm: the object ends "
          f"{spread(np.array(apart))} mm apart; the push moved it median {np.median(moved):.1f} mm; "
          f"'missed' agrees on {agreement(contact[:, 0], contact[:, 1])}")


if __name__ == "__main__":
    main()
