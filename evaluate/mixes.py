"""Closed-loop grasping of a `reproduce` sweep's models: does the data mix that wins on the
test split's labels also grasp more in the simulator?

    $ python -m pushgrasp.evaluate.mixes --sweep runs/quick --total 5000 --episodes 200 [--objects fresh --split train]

For every fold, the task-specific grasp model and the 50% grasp + 50% push model of Fig. 5
at ``--total`` (and, with ``--fig7``, every Fig. 7 grasp mix), each the checkpoint its
validation AUC chose, grasp on the same seeded episodes. It prints, per model and pooled
over folds, the success rate with its Wilson interval, and each mix's lead over the
task-specific model: per fold with McNemar's p, and pooled with a 95% interval that
resamples objects (their episodes together). Results go to SWEEP/closed-loop-OBJECTS.json.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from pushgrasp import headless


def models(sweep: Path, total: int, fig7: bool) -> dict[str, dict[int, Path]]:
    """condition -> fold -> the grasp checkpoint its validation AUC chose, from runs.csv."""
    out: dict[str, dict[int, Path]] = {}
    with open(sweep / "runs.csv") as f:
        for r in csv.DictReader(f):
            if r["task"] != "grasp" or int(r["total"]) != total or r["figure"] not in (("fig5", "fig7") if fig7
                                                                                        else ("fig5",)):
                continue
            ckpt = sweep / "runs" / r["run"] / "model-grasp.safetensors"
            if not ckpt.is_file():
                ckpt = sweep / "runs" / r["run"] / "model.safetensors"
            condition = "task-specific" if r["condition"] == "100% grasp" else r["condition"]
            out.setdefault(condition, {})[int(r["fold"])] = ckpt
    return out


def main(argv: list[str] | None = None) -> int:
    headless()  # before mujoco loads
    from pushgrasp.evaluate.cli import EvalConfig, difference_by_object, mcnemar, wilson
    from pushgrasp.evaluate.cli import run as evaluate

    p = argparse.ArgumentParser(prog="python -m pushgrasp.evaluate.mixes", description=__doc__.split("\n\n")[0])
    p.add_argument("--sweep", required=True, help="a reproduce --out folder")
    p.add_argument("--total", type=int, default=5000)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--objects", default=None, help="object set (default: the shipped one)")
    p.add_argument("--split", default="test")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fig7", action="store_true", help="also Fig. 7's grasp mixes (when --total is its total)")
    a = p.parse_args(argv)
    sweep = Path(a.sweep)
    if not (sweep / "runs.csv").is_file():
        print(f"evaluate.mixes: error: {sweep / 'runs.csv'} does not exist; 'reproduce FIGURE --data DIR --out "
              f"{sweep} --summarise' writes it from the finished runs", file=sys.stderr)
        return 2
    found = models(sweep, a.total, a.fig7)
    if "task-specific" not in found or len(found) < 2:
        print(f"evaluate.mixes: error: {sweep / 'runs.csv'} has no finished task-specific and multitask grasp "
              f"runs at total {a.total}", file=sys.stderr)
        return 2
    name = Path(a.objects).name if a.objects else "shipped"
    outcomes: dict[str, dict[int, list]] = {}
    for condition, folds in found.items():
        for fold, ckpt in sorted(folds.items()):
            cfg = EvalConfig(checkpoint=str(ckpt), task="grasp", episodes=a.episodes, objects=a.objects,
                             split=a.split, seed=a.seed, baselines=(), rollout_images=0,
                             out=str(ckpt.parent / f"eval-{name}-{a.split}"))
            evaluate(cfg)
            with open(Path(cfg.out) / "episodes.csv") as f:
                rows = sorted((r for r in csv.DictReader(f) if r["policy"] == "model"), key=lambda r: int(r["episode"]))
            outcomes.setdefault(condition, {})[fold] = [(int(r["success"]), r["object_id"]) for r in rows]
    report = {"sweep": str(sweep), "total": a.total, "episodes": a.episodes, "objects": name, "split": a.split,
              "seed": a.seed, "conditions": {}}
    base = outcomes["task-specific"]
    print("| condition | folds | success per fold | pooled success [95% Wilson] | lead over task-specific, "
          "pooled [95% over objects] | McNemar p per fold |")
    print("| --- | --- | --- | --- | --- | --- |")
    for condition, folds in outcomes.items():
        wins = [s for fold in folds.values() for s, _ in fold]
        entry = {"per_fold": {f: sum(s for s, _ in v) / len(v) for f, v in folds.items()},
                 "success_rate": sum(wins) / len(wins), "trials": len(wins), "ci95": wilson(sum(wins), len(wins))}
        lead, ps = "", ""
        common = sorted(set(folds) & set(base))
        if condition != "task-specific" and common:
            model = [s for f in common for s, _ in folds[f]]
            other = [s for f in common for s, _ in base[f]]
            objects = [o for f in common for _, o in base[f]]
            entry["lead"] = difference_by_object(model, other, objects)
            entry["mcnemar_per_fold"] = {f: mcnemar([s for s, _ in folds[f]], [s for s, _ in base[f]])["p_value"]
                                         for f in common}
            lo, hi = entry["lead"]["ci95_by_object"]
            lead = f"{100 * entry['lead']['difference']:+.1f} pts [{100 * lo:+.1f}, {100 * hi:+.1f}]"
            ps = ", ".join(f"{v:.2f}" for v in entry["mcnemar_per_fold"].values())
        report["conditions"][condition] = entry
        per = ", ".join(f"{100 * v:.1f}%" for v in entry["per_fold"].values())
        lo, hi = entry["ci95"]
        print(f"| {condition} | {len(folds)} | {per} | {100 * entry['success_rate']:.1f}% [{100 * lo:.1f}, "
              f"{100 * hi:.1f}] | {lead} | {ps} |")
    (sweep / f"closed-loop-{name}-{a.split}.json").write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
