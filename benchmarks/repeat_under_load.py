"""Do separate train-mtl processes with the same seed give the same weights when the machine is
busy? Runs the repeat test's tiny training (three tasks, 12 iterations, seed 3) RUNS times as
separate commands, with LOAD busy processes beside them (each a loop of --load-kind: a
convolution's forward and backward pass, or a 256 x 256 matrix product, on --load-threads
torch threads), and prints how many runs gave each set of weights and, for the rarer sets,
the tensors that differ from the commonest:

    $ .venv/bin/python benchmarks/repeat_under_load.py DATA --runs 60 --load 4 --threads 2 \\
          [--env MKL_DYNAMIC=FALSE ...] [--trace]

--trace also records, at the first optimiser step, the first parameter (the first conv's
weight) and its gradient before the step, the parameter and RMSProp's two buffers after it, and
the SSE control word (rounding mode, flush-to-zero, denormals-are-zero) before and after, and
prints which of these differ from the commonest run's.

DATA is a folder with a few dozen episodes of each task and split (as the repeat test makes).
docs/results.md, "Runs that repeat", has the figures.
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def busy(stop, threads: int, kind: str) -> None:
    import torch

    torch.set_num_threads(threads)
    if kind == "conv":
        x, w = torch.randn(32, 3, 64, 64), torch.randn(16, 3, 11, 11, requires_grad=True)
        while not stop.is_set():
            torch.nn.functional.conv2d(x, w).square().mean().backward()
    else:
        a = torch.randn(256, 256)
        while not stop.is_set():
            a = torch.tanh(a @ a)


# Run as ``python -c TRACED OUT ARGS...``: train-mtl with its first optimiser step recorded.
TRACED = """
import ctypes, ctypes.util, sys
import torch
from pushgrasp.learn import train

libm = ctypes.CDLL(ctypes.util.find_library("m"))

def control_word():  # glibc's x86-64 fenv_t ends with the MXCSR; its status flags masked off
    env = (ctypes.c_ubyte * 32)()
    libm.fegetenv(env)
    return int.from_bytes(bytes(env[28:32]), "little") & 0xFFC0

out, plain = sys.argv[1], torch.optim.RMSprop.step

def step(self, *args, **kwargs):
    if getattr(self, "_traced", False):
        return plain(self, *args, **kwargs)
    self._traced = True
    p = self.param_groups[0]["params"][0]
    record = {"control_before": torch.tensor(control_word()), "param_before": p.detach().clone(),
              "grad": p.grad.detach().clone()}
    result = plain(self, *args, **kwargs)
    state = self.state[p]
    record.update(control_after=torch.tensor(control_word()), param_after=p.detach().clone(),
                  square_avg=state["square_avg"].clone(), momentum_buffer=state["momentum_buffer"].clone())
    torch.save(record, out)
    return result

torch.optim.RMSprop.step = step
sys.exit(train.main(sys.argv[2:]))
"""


def train(data: str, out: Path, threads: int, env: dict, trace: bool) -> tuple[dict, dict]:
    import torch
    from safetensors.torch import load_file

    command = [sys.executable, "-c", TRACED, str(out) + ".trace"] if trace else \
        [sys.executable, "-m", "pushgrasp.learn.train"]
    subprocess.run([*command, "--data", data, "--out", str(out),
                    "--n-grasp", "24", "--n-push", "20", "--n-poke", "12", "--iters", "12", "--batch", "8",
                    "--eval-every", "4", "--threads", str(threads), "--device", "cpu", "--seed", "3", "--fold", "1"],
                   check=True, env=os.environ | env, capture_output=True)
    return load_file(str(out / "model.safetensors")), torch.load(str(out) + ".trace") if trace else {}


def digest(weights: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(weights):
        h.update(k.encode())
        h.update(weights[k].numpy().tobytes())
    return h.hexdigest()[:12]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data")
    ap.add_argument("--runs", type=int, default=60)
    ap.add_argument("--load", type=int, default=4, help="busy processes beside the runs")
    ap.add_argument("--load-threads", type=int, default=1, help="torch threads of each busy process")
    ap.add_argument("--load-kind", choices=("conv", "matmul"), default="conv")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--env", nargs="*", default=[], help="KEY=VALUE set for the training runs")
    ap.add_argument("--trace", action="store_true", help="record the first optimiser step (above)")
    args = ap.parse_args()
    env = dict(kv.split("=", 1) for kv in args.env)
    stop = multiprocessing.Event()
    loads = [multiprocessing.Process(target=busy, args=(stop, args.load_threads, args.load_kind), daemon=True)
             for _ in range(args.load)]
    for p in loads:
        p.start()
    groups: dict[str, list[int]] = collections.defaultdict(list)
    first: dict[str, tuple[dict, dict]] = {}
    t0 = time.time()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for i in range(args.runs):
                w, trace = train(str(Path(args.data).resolve()), Path(tmp) / f"r{i}", args.threads, env, args.trace)
                key = digest(w)
                groups[key].append(i)
                first.setdefault(key, (w, trace))
                print(f"\rrun {i + 1}/{args.runs}: {len(groups)} distinct so far", end="", file=sys.stderr)
    finally:
        stop.set()
        for p in loads:
            p.join()
    print(file=sys.stderr)
    ranked = sorted(groups, key=lambda k: -len(groups[k]))
    common, common_trace = first[ranked[0]]
    print(f"{args.runs} runs, {args.threads} threads, {args.load} busy {args.load_kind} processes of"
          f" {args.load_threads} threads beside, env {env or 'unchanged'}, {time.time() - t0:.0f} s")
    for key in ranked:
        w, trace = first[key]
        differ = [k for k in common if not (common[k] == w[k]).all()]
        print(f"  weights {key}: {len(groups[key])} runs {groups[key][:8]}{' ...' if len(groups[key]) > 8 else ''}"
              + (f"; differ from the commonest in {len(differ)} of {len(common)} tensors" if differ else ""))
        if differ and trace:
            moved = [k for k in trace if not (trace[k] == common_trace[k]).all()]
            print(f"    at the first step: {', '.join(moved) or 'nothing'} differ"
                  f" (control word {int(common_trace['control_before']):#06x} in the commonest)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
