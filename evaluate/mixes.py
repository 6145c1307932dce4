"""Closed-loop grasping of a `reproduce` sweep's models: does the data mix that wins on the
test split's labels also grasp more in the simulator?

    $ python -m pushgrasp.evaluate.mixes --sweep runs/quick --total 5000 --episodes 200 [--objects fresh --split train]

For every fold, the task-specific grasp model and the 50% grasp + 50% push model of Fig. 5
at ``--total`` (and, with ``--fig7``, every Fig. 7 grasp mix), each the checkpoint its
validation AUC chose, grasp on the same seeded episodes. It prints, per model and pooled
over folds, the success rate with its Wilson interval, and each mix's lead over the
task-specific model: per fold with McNemar's p, and pooled with a 95% interval that
resamples objects (their episodes together). ``--also OTHER`` adds another sweep's
task-specific models, compared the same way. Results go to
SWEEP/closed-loop-TOTAL-OBJECTS-SPLIT.json.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import sys
from pathlib import Path

from pushgrasp import headless
from pushgrasp.config import build, parser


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


@dataclasses.dataclass(frozen=True)
class MixesConfig:
    sweep: str
    """A reproduce --out folder (its runs.csv: 'reproduce ... --summarise' writes it)."""
    total: int = 5000
    """The total whose grasp models are compared."""
    episodes: int = 200
    """Episodes per model; every model meets the same ones."""
    objects: str | None = None
    """Object set folder (default: the shipped one)."""
    split: str = "test"
    """Which objects: test, train or all."""
    seed: int = 0
    """Seed of the evaluation episodes."""
    fig7: bool = False
    """Also Fig. 7's grasp mixes (when --total is its total)."""
    also: tuple[str, ...] = ()
    """Other sweep folders whose task-specific models at --total grasp the same episodes and are
    compared with this sweep's the same way (e.g. the other class regime on the same data)."""

    def __post_init__(self):
        for sweep in (self.sweep, *self.also):
            if not (Path(sweep) / "runs.csv").is_file():
                raise ValueError(f"{Path(sweep) / 'runs.csv'} does not exist; 'reproduce FIGURE --data DIR --out "
                                 f"{sweep} --summarise' writes it from the finished runs")
        if self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {self.episodes}")


def _outcomes(cfg: MixesConfig, found: dict) -> dict[str, dict[int, list]]:
    """condition -> fold -> [(success, object id)] per episode, in episode order."""
    from pushgrasp.evaluate.cli import EvalConfig, grasp_outcomes
    from pushgrasp.evaluate.cli import run as evaluate

    name = Path(cfg.objects).name if cfg.objects else "shipped"
    outcomes: dict[str, dict[int, list]] = {}
    for condition, folds in found.items():
        for fold, ckpt in sorted(folds.items()):
            ecfg = EvalConfig(checkpoint=str(ckpt), task="grasp", episodes=cfg.episodes, objects=cfg.objects,
                              split=cfg.split, seed=cfg.seed, baselines=(), rollout_images=0,
                              out=str(ckpt.parent / f"eval-{name}-{cfg.split}"))
            evaluate(ecfg)
            episodes = grasp_outcomes(ecfg.out, "model")
            outcomes.setdefault(condition, {})[fold] = [episodes[i] for i in sorted(episodes)]
    return outcomes


def _entry(folds: dict, base: dict, condition: str) -> dict:
    from pushgrasp.evaluate.stats import difference_by_object, mcnemar, wilson

    wins = [s for fold in folds.values() for s, _ in fold]
    entry = {"per_fold": {f: sum(s for s, _ in v) / len(v) for f, v in folds.items()},
             "success_rate": sum(wins) / len(wins), "trials": len(wins), "ci95": wilson(sum(wins), len(wins))}
    common = sorted(set(folds) & set(base))
    if condition != "task-specific" and common:
        model = [s for f in common for s, _ in folds[f]]
        other = [s for f in common for s, _ in base[f]]
        objects = [o for f in common for _, o in base[f]]
        entry["lead"] = difference_by_object(model, other, objects)
        entry["mcnemar_per_fold"] = {f: mcnemar([s for s, _ in folds[f]], [s for s, _ in base[f]])["p_value"]
                                     for f in common}
    return entry


def _row(condition: str, entry: dict) -> str:
    lead = ps = ""
    if "lead" in entry:
        lo, hi = entry["lead"]["ci95_by_object"]
        lead = f"{100 * entry['lead']['difference']:+.1f} pts [{100 * lo:+.1f}, {100 * hi:+.1f}]"
        ps = ", ".join(f"{v:.2f}" for v in entry["mcnemar_per_fold"].values())
    per = ", ".join(f"{100 * v:.1f}%" for v in entry["per_fold"].values())
    lo, hi = entry["ci95"]
    return (f"| {condition} | {len(entry['per_fold'])} | {per} | {100 * entry['success_rate']:.1f}% [{100 * lo:.1f}, "
            f"{100 * hi:.1f}] | {lead} | {ps} |")


def run(cfg: MixesConfig) -> dict:
    """Evaluate every fold's models; writes SWEEP/closed-loop-TOTAL-OBJECTS-SPLIT.json, returns the report."""
    sweep = Path(cfg.sweep)
    found = models(sweep, cfg.total, cfg.fig7)
    for other in map(Path, cfg.also):
        theirs = models(other, cfg.total, False).get("task-specific")
        if not theirs:
            raise ValueError(f"{other / 'runs.csv'} has no finished task-specific grasp runs at total {cfg.total}")
        found[f"task-specific, {other.name}"] = theirs
    if "task-specific" not in found or len(found) < 2:
        raise ValueError(f"{sweep / 'runs.csv'} has no finished task-specific and multitask grasp runs at "
                         f"total {cfg.total}")
    outcomes = _outcomes(cfg, found)
    name = Path(cfg.objects).name if cfg.objects else "shipped"
    report = {"sweep": str(sweep), "total": cfg.total, "episodes": cfg.episodes, "objects": name,
              "split": cfg.split, "seed": cfg.seed,
              "conditions": {c: _entry(f, outcomes["task-specific"], c) for c, f in outcomes.items()}}
    (sweep / f"closed-loop-{cfg.total}-{name}-{cfg.split}.json").write_text(json.dumps(report, indent=1))
    return report


def main(argv: list[str] | None = None) -> int:
    headless()  # before mujoco loads
    p = parser(MixesConfig, prog="python -m pushgrasp.evaluate.mixes", description=__doc__.split("\n\n")[0])
    a = p.parse_args(argv)
    try:
        report = run(build(MixesConfig, a))
    except (ValueError, FileNotFoundError) as err:
        print(f"evaluate.mixes: error: {err}", file=sys.stderr)
        return 2
    print("| condition | folds | success per fold | pooled success [95% Wilson] | lead over task-specific, "
          "pooled [95% over objects] | McNemar p per fold |")
    print("| --- | --- | --- | --- | --- | --- |")
    for condition, entry in report["conditions"].items():
        print(_row(condition, entry))
    return 0


if __name__ == "__main__":
    sys.exit(main())
