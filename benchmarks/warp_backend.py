"""collect --backend warp: episodes/s against the number of worlds, where the time goes, and how
its labels compare with C MuJoCo's on the same seeded episodes.

    $ .venv/bin/python benchmarks/warp_backend.py --worlds 1 8 64 512 4096 8192 --episodes 8192 --device cuda:0
    $ .venv/bin/python benchmarks/warp_backend.py --worlds 4 16 --episodes 64 --device cpu
    $ .venv/bin/python benchmarks/warp_backend.py --compare --episodes 300 --worlds 32 --device cpu

Throughput: for each N, ``--episodes`` grasp episodes collected with ``--backend warp --worlds
N`` into a fresh folder (after one untimed warm-up run that compiles Warp's kernels), and the
wall time split into physics (the worlds stepping, synchronised), rendering (the overhead
frames, on the CPU), writing (shards) and control (everything else: the episodes' own code,
IK, state copies between the device and the workcells). Medians over ``--repeats``.

``--compare`` collects the same episodes with the local backend (C MuJoCo) and with warp and
prints per-episode label agreement, both success rates with Wilson intervals, and how the
other fields differ. Warp's CPU device runs the same kernels as a GPU, slowly: its figures
are for correctness, not speed.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def _collect(out: Path, episodes: int, **kw) -> tuple[dict, dict]:
    """One collection; (its summary, seconds spent rendering and writing)."""
    from pushgrasp.collect import cli
    from pushgrasp.dataset.writer import ShardWriter
    from pushgrasp.envs.workcell import Workcell

    spent = {"render": 0.0, "write": 0.0}
    render, finalize = Workcell.render_rgb_height, ShardWriter.finalize

    def timed(fn, key):
        def wrapper(self):
            t0 = time.perf_counter()
            try:
                return fn(self)
            finally:
                spent[key] += time.perf_counter() - t0
        return wrapper

    Workcell.render_rgb_height, ShardWriter.finalize = timed(render, "render"), timed(finalize, "write")
    try:
        summary = cli.run(cli.CollectConfig(task="grasp", n=episodes, out=str(out), **kw))
    finally:
        Workcell.render_rgb_height, ShardWriter.finalize = render, finalize
    return summary, spent


def throughput(a: argparse.Namespace) -> None:
    import warp

    print(f"device {a.device or warp.get_device()}, {a.episodes} grasp episodes per run, median of {a.repeats}")
    print("| worlds | episodes/s | physics | rendering | writing | control |")
    print("| --- | --- | --- | --- | --- | --- |")
    with tempfile.TemporaryDirectory() as tmp:
        _collect(Path(tmp) / "warm", min(a.episodes, a.worlds[0]), backend="warp", worlds=a.worlds[0], device=a.device)
        for n in a.worlds:
            rows = []
            for r in range(a.repeats):
                summary, spent = _collect(Path(tmp) / f"w{n}-{r}", a.episodes, backend="warp", worlds=n, device=a.device)
                wall = summary["wall_seconds"]
                physics = summary["physics_seconds"]
                rows.append((a.episodes / wall, physics / wall, spent["render"] / wall, spent["write"] / wall,
                             1 - (physics + spent["render"] + spent["write"]) / wall))
            med = [statistics.median(c) for c in zip(*rows, strict=True)]
            print(f"| {n} | {med[0]:.1f} | {med[1]:.0%} | {med[2]:.0%} | {med[3]:.0%} | {med[4]:.0%} |")


def compare(a: argparse.Namespace) -> None:
    from pushgrasp.dataset import schema as S
    from pushgrasp.dataset.reader import load_task
    from pushgrasp.evaluate.stats import wilson

    with tempfile.TemporaryDirectory() as tmp:
        c, _ = _collect(Path(tmp) / "c", a.episodes, workers=1)
        w, _ = _collect(Path(tmp) / "w", a.episodes, backend="warp", worlds=a.worlds[0], device=a.device)
        x, y = (load_task([Path(tmp) / d], "grasp", "train") for d in ("c", "w"))
    common = np.intersect1d(x[S.EPISODE_INDEX], y[S.EPISODE_INDEX])
    x, y = ({k: v[np.isin(d[S.EPISODE_INDEX], common)] for k, v in d.items()} for d in (x, y))
    n = len(common)
    agree = int((x[S.SUCCESS] == y[S.SUCCESS]).sum())
    lo, hi = wilson(agree, n)
    print(f"{a.episodes} grasp episodes, {n} written by both (C MuJoCo: {c['written']}, warp: {w['written']})")
    print(f"labels agree on {agree} of {n}: {agree / n:.1%} [{lo:.1%}, {hi:.1%}]")
    for name, d in (("C MuJoCo", x), ("warp", y)):
        k = int(d[S.SUCCESS].sum())
        lo, hi = wilson(k, n)
        print(f"  success {name}: {k / n:.1%} [{lo:.1%}, {hi:.1%}]")
    same_grasp = int((np.abs(x[S.GRASP_XY] - y[S.GRASP_XY]).max(axis=1) == 0).sum())
    print(f"  the same grasp point in {same_grasp} of {n}; physics steps per episode: C {c['physics_steps_per_episode']:.0f}, "
          f"warp {w['physics_steps_per_episode']:.0f}")
    flips = {}
    for i in np.flatnonzero(x[S.SUCCESS] != y[S.SUCCESS]):
        pair = (S.GRASP_REASONS[x[S.GRASP_REASON][i]], S.GRASP_REASONS[y[S.GRASP_REASON][i]])
        flips[pair] = flips.get(pair, 0) + 1
    for (p, q), k in sorted(flips.items(), key=lambda kv: -kv[1]):
        print(f"    C {p:18s} warp {q:18s} {k}")


def main() -> None:
    from pushgrasp import headless

    headless()
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--worlds", type=int, nargs="+", default=[1, 8, 64, 512, 4096, 8192])
    p.add_argument("--episodes", type=int, default=1024)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--device", default=None, help="Warp device: cpu, cuda:0 (default: Warp's)")
    p.add_argument("--compare", action="store_true", help="labels against C MuJoCo on the same episodes")
    a = p.parse_args()
    compare(a) if a.compare else throughput(a)


if __name__ == "__main__":
    main()
