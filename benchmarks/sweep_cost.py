"""What a `reproduce` sweep costs on N parallel slots (GPUs or CPU slots), from its plan:

    $ .venv/bin/python benchmarks/sweep_cost.py --data data --preset paper --folds 5 --images-per-s 73

Each run is indivisible (one slot trains it); runs are handed out longest first, each to the
slot that frees first, as `reproduce --backend ray` hands them to Ray (which starts them in
submission order as slots free; the sweep submits smallest totals first, so this is the
better order, a lower bound on what the sweep takes). The images of a run are
`iterations x batch x tasks trained`, the figure `reproduce --plan` reports; hours are images
over --images-per-s, the measured speed of one slot (docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import heapq


def makespan(images: list[int], slots: int) -> int:
    """Images the busiest slot trains when runs go longest first to the first free slot."""
    free = [0] * slots
    for n in sorted(images, reverse=True):
        heapq.heappush(free, heapq.heappop(free) + n)
    return max(free)


def main() -> None:
    from pushgrasp.learn import reproduce as R

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", nargs="+", required=True)
    p.add_argument("--preset", default="paper")
    p.add_argument("--folds", type=int, default=None)
    p.add_argument("--images-per-s", type=float, required=True, help="one slot's measured training speed")
    p.add_argument("--slots", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32, 64])
    a = p.parse_args()
    sweep = R.Sweep(figures=R.FIGURES, data=tuple(a.data), out="-", preset=a.preset, folds=a.folds)
    runs = {key: cfg for _, _, key, cfg in R.plan(sweep)}
    images = [R.images(cfg) for cfg in runs.values()]
    print(f"{a.preset}, {sweep.n_folds} folds: {len(runs)} runs, {sum(c.iters for c in runs.values()):,} iterations, "
          f"{sum(images) / 1e6:.1f} M images; the longest run {max(images) / 1e6:.2f} M images")
    print("| slots | hours | days | efficiency |")
    print("| --- | --- | --- | --- |")
    for n in a.slots:
        busiest = makespan(images, n)
        hours = busiest / a.images_per_s / 3600
        print(f"| {n} | {hours:,.1f} | {hours / 24:,.2f} | {sum(images) / (n * busiest):.0%} |")


if __name__ == "__main__":
    main()
