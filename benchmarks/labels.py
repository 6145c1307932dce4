"""How much the push and poke labels of a data folder can be trusted: prints the figures.

    $ .venv/bin/python benchmarks/labels.py data            # train and test shards of data/

Poke: first-sample force (the press must start clear of the surface), spurious dips in the
traces, slopes by material with the AUC of each pair of materials, and the rigid limit: the
same press on the bare table, which measures the arm's own give. Push: how many pushes moved
the object, and how many leave it inside the push window (the object's reach, its centre's
distance from the window centre plus half its extent, within the window's half side).
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from pushgrasp.dataset import schema as S
from pushgrasp.dataset.reader import load_task
from pushgrasp.learn.train import roc_auc

DIP = 0.5  # N, a fall of the force below its running maximum counted as a dip
FIRST = 0.5  # N, the most a trace may read in its first sample


def rigid_limit() -> float:
    """Slope (N/mm) of a press on the bare table."""
    from pushgrasp.envs.primitives import PokePose, poke
    from pushgrasp.envs.workcell import Workcell

    cell = Workcell(None)
    cell.reset(np.random.default_rng(0))
    return poke(cell, 0.05, 0.05, PokePose(yaw=0.0, surface_z=0.0, clearance=np.inf)).response[0]


def poke_report(folders: list[str], split: str) -> None:
    d = load_task(folders, "poke", split)
    if not d:
        return
    force, contact = d[S.FORCE], d[S.CONTACT] > 0
    running = np.maximum.accumulate(force, axis=1)
    dips = (running - force).max(axis=1) > DIP
    print(f"poke {split}: {len(force)} pokes, {contact.mean():.1%} in contact; first sample > {FIRST} N: "
          f"{(force[:, 0] > FIRST).sum()}; dips > {DIP} N in {dips[contact].mean():.1%} of contact traces")
    slope, material = d[S.RESPONSE][contact, 0], d[S.MATERIAL][contact].astype(str)
    names = sorted(set(material), key=lambda m: np.median(slope[material == m]))
    for m in names:
        s = slope[material == m]
        print(f"  {m:7s} n={len(s):4d} slope N/mm: 5% {np.percentile(s, 5):.3f}  median {np.median(s):.3f}"
              f"  95% {np.percentile(s, 95):.3f}  max {s.max():.3f}")
    for a, b in itertools.combinations(names, 2):
        pair = np.isin(material, [a, b])
        print(f"  AUC {a} < {b}: {roc_auc(slope[pair], material[pair] == b):.3f}")


def push_report(folders: list[str], split: str) -> None:
    d = load_task(folders, "push", split)
    if not d:
        return
    reach = np.linalg.norm(d[S.POSE_AFTER][:, :2] - d[S.WINDOW_CENTER], ord=np.inf, axis=1)
    inside = reach + d[S.OBJECT_EXTENT] / 2 <= S.PUSH_WINDOW / 2
    print(f"push {split}: {len(reach)} pushes, {d[S.CONTACT].mean():.1%} moved the object; "
          f"{inside.mean():.1%} leave it inside the window")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("data", nargs="+", help="data folders")
    a = p.parse_args()
    for split in ("train", "test"):
        push_report(a.data, split)
        poke_report(a.data, split)
    print(f"rigid limit (press on the bare table): {rigid_limit():.3f} N/mm")


if __name__ == "__main__":
    main()
