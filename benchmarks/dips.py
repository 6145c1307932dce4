"""Where a grasp run's validation AUC falls for one evaluation, and whether re-estimated
BatchNorm averages remove it: a reading of finished run folders (``train-mtl --val-share``);
nothing is trained.

    $ .venv/bin/python benchmarks/dips.py RUN [RUN ...]
    $ .venv/bin/python benchmarks/dips.py --pairs g1s3:g1s3r d1s1:d1s1r

A dip is an evaluation whose validation AUC is more than ``--drop`` (0.05) below the one before
it. Given runs, it prints each distinct run's dips and how many runs dip; runs that share their
start (the same validation AUCs at their first four evaluations: one run trained again, or
continued) count once, the longest standing for them. Given pairs ``A:B``, the same run trained
twice (say with running averages and with ``--bn-refresh 20``), it checks that the losses match
at every logged iteration (so the weights are the same), prints the two side by side with each
one's dips, and counts the evaluations where B's validation and test AUC are higher.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
from pathlib import Path

START = 4  # evaluations that identify a run's start


def read(run: Path) -> list[dict]:
    """The evaluations of a run that had validation objects: iteration, loss, validation AUC,
    test AUC and test loss, in order."""
    path = Path(run) / "metrics.csv"
    if not path.is_file():
        raise ValueError(f"{run}: no metrics.csv (not a train-mtl run folder)")
    with path.open() as f:
        rows = [r for r in csv.DictReader(f) if r.get("val_grasp_auc")]
    if not rows:
        raise ValueError(f"{run}: no grasp validation figures (train with --val-share)")
    return [{"iteration": int(r["iteration"]), "loss": r["loss"], "val": float(r["val_grasp_auc"]),
             "test": float(r["grasp_auc"]), "test_loss": float(r["grasp_loss"])} for r in rows]


def dips(evals: list[dict], drop: float) -> list[dict]:
    """The evaluations more than ``drop`` below the validation AUC of the one before."""
    steps = zip(evals, evals[1:], strict=False)
    return [b | {"fall": a["val"] - b["val"]} for a, b in steps if a["val"] - b["val"] > drop]


def distinct(runs: dict[str, list[dict]]) -> dict[str, list[dict]]:
    """One run per start: of runs whose first START validation AUCs agree, the longest."""
    kept: dict[tuple, tuple[str, list[dict]]] = {}
    for name, evals in runs.items():
        key = tuple(round(e["val"], 9) for e in evals[:START])
        if key not in kept or len(evals) > len(kept[key][1]):
            kept[key] = (name, evals)
    return dict(kept.values())


def pair(a: list[dict], b: list[dict]) -> dict:
    """Two trainings of one run, evaluation by evaluation (as far as both went)."""
    both = list(zip(a, b, strict=False))  # one of them may have stopped early
    if any(x["iteration"] != y["iteration"] for x, y in both):
        raise ValueError("the two runs were not evaluated at the same iterations")
    val_gain = [y["val"] - x["val"] for x, y in both]
    test_gain = [y["test"] - x["test"] for x, y in both]
    return {"same_losses": all(x["loss"] == y["loss"] for x, y in both), "evaluations": len(both),
            "val_higher": sum(g > 0 for g in val_gain), "test_higher": sum(g > 0 for g in test_gain),
            "val_gain": val_gain, "test_gain": test_gain}


def _config(run: Path) -> str:
    try:
        c = json.loads((Path(run) / "config.json").read_text())
    except (OSError, ValueError):
        return ""
    return (f"{c.get('arch')} {c.get('resolved_precision', '')} {c.get('modality', 'rgb')} "
            f"bn-refresh {c.get('bn_refresh', 0)}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="*", help="train-mtl run folders")
    p.add_argument("--pairs", nargs="*", default=[], help="A:B, the same run trained twice")
    p.add_argument("--drop", type=float, default=0.05, help="how far the validation AUC falls in a dip")
    a = p.parse_args(argv)
    if not a.runs and not a.pairs:
        p.error("give run folders, --pairs A:B, or both")
    try:
        runs = {r: read(Path(r)) for r in a.runs}
        pairs = []
        for spec in a.pairs:
            first, sep, second = spec.partition(":")
            if not sep or not first or not second:
                raise ValueError(f"--pairs takes A:B, got {spec!r}")
            x, y = read(Path(first)), read(Path(second))
            try:
                pairs.append((first, second, x, y, pair(x, y)))
            except ValueError as e:
                raise ValueError(f"--pairs {spec}: {e}") from None
    except ValueError as e:
        print(f"dips: {e}", file=sys.stderr)
        return 2
    if runs:
        kept = distinct(runs)
        n = 0
        for name, evals in kept.items():
            found = dips(evals, a.drop)
            n += bool(found)
            where = ", ".join(f"{d['iteration']} (-{d['fall']:.3f}, test loss {d['test_loss']:.2f})" for d in found)
            print(f"{name}  [{_config(Path(name))}]  {len(evals)} evaluations  dips: {where or 'none'}")
        print(f"{n} of {len(kept)} distinct runs dip ({len(runs) - len(kept)} sharing a start left out)")
    val_gain, test_gain = [], []
    for first, second, x, y, r in pairs:
        print(f"\n{first} against {second}: losses equal at every logged iteration: {r['same_losses']}")
        down = [{d["iteration"] for d in dips(run, a.drop)} for run in (x, y)]
        for e, f in zip(x, y, strict=False):
            mark = ["DIP" if e["iteration"] in d else "   " for d in down]
            print(f"  {e['iteration']:>6}  validation AUC {e['val']:.3f} {mark[0]} / {f['val']:.3f} {mark[1]}"
                  f"  test AUC {e['test']:.3f} / {f['test']:.3f}")
        val_gain += r["val_gain"]
        test_gain += r["test_gain"]
    if pairs:
        print(f"\nthe second of each pair higher at {sum(g > 0 for g in val_gain)} of {len(val_gain)} evaluations "
              f"on validation (median {statistics.median(val_gain):+.3f}) and {sum(g > 0 for g in test_gain)} on "
              f"test (median {statistics.median(test_gain):+.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
