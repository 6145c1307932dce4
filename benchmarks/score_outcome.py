"""How well the scores an evaluation recorded rank its own grasps' outcomes.

    $ .venv/bin/python benchmarks/score_outcome.py eval-s1:model eval-s2:model

Each argument is RUN_FOLDER:POLICY (a folder `evaluate-in-sim --out` wrote, a policy named in
its episodes.csv whose rows carry ``model_probability``, the model's predicted success of the
grasp it made). Prints, over that policy's grasp episodes, how many failed, the AUC of the
score against the outcome (the chance that a grasp that held outscores one that failed; 0.5 is
chance) and the median score of each. Run on an evaluation with ``--veto 1e-9`` (which never
vetoes and records the model's score of the heuristic's own grasp), it says whether the model
foresees where the centroid grasp fails.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def scored(spec: str) -> tuple[np.ndarray, np.ndarray]:
    """RUN:POLICY -> (scores, held) of its grasp episodes that carry a score; exits unless some do."""
    from pushgrasp.evaluate.cli import grasp_rows

    folder, _, policy = spec.rpartition(":")
    path = Path(folder) / "episodes.csv"
    if not folder or not path.is_file():
        sys.exit(f"{spec}: expected RUN_FOLDER:POLICY with RUN_FOLDER/episodes.csv")
    rows = [r for r in grasp_rows(folder, policy).values() if r.get("model_probability") not in (None, "")]
    if not rows:
        sys.exit(f"{path}: no scored grasp episodes of policy {policy!r}")
    return (np.array([float(r["model_probability"]) for r in rows]),
            np.array([r["success"] == "1" for r in rows]))


def report(spec: str) -> dict:
    from pushgrasp.learn.train import roc_auc

    score, held = scored(spec)
    out = {"episodes": len(held), "failures": int((~held).sum()), "auc": roc_auc(score, held),
           "median_failed": float(np.median(score[~held])) if (~held).any() else float("nan"),
           "median_held": float(np.median(score[held])) if held.any() else float("nan")}
    print(f"{spec}: {out['episodes']} grasps, {out['failures']} failed; AUC of the score against the outcome "
          f"{out['auc']:.3f}; median score {out['median_failed']:.3f} where it failed, "
          f"{out['median_held']:.3f} where it held")
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", metavar="RUN_FOLDER:POLICY")
    for spec in p.parse_args(argv).runs:
        report(spec)


if __name__ == "__main__":
    main()
