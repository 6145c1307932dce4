"""One policy of one `evaluate-in-sim` run against one of another, on the same seeded episodes.

    $ .venv/bin/python benchmarks/paired_evals.py eval-axes:model eval:model
    $ .venv/bin/python benchmarks/paired_evals.py eval:model eval:heuristic

Each argument is RUN_FOLDER:POLICY (the folder `evaluate-in-sim --out` wrote, a policy named
in its episodes.csv). The two must hold the same grasp episodes (same --seed, --episodes,
--objects and --split: checked episode by episode on the object drawn). Prints each success
rate with its Wilson interval, McNemar's counts and p, and the first's lead with the 95%
interval that resamples objects (evaluate.stats.difference_by_object), the figure to read
when the episodes of one object are not independent.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def outcomes(spec: str) -> tuple[str, dict[int, tuple[int, str]]]:
    """RUN:POLICY -> (label, episode -> (success, object id)) of its grasp episodes."""
    folder, _, policy = spec.rpartition(":")
    if not folder:
        sys.exit(f"{spec}: expected RUN_FOLDER:POLICY, e.g. eval:model")
    from pushgrasp.evaluate.cli import grasp_outcomes

    path = Path(folder) / "episodes.csv"
    if not path.is_file():
        sys.exit(f"{path}: no such file (is {folder} an evaluate-in-sim output folder?)")
    episodes = grasp_outcomes(folder, policy)
    if not episodes:
        sys.exit(f"{path}: no grasp episodes of policy {policy!r}")
    return spec, episodes


def main() -> None:
    from pushgrasp.evaluate.stats import difference_by_object, mcnemar, wilson

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("first", help="RUN_FOLDER:POLICY whose lead is printed")
    p.add_argument("second", help="RUN_FOLDER:POLICY it is compared with")
    a = p.parse_args()
    (na, ea), (nb, eb) = outcomes(a.first), outcomes(a.second)
    if set(ea) != set(eb):
        sys.exit(f"the runs hold other episodes: {len(ea)} and {len(eb)}, {len(set(ea) & set(eb))} in common")
    episodes = sorted(ea)
    moved = [i for i in episodes if ea[i][1] != eb[i][1]]
    if moved:
        sys.exit(f"episode {moved[0]} drew {ea[moved[0]][1]} in one run and {eb[moved[0]][1]} in the other: "
                 "not the same seeded episodes")
    sa, sb = [ea[i][0] for i in episodes], [eb[i][0] for i in episodes]
    for name, s in ((na, sa), (nb, sb)):
        lo, hi = wilson(sum(s), len(s))
        print(f"{name}: {sum(s)} of {len(s)}, {sum(s) / len(s):.1%} [{lo:.1%}, {hi:.1%}]")
    m = mcnemar(sa, sb)
    d = difference_by_object(sa, sb, [ea[i][1] for i in episodes])
    lo, hi = d["ci95_by_object"]
    print(f"lead of the first: {100 * d['difference']:+.1f} points [{100 * lo:+.1f}, {100 * hi:+.1f}] over "
          f"{d['objects']} objects; McNemar {m['model_only']} won, {m['baseline_only']} lost, p = {m['p_value']:.2g}")


if __name__ == "__main__":
    main()
