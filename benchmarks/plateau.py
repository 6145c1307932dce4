"""Does grasp training leave the coin-flip plateau early, on every seed? Prints one row per size.

    $ .venv/bin/python benchmarks/plateau.py --data data --sizes 1000 5000 35000 --seeds 10 \\
          --iters 2000 [--no-head-norm --lr 0.0002] [--warmup 200] [--arch small] [--augment] [--ema 0.99] \\
          [--bn-refresh 20] [--whole]

Each run is ``train-mtl``'s own ``run`` on N training grasps (fold and seed = the run's
index), stopped after the first 10% of an ``--iters`` schedule: warm-up and learning-rate
steps count iterations, so these are exactly the first 10% of the longer run. At that point
it reports the grasp AUC on the validation objects (training-split objects held out) and on
the test split (left the plateau: AUC >= 0.65), and, to see why a run stays, the
share of the grasp head's hidden ReLUs that never fire on 512 test patches. ``--csv FILE``
also writes one row per run (size, seed, each AUC, dead share), so two recipes run on the same
seeds can be compared seed by seed: ``--against FILE`` (another run's ``--csv``) prints, per
size, the mean paired difference this run minus that one over the seeds both ran, with its 95%
t-interval.

``--whole`` asks how far the start is from what the run reaches at all: it trains the whole
``--iters`` schedule, evaluating every 10%, and reports beside the first 10%'s figures the test
AUC at the iteration the validation objects chose, the highest test AUC of any evaluation,
and the first iteration at which it reached 0.65.
That highest is chosen on the test split, so it is a bound on what any iteration of the run
reached, never a model's figure. The dead-unit share is then the last iteration's.
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import numpy as np

LEFT = 0.65  # test AUC that counts as having left the plateau


def dead_share(run_dir: Path, patches: np.ndarray) -> float:
    """Share of the grasp head's hidden ReLU units that are zero on every one of ``patches``."""
    import torch

    from pushgrasp.learn.checkpoint import load
    from pushgrasp.learn.model import to_tensor

    net, _ = load(run_dir)
    net.eval()
    outs = []
    hooks = [m.register_forward_hook(lambda _m, _i, o: outs.append(o.detach()))
             for m in net.grasp_head if isinstance(m, torch.nn.ReLU)]
    with torch.no_grad():
        net.grasp(to_tensor(patches, "cpu"))
    for h in hooks:
        h.remove()
    alive = torch.cat([(o > 0).any(dim=0) for o in outs])
    return float(1 - alive.float().mean())


def figures(run_dir: Path, final: dict, first: int, names: list[str]) -> dict:
    """``names`` of one run folder (``final``: what its ``run`` returned): each logged figure at
    iteration ``first``; ``chosen_grasp_auc`` the test AUC at the iteration train-mtl's validation
    choice picked; ``best_grasp_auc`` the highest test AUC of any evaluation, and with it
    ``first_left``, the first iteration whose test AUC is at least ``LEFT`` (None: none)."""
    with open(run_dir / "metrics.csv", newline="") as f:
        rows = [{k: float(v) if v else None for k, v in r.items()} for r in csv.DictReader(f)]
    start = next(r for r in rows if r["iteration"] == first)
    out = {n: start[n] for n in names if n in start}
    if "chosen_grasp_auc" in names:
        out["chosen_grasp_auc"] = final["selected"]["grasp"]["grasp_auc"]
    if "best_grasp_auc" in names:
        out["best_grasp_auc"] = max(r["grasp_auc"] for r in rows)
        out["first_left"] = next((int(r["iteration"]) for r in rows if r["grasp_auc"] >= LEFT), None)
    return out


def print_paired(rows: list[dict], against: Path, size: int, names: list[str]) -> None:
    """The mean difference this run minus ``against``'s over the seeds both ran at ``size``."""
    from pushgrasp.learn.reproduce import interval

    with open(against, newline="") as f:
        theirs = {int(r["seed"]): r for r in csv.DictReader(f) if int(r["grasps"]) == size}
    ours = {r["seed"]: r for r in rows if r["grasps"] == size}
    seeds = sorted(set(ours) & set(theirs))
    if not seeds:
        print(f"  {size}: no seed in {against} to pair with")
        return
    for n in names:
        d = interval([ours[s][n] - float(theirs[s][n]) for s in seeds])
        lo, hi = d["ci95"]
        span = f"[{lo:+.3f}, {hi:+.3f}]" if lo is not None else "(one seed: no interval)"
        print(f"  {size} grasps, {n} this minus {against.name}: {d['mean']:+.3f} {span} over {len(seeds)} seeds")


def main() -> None:
    from pushgrasp.dataset.reader import cached, load_task
    from pushgrasp.learn.train import TrainConfig, run

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", nargs="+", required=True)
    p.add_argument("--sizes", nargs="+", type=int, default=[1000, 5000, 40000])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--seed-list", type=int, nargs="+", default=None,
                   help="these seeds instead of 0 to SEEDS - 1 (to split one sweep across processes)")
    p.add_argument("--iters", type=int, default=2000, help="the schedule whose first 10%% is run")
    p.add_argument("--arch", default="small")
    p.add_argument("--lr", type=float, default=None, help="default: train-mtl's for the preset")
    p.add_argument("--warmup", type=int, default=None, help="default: train-mtl's for the preset")
    p.add_argument("--optimizer", default=None, help="default: train-mtl's for the preset")
    p.add_argument("--head-norm", action=argparse.BooleanOptionalAction, default=None,
                   help="BatchNorm1d in the heads' hidden layers (default: the preset's recipe)")
    p.add_argument("--ema", type=float, default=None,
                   help="evaluate an average of the weights with this decay (train-mtl --ema)")
    p.add_argument("--bn-refresh", type=int, default=None,
                   help="re-estimate BatchNorm averages over this many training batches before evaluating "
                        "(train-mtl --bn-refresh; default: the preset's recipe)")
    p.add_argument("--augment", action="store_true",
                   help="train on the top-down view's eight exact symmetries (train-mtl --augment)")
    p.add_argument("--val-share", type=float, default=0.1,
                   help="training objects held out; their AUC is the one reported (0: the test split's)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--whole", action="store_true",
                   help="train the whole schedule; also report the chosen and the highest test AUC, and when "
                        "it first reached 0.65")
    p.add_argument("--csv", type=Path, default=None, help="also write one row per run here")
    p.add_argument("--against", type=Path, default=None,
                   help="another run's --csv: print the paired difference, this minus that, per size")
    a = p.parse_args()
    patches = load_task(a.data, "grasp", "test", ["patch"])["patch"][:512]
    first = max(1, a.iters // 10)
    given = (("lr", a.lr), ("warmup", a.warmup), ("optimizer", a.optimizer), ("ema", a.ema),
             ("bn_refresh", a.bn_refresh))
    extra = {k: v for k, v in given if v is not None}
    if a.head_norm is not None:
        extra["head_norm"] = a.head_norm
    if a.augment:
        extra["augment"] = True
    which = "val_grasp_auc" if a.val_share else "grasp_auc"
    print(f"arch {a.arch}, {extra or 'preset defaults'}, {which} at iteration {first} of {a.iters}")
    names = [which, "grasp_auc"] if which != "grasp_auc" else [which]
    if a.whole:
        print(f"whole runs of {a.iters} iterations: also the test AUC at the iteration the validation objects"
              " chose, the highest of any evaluation (chosen on the test split: a bound, not a model's figure),"
              f" and the first iteration at {LEFT}")
        names += ["chosen_grasp_auc", "best_grasp_auc"] if a.val_share else ["best_grasp_auc"]
    print("| grasps | runs | " + " | ".join(f"{n} >= 0.65 | {n} min / median / max" for n in names)
          + " | dead head units, median |")
    print("| --- | --- | " + " | ".join("--- | ---" for _ in names) + " | --- |")
    rows = []
    with cached():  # every run draws from the same arrays: read each shard folder once
        for size in a.sizes:
            for seed in a.seed_list or range(a.seeds):
                with tempfile.TemporaryDirectory() as out:
                    m = run(TrainConfig(data=tuple(a.data), out=out, n_grasp=size, arch=a.arch,
                                        iters=a.iters if a.whole else first, eval_every=first, seed=seed,
                                        fold=seed, threads=a.threads, val_share=a.val_share, **extra))
                    rows.append({"grasps": size, "seed": seed, **figures(Path(out), m, first, names),
                                 "dead": dead_share(Path(out), patches)})
            these = [r for r in rows if r["grasps"] == size]
            cells = []
            for n in names:
                v = np.array([r[n] for r in these])
                cells.append(f"{(v >= LEFT).sum()} | {v.min():.3f} / {np.median(v):.3f} / {v.max():.3f}")
            dead = np.median([r["dead"] for r in these])
            print(f"| {size} | {len(these)} | " + " | ".join(cells) + f" | {dead:.2f} |", flush=True)
            if a.whole:
                print(f"  {size} grasps, first iteration at a test AUC >= {LEFT}, per seed: " + ", ".join(
                    f"{r['seed']}: {r['first_left'] or 'never'}" for r in these))
            if a.against:
                print_paired(rows, a.against, size, names)
            if a.csv:
                with open(a.csv, "w", newline="") as f:
                    w = csv.DictWriter(f, fieldnames=list(rows[0]))
                    w.writeheader()
                    w.writerows(rows)


if __name__ == "__main__":
    main()
