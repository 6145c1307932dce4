"""Training throughput of the multitask ConvNet against this machine's matrix-multiply peak.

    $ .venv/bin/python benchmarks/train.py                      # both presets, CPU
    $ .venv/bin/python benchmarks/train.py --arch paper --device cuda --iters 50

For each preset: images/s and iterations/s of the joint step train-mtl takes (its own
``joint_losses`` on a batch of 128 per task: 128 grasp patches, 2 x 128 push images, 128 poke
images through the shared tower, one backward, one RMSProp step), the FLOPs of that step counted by torch's
FlopCounterMode, and the achieved FLOP/s as a fraction of the float32 matmul peak
measured here in the same run (the median of square matmuls of the largest size tried).
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from pushgrasp.learn.model import MultiTaskNet
from pushgrasp.learn.train import joint_losses


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def matmul_peak(device: torch.device, repeats: int) -> tuple[float, int]:
    """(FLOP/s, n): the best median over sizes n of an n x n float32 matmul."""
    best, best_n = 0.0, 0
    for n in (1024, 2048, 4096) if device.type == "cpu" else (4096, 8192):
        a = torch.randn(n, n, device=device)
        b = torch.randn(n, n, device=device)
        torch.mm(a, b)
        times = []
        for _ in range(repeats):
            _sync(device)
            t = time.perf_counter()
            torch.mm(a, b)
            _sync(device)
            times.append(time.perf_counter() - t)
        rate = 2 * n**3 / statistics.median(times)
        if rate > best:
            best, best_n = rate, n
    return best, best_n


def make_step(arch: str, device: torch.device, batch: int):
    """A closure running one joint training iteration as train-mtl does, on random data; and its
    image count. The images start as uint8 on the CPU, as train-mtl's do."""
    net = MultiTaskNet(arch).to(device)
    opt = torch.optim.RMSprop(net.parameters(), lr=0.002, alpha=0.9, momentum=0.9)
    g = torch.Generator(device="cpu").manual_seed(0)

    def images() -> torch.Tensor:
        return torch.randint(0, 256, (batch, 64, 64, 3), generator=g, dtype=torch.uint8)

    b = {"grasp": {"images": images(), "angle": torch.randint(0, 18, (batch,), generator=g),
                   "success": torch.randint(0, 2, (batch,), generator=g).float()},
         "push": {"begin": images(), "end": images(), "target": torch.randn(batch, 5, generator=g)},
         "poke": {"images": images(), "target": torch.randn(batch, 2, generator=g)}}

    def step() -> None:
        loss = sum(joint_losses(net, b, device).values())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return step, 4 * batch


def bench(arch: str, device: torch.device, iters: int, batch: int, peak: float) -> dict:
    step, n_images = make_step(arch, device, batch)
    with FlopCounterMode(display=False) as counter:
        step()
    flops = counter.get_total_flops()
    step()  # warm-up (allocator, kernel choice)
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
    a = p.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    device = torch.device(a.device)
    torch.backends.cudnn.benchmark = True
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else f"CPU, {torch.get_num_threads()} threads"
    peak, n = matmul_peak(device, repeats=5 if device.type == "cpu" else 20)
    print(f"device: {name}; torch {torch.__version__}")
    print(f"float32 matmul peak: {peak / 1e12:.3f} TFLOP/s (median of {n}x{n} matmuls)")
    print("| preset | s/iteration | iterations/s | images/s | GFLOP/image (fwd+bwd) | achieved TFLOP/s | of matmul peak |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for arch in a.arch:
        iters = a.iters or (20 if arch == "small" or device.type == "cuda" else 3)
        r = bench(arch, device, iters, a.batch, peak)
        print(f"| {arch} | {r['iter_s']:.3f} | {r['it_per_s']:.2f} | {r['images_per_s']:.0f} | "
              f"{r['gflop_per_image']:.3f} | {r['tflop_per_s']:.3f} | {r['peak_fraction']:.2f} |")


if __name__ == "__main__":
    main()
