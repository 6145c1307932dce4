"""Collection on the local and Ray backends, and train-mtl on 1 and 2 torchrun processes,
side by side, alternating, with nothing else running:

    $ .venv/bin/python benchmarks/scale_out.py [--episodes 2000] [--repeats 3] [--iters 60]

Collection: `collect --task grasp` of the same episodes into a fresh folder each time, with
--backend local (1 and 2 workers) and --backend ray (1 and 2 workers, a local instance the
command starts and stops); the figures are episodes over the command's whole wall time, and
the seconds of that wall time in which no worker runs an episode (wall less the summary's
worker seconds over the workers): start-up (the interpreter, imports, Ray), the workers'
preparation, shipping shards, the tail where one worker waits for the other. Training: the `small` net on grasps only (batch 128) for --iters iterations
with 1 process of 2 threads and with 2 processes of 1 thread (gloo); images/s is iterations x
128 over the run's training seconds (metrics.json). Prints medians over --repeats.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIN = Path(sys.executable).parent
ENV = os.environ | {"MUJOCO_GL": "egl"}


def collect(out: Path, episodes: int, backend: str, workers: int) -> tuple[float, float]:
    """(episodes/s over the command's wall time, seconds of it outside the episodes)."""
    shutil.rmtree(out, ignore_errors=True)
    t = time.perf_counter()
    subprocess.run([BIN / "collect", "--task", "grasp", "--n", str(episodes), "--out", str(out), "--backend", backend,
                    "--workers", str(workers)], check=True, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    summary = json.loads((out / "summary-grasp-train.json").read_text())
    return episodes / wall, wall - summary["worker_seconds"] / workers


def train(data: Path, out: Path, procs: int, iters: int) -> float:
    """Training images/s of ``procs`` torchrun processes sharing 2 cores."""
    shutil.rmtree(out, ignore_errors=True)
    args = ["--data", str(data), "--n-grasp", "1200", "--iters", str(iters), "--batch", "128", "--eval-every",
            str(10 * iters), "--threads", str(2 // procs), "--device", "cpu", "--out", str(out)]
    cmd = [BIN / "torchrun", "--standalone", "--nproc-per-node", str(procs), "-m", "pushgrasp.learn.train", *args]
    subprocess.run(cmd, check=True, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return iters * 128 / json.loads((out / "metrics.json").read_text())["seconds"]


def collection(tmp: Path, episodes: int, repeats: int) -> None:
    setups = [("local", 1), ("ray", 1), ("local", 2), ("ray", 2)]
    rates: dict = {s: [] for s in setups}
    for _ in range(repeats):
        for s in setups:
            rates[s].append(collect(tmp / "c", episodes, *s))
            print(f"collect {s[0]:5s} x{s[1]}: {rates[s][-1][0]:6.1f} episodes/s, "
                  f"{rates[s][-1][1]:5.1f} s outside episodes", file=sys.stderr)
    print(f"grasp collection, {episodes} episodes, medians of {repeats}:")
    base = statistics.median(r[0] for r in rates[("local", 1)])
    for s in setups:
        whole, outside = (statistics.median(r[k] for r in rates[s]) for k in (0, 1))
        print(f"| {s[0]} | {s[1]} | {whole:.1f} | {outside:.1f} | {whole / base:.2f} |", flush=True)


def training(tmp: Path, iters: int, repeats: int) -> None:
    collect(tmp / "data", 1500, "local", 2)
    images: dict = {1: [], 2: []}
    for _ in range(repeats):
        for procs in images:
            images[procs].append(train(tmp / "data", tmp / "t", procs, iters))
            print(f"train-mtl x{procs}: {images[procs][-1]:.0f} images/s", file=sys.stderr)
    print(f"train-mtl, small net, grasps, batch 128, {iters} iterations, medians of {repeats}:")
    for procs in images:
        print(f"| {procs} | {statistics.median(images[procs]):.0f} | "
              f"{statistics.median(images[procs]) / statistics.median(images[1]):.2f} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=2000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--iters", type=int, default=60)
    p.add_argument("--part", choices=("collect", "train", "both"), default="both")
    a = p.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="scale-out-"))
    if a.part != "train":
        collection(tmp, a.episodes, a.repeats)
    if a.part != "collect":
        training(tmp, a.iters, a.repeats)
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
