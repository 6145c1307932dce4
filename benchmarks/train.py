"""Training throughput of the multitask ConvNet against this machine's matrix-multiply peak.

    $ .venv/bin/python benchmarks/train.py                      # both presets, CPU
    $ .venv/bin/python benchmarks/train.py --arch paper --device cuda --iters 50   # bf16 there
    $ .venv/bin/python benchmarks/train.py --arch paper --device cuda --compile

For each preset: images/s and iterations/s of train-mtl's own step (``train_step``: a batch
of 128 per task gathered from data resident on the device, 128 grasp patches, 2 x 128 push
images and 128 poke images through the shared tower under the run's precision, one backward,
one RMSProp step, the loss read back), the FLOPs of that step counted by torch's
FlopCounterMode, and the achieved FLOP/s as a fraction of the matmul peak in the same
precision, measured here in the same run (the median of square matmuls of the largest size
tried). On a GPU the weights are channels-last, as train-mtl makes them.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from pushgrasp.learn import distributed
from pushgrasp.learn.distributed import Ranks
from pushgrasp.learn.model import MultiTaskNet
from pushgrasp.learn.train import (
    PRECISIONS,
    TrainConfig,
    autocast,
    for_device,
    optimiser,
    resolved_precision,
    train_step,
)


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def matmul_peak(device: torch.device, repeats: int, dtype: torch.dtype) -> tuple[float, str]:
    """(FLOP/s, how): the best median over sizes n of an n x n by n x n product in ``dtype``.

    On a CPU the product is timed twice, as ``torch.mm`` (the BLAS library torch was built with)
    and as a 1x1 convolution (oneDNN, which runs the network's convolutions): the two libraries
    can pick different vector kernels for one CPU (MKL's sgemm ran at about half of oneDNN's
    rate on an AMD EPYC with AVX-512), and a peak below what the step itself reaches says
    nothing. A GPU's is ``torch.mm``'s."""
    def product(kind: str, n: int):
        if kind == "mm":
            a, b = torch.randn(n, n, device=device, dtype=dtype), torch.randn(n, n, device=device, dtype=dtype)
            return lambda: torch.mm(a, b)
        x = torch.randn(1, n, n, 1, device=device, dtype=dtype)  # n channels in, n positions
        w = torch.randn(n, n, 1, 1, device=device, dtype=dtype)  # n channels out: 2 n^3 FLOPs
        return lambda: torch.nn.functional.conv2d(x, w)

    best, how = 0.0, ""
    kinds = ("mm", "1x1 convolution") if device.type == "cpu" else ("mm",)
    for kind, n in itertools.product(kinds, (1024, 2048, 4096) if device.type == "cpu" else (4096, 8192)):
        run = product(kind, n)
        run()
        times = []
        for _ in range(repeats):
            _sync(device)
            t = time.perf_counter()
            run()
            _sync(device)
            times.append(time.perf_counter() - t)
        rate = 2 * n**3 / statistics.median(times)
        if rate > best:
            best, how = rate, f"{n}x{n} by {kind}"
    return best, how


POOL = 4096  # examples per task resident on the device, drawn from as train-mtl draws from its data


def make_step(arch: str, device: torch.device, batch: int, precision: str, compile_: bool):
    """A closure running one iteration exactly as train-mtl does (its ``train_step``: a batch of
    every task gathered on the device from data resident there, the joint loss under the run's
    precision, one backward, one RMSProp step, the loss read back), on random data; and its
    image count."""
    cfg = TrainConfig(data=("random",), out="unused", n_grasp=1, n_push=1, n_poke=1, arch=arch, batch=batch,
                      precision=precision, compile=compile_)
    net = for_device(MultiTaskNet(arch, head_norm=cfg.head_norm), device)
    opt, sched = optimiser(cfg, net)
    loss_of = distributed.loss_module(net, device, Ranks())
    if compile_:
        loss_of = torch.compile(loss_of)
    g = torch.Generator(device="cpu").manual_seed(0)

    def images() -> torch.Tensor:
        return torch.randint(0, 256, (POOL, 64, 64, 3), generator=g, dtype=torch.uint8).to(device)

    dev = {"grasp": {"images": images(), "angle": torch.randint(0, 18, (POOL,), generator=g).to(device),
                     "success": torch.randint(0, 2, (POOL,), generator=g).float().to(device)},
           "push": {"begin": images(), "end": images(), "target": torch.randn(POOL, 5, generator=g).to(device)},
           "poke": {"images": images(), "target": torch.randn(POOL, 2, generator=g).to(device)}}
    stats = {t: (torch.zeros(k, device=device), torch.ones(k, device=device)) for t, k in (("push", 5), ("poke", 2))}
    rng = np.random.default_rng(0)
    resolved = resolved_precision(precision, device)
    counter = itertools.count(1)

    def step() -> None:
        train_step(cfg, loss_of, opt, sched, dev, stats, rng, Ranks(), next(counter), autocast(device, resolved))

    return step, 4 * batch


def bench(arch: str, device: torch.device, iters: int, batch: int, peak: float, precision: str,
          compile_: bool) -> dict:
    step, n_images = make_step(arch, device, batch, precision, compile_)
    step()  # warm-up (allocator, kernel choice, compilation)
    with FlopCounterMode(display=False) as counter:
        step()
    flops = counter.get_total_flops()
    times = []
    for _ in range(iters):
        _sync(device)
        t = time.perf_counter()
        step()
        _sync(device)
        times.append(time.perf_counter() - t)
    sec = statistics.median(times)
    return {"arch": arch, "iter_s": sec, "it_per_s": 1 / sec, "images_per_s": n_images / sec,
            "gflop_per_image": flops / n_images / 1e9, "tflop_per_s": flops / sec / 1e12,
            "peak_fraction": flops / sec / peak}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--arch", nargs="+", default=["small", "paper"])
    p.add_argument("--device", default="cpu")
    p.add_argument("--iters", type=int, default=0, help="timed iterations (default: 20 small, 3 paper on CPU)")
    p.add_argument("--batch", type=int, default=128)
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--precision", default="auto", choices=PRECISIONS,
                   help="as train-mtl's (auto: bf16 on a GPU that has it, fp32 on a CPU)")
    p.add_argument("--compile", action="store_true", help="torch.compile the joint loss, as train-mtl --compile")
    a = p.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    device = torch.device(a.device)
    torch.backends.cudnn.benchmark = True
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else f"CPU, {torch.get_num_threads()} threads"
    precision = resolved_precision(a.precision, device)
    dtype = torch.bfloat16 if precision == "bf16" else torch.float32
    peak, how = matmul_peak(device, 5 if device.type == "cpu" else 20, dtype)
    print(f"device: {name}; torch {torch.__version__}; precision {precision}{', compiled' if a.compile else ''}")
    print(f"{precision} matmul peak: {peak / 1e12:.3f} TFLOP/s (median of {how})")
    print("| preset | s/iteration | iterations/s | images/s | GFLOP/image (fwd+bwd) | achieved TFLOP/s | of matmul peak |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for arch in a.arch:
        iters = a.iters or (20 if arch == "small" or device.type == "cuda" else 3)
        r = bench(arch, device, iters, a.batch, peak, precision, a.compile)
        print(f"| {arch} | {r['iter_s']:.3f} | {r['it_per_s']:.2f} | {r['images_per_s']:.0f} | "
              f"{r['gflop_per_image']:.3f} | {r['tflop_per_s']:.3f} | {r['peak_fraction']:.2f} |")


if __name__ == "__main__":
    main()
