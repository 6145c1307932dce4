"""Where a run's validation figure worsens for one evaluation, and whether re-estimated
BatchNorm averages remove it: a reading of finished run folders (``train-mtl --val-share``);
nothing is trained.

    $ .venv/bin/python benchmarks/dips.py RUN [RUN ...]
    $ .venv/bin/python benchmarks/dips.py --pairs g1s3:g1s3r d1s1:d1s1r
    $ .venv/bin/python benchmarks/dips.py --task push --pairs p0:p0r p1:p1r --plot pairs.png

The figure is the grasp AUC (``--task grasp``, the default) or the normalised push MSE
(``--task push``). A dip is an evaluation whose validation figure is more than ``--drop``
(0.05) worse than the one before it (an AUC lower, an MSE higher). Given runs, it prints each
distinct run's dips and how many runs dip; runs that share their start (the same validation
figures at their first four evaluations: one run trained again, or continued) count once, the
longest standing for them. Given pairs ``A:B``, the same run trained twice (say with running
averages and with ``--bn-refresh 20``), it checks that the losses match at every logged
iteration (so the weights are the same), prints the two side by side with each one's dips, and
counts the evaluations where B's validation and test figures are better; ``--plot`` draws each
pair's two curves.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
from pathlib import Path
from typing import NamedTuple

START = 4  # evaluations that identify a run's start


class Figure(NamedTuple):
    """What is read of a task: the metrics.csv columns, its name, and +1 where higher is better."""
    val: str
    test: str
    test_loss: str
    name: str
    sign: int


FIGURES = {"grasp": Figure("val_grasp_auc", "grasp_auc", "grasp_loss", "AUC", +1),
           "push": Figure("val_push_mse", "push_mse", "push_mse", "MSE", -1)}


def read(run: Path, task: str = "grasp") -> list[dict]:
    """The evaluations of a run that had validation objects: iteration, loss, validation and
    test figure of ``task``, and its test loss, in order."""
    fig = FIGURES[task]
    path = Path(run) / "metrics.csv"
    if not path.is_file():
        raise ValueError(f"{run}: no metrics.csv (not a train-mtl run folder)")
    with path.open() as f:
        rows = [r for r in csv.DictReader(f) if r.get(fig.val)]
    if not rows:
        raise ValueError(f"{run}: no {task} validation figures (train with --val-share and --n-{task})")
    return [{"iteration": int(r["iteration"]), "loss": r["loss"], "val": float(r[fig.val]),
             "test": float(r[fig.test]), "test_loss": float(r[fig.test_loss])} for r in rows]


def dips(evals: list[dict], drop: float, sign: int = +1) -> list[dict]:
    """The evaluations whose validation figure is more than ``drop`` worse than the one before
    (``sign`` +1: higher is better)."""
    falls = [(b, sign * (a["val"] - b["val"])) for a, b in zip(evals, evals[1:], strict=False)]
    return [b | {"fall": fall} for b, fall in falls if fall > drop]


def distinct(runs: dict[str, list[dict]]) -> dict[str, list[dict]]:
    """One run per start: of runs whose first START validation AUCs agree, the longest."""
    kept: dict[tuple, tuple[str, list[dict]]] = {}
    for name, evals in runs.items():
        key = tuple(round(e["val"], 9) for e in evals[:START])
        if key not in kept or len(evals) > len(kept[key][1]):
            kept[key] = (name, evals)
    return dict(kept.values())


def pair(a: list[dict], b: list[dict], sign: int = +1) -> dict:
    """Two trainings of one run, evaluation by evaluation (as far as both went); a gain is B
    better than A (``sign`` +1: higher is better)."""
    both = list(zip(a, b, strict=False))  # one of them may have stopped early
    if any(x["iteration"] != y["iteration"] for x, y in both):
        raise ValueError("the two runs were not evaluated at the same iterations")
    val_gain = [sign * (y["val"] - x["val"]) for x, y in both]
    test_gain = [sign * (y["test"] - x["test"]) for x, y in both]
    return {"same_losses": all(x["loss"] == y["loss"] for x, y in both), "evaluations": len(both),
            "val_better": sum(g > 0 for g in val_gain), "test_better": sum(g > 0 for g in test_gain),
            "val_gain": val_gain, "test_gain": test_gain}


def _run_config(run: Path) -> dict:
    """A run's config.json; empty when it has none that reads."""
    try:
        return json.loads((Path(run) / "config.json").read_text())
    except (OSError, ValueError):
        return {}


def _config(run: Path) -> str:
    if not (c := _run_config(run)):
        return ""
    return (f"{c.get('arch')} {c.get('resolved_precision', '')} {c.get('modality', 'rgb')} "
            f"bn-refresh {c.get('bn_refresh', 0)}")


def _title(run: Path) -> str:
    """A run's folder name and what it trained on (its config.json), for a panel's title."""
    if not (c := _run_config(run)):
        return run.name
    counts = ", ".join(f"{c[f'n_{t}']} {t}" for t in ("grasp", "push", "poke") if c.get(f"n_{t}"))
    return f"{run.name}: {counts}, seed {c.get('seed')}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="*", help="train-mtl run folders")
    p.add_argument("--pairs", nargs="*", default=[], help="A:B, the same run trained twice")
    p.add_argument("--task", choices=sorted(FIGURES), default="grasp",
                   help="the figure read: grasp AUC or normalised push MSE")
    p.add_argument("--drop", type=float, default=0.05, help="how far the validation figure worsens in a dip")
    p.add_argument("--plot", metavar="PNG", help="with --pairs: each pair's validation and test figure per evaluation")
    p.add_argument("--labels", default="first:second", help="with --plot: the two trainings' names, A:B")
    a = p.parse_args(argv)
    fig = FIGURES[a.task]
    if not a.runs and not a.pairs:
        p.error("give run folders, --pairs A:B, or both")
    if a.plot and not a.pairs:
        p.error("--plot draws pairs: give --pairs A:B")
    try:
        runs = {r: read(Path(r), a.task) for r in a.runs}
        pairs = []
        for spec in a.pairs:
            first, sep, second = spec.partition(":")
            if not sep or not first or not second:
                raise ValueError(f"--pairs takes A:B, got {spec!r}")
            x, y = read(Path(first), a.task), read(Path(second), a.task)
            try:
                pairs.append((first, second, x, y, pair(x, y, fig.sign)))
            except ValueError as e:
                raise ValueError(f"--pairs {spec}: {e}") from None
    except ValueError as e:
        print(f"dips: {e}", file=sys.stderr)
        return 2
    if runs:
        kept = distinct(runs)
        n = 0
        for name, evals in kept.items():
            found = dips(evals, a.drop, fig.sign)
            n += bool(found)
            where = ", ".join(f"{d['iteration']} ({-fig.sign * d['fall']:+.3f}, test loss {d['test_loss']:.2f})"
                              for d in found)
            print(f"{name}  [{_config(Path(name))}]  {len(evals)} evaluations  dips: {where or 'none'}")
        print(f"{n} of {len(kept)} distinct runs dip ({len(runs) - len(kept)} sharing a start left out)")
    val_gain, test_gain = [], []
    for first, second, x, y, r in pairs:
        print(f"\n{first} against {second}: losses equal at every logged iteration: {r['same_losses']}")
        down = [{d["iteration"] for d in dips(run, a.drop, fig.sign)} for run in (x, y)]
        for e, f in zip(x, y, strict=False):
            mark = ["DIP" if e["iteration"] in d else "   " for d in down]
            print(f"  {e['iteration']:>6}  validation {fig.name} {e['val']:.3f} {mark[0]} / {f['val']:.3f} {mark[1]}"
                  f"  test {fig.name} {e['test']:.3f} / {f['test']:.3f}")
        val_gain += r["val_gain"]
        test_gain += r["test_gain"]
    if pairs:
        better = "higher" if fig.sign > 0 else "lower"
        print(f"\nthe second of each pair {better} at {sum(g > 0 for g in val_gain)} of {len(val_gain)} evaluations "
              f"on validation (median {fig.sign * statistics.median(val_gain):+.3f}) and {sum(g > 0 for g in test_gain)} "
              f"on test (median {fig.sign * statistics.median(test_gain):+.3f})")
    if a.plot:
        plot(pairs, fig, a.labels.split(":", 1) if ":" in a.labels else ["first", "second"], Path(a.plot))
        print(f"\n-> {a.plot}")
    return 0


def plot(pairs: list, fig: Figure, labels: list[str], path: Path) -> None:
    """One panel per pair: the validation (solid) and test (dashed) figure of both trainings."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(3, len(pairs))
    rows = -(-len(pairs) // cols)
    f, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False, sharey=True)
    for ax in axes.ravel()[len(pairs):]:
        ax.axis("off")
    for ax, (first, _, x, y, _) in zip(axes.ravel(), pairs, strict=False):
        for evals, label, colour in ((x, labels[0], "tab:red"), (y, labels[1], "tab:blue")):
            it = [e["iteration"] for e in evals]
            ax.plot(it, [e["val"] for e in evals], color=colour, marker="o", ms=3, label=f"{label}, validation")
            ax.plot(it, [e["test"] for e in evals], color=colour, ls="--", lw=1, label=f"{label}, test")
        ax.set_title(_title(Path(first)), fontsize=8)
        ax.set_xlabel("iteration")
        ax.set_ylabel(fig.name)
    axes.ravel()[0].legend(fontsize=7)
    f.tight_layout()
    f.savefig(path, dpi=90)
    plt.close(f)


if __name__ == "__main__":
    sys.exit(main())
