"""collect --backend warp: episodes/s against the number of worlds, where the time goes, and how
its labels compare with C MuJoCo's on the same seeded episodes.

    $ .venv/bin/python benchmarks/warp_backend.py --worlds 1 8 64 512 4096 8192 --episodes 8192 --device cuda:0
    $ .venv/bin/python benchmarks/warp_backend.py --worlds 4 16 --episodes 64 --device cpu
    $ .venv/bin/python benchmarks/warp_backend.py --compare --episodes 300 --worlds 32 --device cpu [--task push]
    $ .venv/bin/python benchmarks/warp_backend.py --compare --renderers --episodes 300 --worlds 32 --device cpu
    $ .venv/bin/python benchmarks/warp_backend.py --worlds 64 512 4096 --episodes 8192 --render cpu warp --device cuda:0

Throughput: for each N, ``--episodes`` grasp episodes collected with ``--backend warp --worlds
N`` into a fresh folder (after one untimed warm-up run that compiles Warp's kernels), and the
wall time split into physics (the worlds stepping, synchronised), rendering (the overhead
frames, on the CPU), writing (shards) and control (everything else: the episodes' own code,
IK, state copies between the device and the workcells). Medians over ``--repeats``. With
``--render cpu warp`` each renderer is timed (``collect --render``): the CPU renderer draws each
world's frame from its workcell, MuJoCo Warp's draws all the worlds that ask in one call.

``--compare`` collects the same episodes of ``--task`` with the local backend (C MuJoCo) and
with warp (or, with ``--renderers``, with warp twice: the CPU renderer and the batched one)
and compares the images (grey levels) and every label: the yes/no ones (grasp success, push and poke contact)
episode by episode and as rates with Wilson intervals; the numeric ones (grasp point, push
action and the object's motion, poke response, surface and point) as means with intervals,
their paired difference, how many are equal, and a two-sample Kolmogorov-Smirnov test. Warp's
CPU device runs the same kernels as a GPU, slowly: its figures are for correctness, not speed.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def _collect(out: Path, episodes: int, task: str = "grasp", **kw) -> tuple[dict, dict]:
    """One collection; (its summary, seconds spent rendering and writing)."""
    from pushgrasp.collect import cli
    from pushgrasp.dataset.writer import ShardWriter
    from pushgrasp.envs.batched import BatchedWorkcells
    from pushgrasp.envs.workcell import Workcell

    spent = {"render": 0.0, "write": 0.0}
    render, frames, finalize = Workcell.render_rgb_height, BatchedWorkcells.frames, ShardWriter.finalize

    def timed(fn, key):
        def wrapper(self):
            t0 = time.perf_counter()
            try:
                return fn(self)
            finally:
                spent[key] += time.perf_counter() - t0
        return wrapper

    Workcell.render_rgb_height, ShardWriter.finalize = timed(render, "render"), timed(finalize, "write")
    BatchedWorkcells.frames = timed(frames, "render")
    try:
        summary = cli.run(cli.CollectConfig(task=task, n=episodes, out=str(out), **kw))
    finally:
        Workcell.render_rgb_height, BatchedWorkcells.frames, ShardWriter.finalize = render, frames, finalize
    return summary, spent


def throughput(a: argparse.Namespace) -> None:
    import warp

    print(f"device {a.device or warp.get_device()}, {a.episodes} {a.task} episodes per run, median of {a.repeats}")
    print("| renderer | worlds | episodes/s | physics | rendering | writing | control |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    with tempfile.TemporaryDirectory() as tmp:
        for render in a.render:
            _collect(Path(tmp) / f"warm-{render}", min(a.episodes, a.worlds[0]), a.task, backend="warp",
                     worlds=a.worlds[0], device=a.device, render=render)
            for n in a.worlds:
                rows = []
                for r in range(a.repeats):
                    summary, spent = _collect(Path(tmp) / f"{render}-w{n}-{r}", a.episodes, a.task, backend="warp",
                                              worlds=n, device=a.device, render=render)
                    wall = summary["wall_seconds"]
                    physics = summary["physics_seconds"]
                    rows.append((a.episodes / wall, physics / wall, spent["render"] / wall, spent["write"] / wall,
                                 1 - (physics + spent["render"] + spent["write"]) / wall))
                med = [statistics.median(c) for c in zip(*rows, strict=True)]
                print(f"| {render} | {n} | {med[0]:.1f} | {med[1]:.0%} | {med[2]:.0%} | {med[3]:.0%} | {med[4]:.0%} |")


def _labels(task: str, d: dict) -> tuple[dict, dict]:
    """A task's labels as (yes/no labels, numeric labels), each a name -> per-episode array."""
    from pushgrasp.dataset import schema as S
    from pushgrasp.envs.workcell import rotation_degrees

    if task == "grasp":
        return {"success": d[S.SUCCESS]}, {"grasp x (m)": d[S.GRASP_XY][:, 0], "grasp y (m)": d[S.GRASP_XY][:, 1]}
    if task == "push":
        a, before, after = d[S.ACTION], d[S.OBJECT_POSE], d[S.POSE_AFTER]
        move = after[:, :2] - before[:, :2]
        numeric = {f"action {k} (m)": a[:, i] for i, k in enumerate(("x start", "y start", "x final", "y final", "z"))}
        numeric |= {"object moved x (m)": move[:, 0], "object moved y (m)": move[:, 1],
                    "object moved, length (m)": np.linalg.norm(move, axis=1),
                    "object turned (deg)": rotation_degrees(before[:, 3:], after[:, 3:])}
        return {"contact": d[S.CONTACT]}, numeric
    r = d[S.RESPONSE]
    return {"contact": d[S.CONTACT]}, {"slope (N/mm)": r[:, 0], "intercept (N)": r[:, 1],
                                       "surface z (m)": d[S.SURFACE_Z], "poke x (m)": d[S.POKE_XY][:, 0],
                                       "poke y (m)": d[S.POKE_XY][:, 1]}


def compare(a: argparse.Namespace) -> None:
    """Every label of ``a.task`` on the same seeded episodes, C MuJoCo against MuJoCo Warp: yes/no
    labels episode by episode and as rates; numeric labels as means with their intervals, the
    paired difference, and a two-sample Kolmogorov-Smirnov test of the two distributions."""
    from scipy.stats import ks_2samp

    from pushgrasp.dataset import schema as S
    from pushgrasp.dataset.reader import load_task
    from pushgrasp.evaluate.stats import mean_ci, wilson

    warp = dict(backend="warp", worlds=a.worlds[0], device=a.device)
    # (name, folder, collect's arguments) of the two sides: C MuJoCo against warp, or warp's two renderers
    sides = ((("C MuJoCo", "c", dict(workers=1)), ("warp", "w", warp)) if not a.renderers else
             (("CPU renderer", "w", warp), ("warp renderer", "wr", dict(warp, render="warp"))))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(a.keep or tmp)
        (cn, cd, ck), (wn, wd, wk) = sides
        c, _ = _collect(root / f"{a.task}-{cd}", a.episodes, a.task, **ck)
        w, _ = _collect(root / f"{a.task}-{wd}", a.episodes, a.task, **wk)
        x, y = (load_task([root / f"{a.task}-{b}"], a.task, "train") for b in (cd, wd))
    common = np.intersect1d(x[S.EPISODE_INDEX], y[S.EPISODE_INDEX])
    x, y = ({k: v[np.isin(d[S.EPISODE_INDEX], common)] for k, v in d.items()} for d in (x, y))
    n = len(common)
    print(f"{a.episodes} {a.task} episodes, {n} written by both ({cn}: {c['written']}, {wn}: {w['written']}); "
          f"physics steps per episode: {c['physics_steps_per_episode']:.0f}, {w['physics_steps_per_episode']:.0f}")
    for field in S.IMAGE_FIELDS[a.task]:
        diff = np.abs(x[field].astype(int) - y[field].astype(int))
        print(f"{field}: {wn} - {cn}, grey levels of 255: mean |difference| {diff.mean():.3f}, "
              f"pixels beyond 2 levels {(diff.max(axis=-1) > 2).mean():.2%}, beyond 8 {(diff.max(axis=-1) > 8).mean():.2%}, "
              f"largest {diff.max()}")
    (flags_c, num_c), (flags_w, num_w) = _labels(a.task, x), _labels(a.task, y)
    for name in flags_c:
        p, q = flags_c[name].astype(bool), flags_w[name].astype(bool)
        agree = int((p == q).sum())
        lo, hi = wilson(agree, n)
        print(f"{name}: agrees on {agree} of {n}: {agree / n:.1%} [{lo:.1%}, {hi:.1%}]")
        for backend, v in ((cn, p), (wn, q)):
            k = int(v.sum())
            lo, hi = wilson(k, n)
            print(f"  {backend}: {k / n:.1%} [{lo:.1%}, {hi:.1%}]")
    if a.task == "grasp":
        flips = {}
        for i in np.flatnonzero(x[S.SUCCESS] != y[S.SUCCESS]):
            pair = (S.GRASP_REASONS[x[S.GRASP_REASON][i]], S.GRASP_REASONS[y[S.GRASP_REASON][i]])
            flips[pair] = flips.get(pair, 0) + 1
        for (p, q), k in sorted(flips.items(), key=lambda kv: -kv[1]):
            print(f"    {cn}: {p:18s} {wn}: {q:18s} {k}")
        rows, which = np.ones(n, dtype=bool), "every episode"  # the grasp point is chosen before the grasp
    else:  # a push or poke that missed has no motion or response to compare
        flag = next(iter(flags_c))
        rows = flags_c[flag].astype(bool) & flags_w[flag].astype(bool)
        which = f"the {int(rows.sum())} episodes where both say {flag}"

    def cell(m: dict) -> str:
        return f"{m['mean']:.4g} [{m['ci95'][0]:.4g}, {m['ci95'][1]:.4g}]"

    print(f"numeric labels, on {which} (means with 95% intervals; the paired difference {wn} - {cn}; "
          "episodes with equal values; median |difference|; KS p):")
    print(f"| label | {cn} | {wn} | paired difference | equal | median abs. difference | KS p |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name in num_c:
        p, q = num_c[name][rows].astype(float), num_w[name][rows].astype(float)
        print(f"| {name} | {cell(mean_ci(p))} | {cell(mean_ci(q))} | {cell(mean_ci(q - p))} | {int((p == q).sum())} | "
              f"{np.median(np.abs(q - p)):.3g} | {ks_2samp(p, q, method='asymp').pvalue:.2f} |")


def main() -> None:
    from pushgrasp import headless

    headless()
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--worlds", type=int, nargs="+", default=[1, 8, 64, 512, 4096, 8192])
    p.add_argument("--episodes", type=int, default=1024)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--device", default=None, help="Warp device: cpu, cuda:0 (default: Warp's)")
    p.add_argument("--compare", action="store_true", help="labels against C MuJoCo on the same episodes")
    p.add_argument("--task", choices=("grasp", "push", "poke"), default="grasp")
    p.add_argument("--render", nargs="+", choices=("cpu", "warp"), default=["cpu"],
                   help="throughput: the renderers to time, each at every --worlds")
    p.add_argument("--renderers", action="store_true",
                   help="with --compare: warp's two renderers on the same episodes, not C MuJoCo against warp")
    p.add_argument("--keep", default=None,
                   help="with --compare: collect into TASK-c and TASK-w under this folder and keep them "
                        "(a second run resumes them) rather than into a temporary folder")
    a = p.parse_args()
    compare(a) if a.compare else throughput(a)


if __name__ == "__main__":
    main()
