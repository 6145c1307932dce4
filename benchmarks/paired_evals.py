"""One policy of one `evaluate-in-sim` run against one of another, on the same seeded episodes;
with several such pairs (one per seed, say), each pair and all of them pooled.

    $ .venv/bin/python benchmarks/paired_evals.py eval-axes:model eval:model
    $ .venv/bin/python benchmarks/paired_evals.py eval:model eval:heuristic
    $ .venv/bin/python benchmarks/paired_evals.py eval-d4:model eval-r4:model eval-d5:model eval-r5:model

Each argument is RUN_FOLDER:POLICY (the folder `evaluate-in-sim --out` wrote, a policy named
in its episodes.csv). The two must hold the same grasp episodes (same --seed, --episodes,
--objects and --split: checked episode by episode on the object drawn). Prints each success
rate with its Wilson interval, McNemar's counts and p, and the first's lead with the 95%
interval that resamples objects (evaluate.stats.difference_by_object), the figure to read
when the episodes of one object are not independent. Given more than one pair, it then prints
the same figures for every pair's episodes together, the interval resampling objects with each
object's episodes of every pair together (the pairs may hold the same episodes: two seeds of a
model on one evaluation set).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def outcomes(spec: str) -> dict[int, tuple[int, str]]:
    """RUN:POLICY -> episode -> (success, object id) of its grasp episodes."""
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
    return episodes


def paired(first: str, second: str) -> tuple[list[int], list[int], list[str]]:
    """The two runs' successes episode by episode, and each episode's object; exits unless
    both hold the same seeded episodes."""
    ea, eb = outcomes(first), outcomes(second)
    if set(ea) != set(eb):
        sys.exit(f"{first} and {second} hold other episodes: {len(ea)} and {len(eb)}, "
                 f"{len(set(ea) & set(eb))} in common")
    episodes = sorted(ea)
    moved = [i for i in episodes if ea[i][1] != eb[i][1]]
    if moved:
        sys.exit(f"episode {moved[0]} drew {ea[moved[0]][1]} in one run and {eb[moved[0]][1]} in the other: "
                 "not the same seeded episodes")
    return [ea[i][0] for i in episodes], [eb[i][0] for i in episodes], [ea[i][1] for i in episodes]


def report(names: tuple[str, str], sa: list[int], sb: list[int], objects: list[str]) -> None:
    from pushgrasp.evaluate.stats import difference_by_object, mcnemar, wilson

    for name, s in zip(names, (sa, sb), strict=True):
        lo, hi = wilson(sum(s), len(s))
        print(f"{name}: {sum(s)} of {len(s)}, {sum(s) / len(s):.1%} [{lo:.1%}, {hi:.1%}]")
    m = mcnemar(sa, sb)
    d = difference_by_object(sa, sb, objects)
    lo, hi = d["ci95_by_object"]
    print(f"lead of the first: {100 * d['difference']:+.1f} points [{100 * lo:+.1f}, {100 * hi:+.1f}] over "
          f"{d['objects']} objects; McNemar {m['model_only']} won, {m['baseline_only']} lost, p = {m['p_value']:.2g}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", metavar="RUN_FOLDER:POLICY",
                   help="pairs: the first of each, whose lead is printed, then the one it is compared with")
    a = p.parse_args()
    if len(a.runs) % 2:
        p.error(f"expected pairs of RUN_FOLDER:POLICY, got {len(a.runs)} arguments")
    pairs = list(zip(a.runs[0::2], a.runs[1::2], strict=True))
    pooled: tuple[list[int], list[int], list[str]] = ([], [], [])
    for first, second in pairs:
        sa, sb, objects = paired(first, second)
        report((first, second), sa, sb, objects)
        for into, part in zip(pooled, (sa, sb, objects), strict=True):
            into.extend(part)
    if len(pairs) > 1:
        print(f"pooled over the {len(pairs)} pairs:")
        report(("first of each pair", "second of each pair"), *pooled)


if __name__ == "__main__":
    main()
