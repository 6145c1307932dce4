"""How well a `reproduce` sweep's validation objects choose each run's iteration: per run, the
test figure at the iteration they chose, at the last iteration, and at the test split's own best
evaluation (chosen on the test split: a bound no model of record may use), and how the
validation figure and the test figure rank the run's evaluations alike (Spearman's rho).

    $ .venv/bin/python benchmarks/selection.py fig7again fig7long
    $ .venv/bin/python benchmarks/selection.py --task push push5k

Reads each sweep's runs.csv and every run's metrics.csv; trains nothing. Grasp runs are read
on the error at 0.5 (the headline with the classes as collected) with the validation AUC that
chose them, push runs on the normalised MSE with the validation MSE. For each sweep it prints
one row per run, then the medians and the mean of what choosing on validation costs on the
test split against the last iteration and against the bound.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
from pathlib import Path

FIGURES = {"grasp": ("grasp_error", "val_grasp_auc", -1), "push": ("push_mse", "val_push_mse", 1)}
"""task -> (test figure, validation figure, +1 where a larger validation figure is worse, -1 where better).
rho > 0: the validation figure ranks a run's evaluations as the test figure does."""


def spearman(a: list[float], b: list[float]) -> float | None:
    """Spearman's rank correlation (ties at their mean rank); None when either list is constant."""
    if len(set(a)) < 2 or len(set(b)) < 2:
        return None
    from scipy.stats import spearmanr

    return float(spearmanr(a, b).statistic)


def read_run(sweep: Path, row: dict, task: str) -> dict:
    """One run's figures: chosen (runs.csv's selected_iteration), last and test-best."""
    test, val, sign = FIGURES[task]
    evals = [r for r in csv.DictReader((sweep / "runs" / row["run"] / "metrics.csv").open())
             if r.get(test) not in (None, "") and r.get(val) not in (None, "")]
    if not evals:
        raise ValueError(f"{sweep}: run {row['run']} has no evaluation with {test} and {val}")
    by_it = {int(r["iteration"]): r for r in evals}
    chosen = int(row["selected_iteration"])
    if chosen not in by_it:
        raise ValueError(f"{sweep}: run {row['run']} chose iteration {chosen}, which its metrics.csv lacks")
    tests = [float(r[test]) for r in evals]
    vals = [sign * float(r[val]) for r in evals]  # turned so that larger is worse, as the test figure is
    return {"total": int(row["total"]), "condition": row["condition"], "fold": int(row["fold"]), "evaluations": len(evals),
            "chosen_iteration": chosen, "last_iteration": int(evals[-1]["iteration"]),
            "chosen": float(by_it[chosen][test]), "last": tests[-1], "best": min(tests),
            "best_iteration": int(evals[tests.index(min(tests))]["iteration"]), "rho": spearman(vals, tests)}


def read_sweep(sweep: Path, task: str) -> list[dict]:
    path = sweep / "runs.csv"
    if not path.is_file():
        raise FileNotFoundError(f"no runs.csv in {sweep}: run reproduce --summarise on it first")
    seen, runs = set(), []
    for row in csv.DictReader(path.open()):
        if row["task"] == task and row["run"] not in seen:  # a run two points share is read once
            seen.add(row["run"])
            runs.append(read_run(sweep, row, task))
    return runs


def report(sweep: Path, runs: list[dict], task: str) -> list[str]:
    test = FIGURES[task][0]
    lines = [f"## {sweep} ({task}: test {test}; validation {FIGURES[task][1]} chooses)", "",
             "| total | condition | fold | evaluations | chosen (iteration) | last | test-best (iteration, a bound) | rho |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in runs:
        rho = "" if r["rho"] is None else f"{r['rho']:+.2f}"
        lines.append(f"| {r['total']} | {r['condition']} | {r['fold']} | {r['evaluations']} | {r['chosen']:.3f} ({r['chosen_iteration']}) "
                     f"| {r['last']:.3f} | {r['best']:.3f} ({r['best_iteration']}) | {rho} |")
    rhos = [r["rho"] for r in runs if r["rho"] is not None]
    lines += ["", f"{len(runs)} runs: chosen minus last, mean {statistics.fmean(r['chosen'] - r['last'] for r in runs):+.3f}; "
              f"chosen minus test-best, mean {statistics.fmean(r['chosen'] - r['best'] for r in runs):+.3f}; "
              f"chose the last evaluation in {sum(r['chosen_iteration'] == r['last_iteration'] for r in runs)}; "
              + (f"rho median {statistics.median(rhos):+.2f} (min {min(rhos):+.2f}, max {max(rhos):+.2f})" if rhos
                 else "rho undefined"), ""]
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sweeps", nargs="+", type=Path, help="reproduce --out folders")
    p.add_argument("--task", choices=sorted(FIGURES), default="grasp", help="the evaluated task to read")
    a = p.parse_args(argv)
    try:
        for sweep in a.sweeps:
            runs = read_sweep(sweep, a.task)
            if not runs:
                print(f"{sweep}: no run evaluated on {a.task}")
                continue
            print("\n".join(report(sweep, runs, a.task)))
    except (ValueError, FileNotFoundError) as err:
        print(f"selection.py: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
