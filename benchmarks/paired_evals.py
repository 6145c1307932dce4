"""One policy of one `evaluate-in-sim` run against one of another, on the same seeded episodes;
with several such pairs (one per seed, say), each pair and all of them pooled.

    $ .venv/bin/python benchmarks/paired_evals.py eval-axes:model eval:model
    $ .venv/bin/python benchmarks/paired_evals.py eval:model eval:heuristic
    $ .venv/bin/python benchmarks/paired_evals.py eval-d4:model eval-r4:model eval-d5:model eval-r5:model
    $ .venv/bin/python benchmarks/paired_evals.py --plot leads.png depth= eval-d4:model eval-r4:model \
          axes= eval-r4-axes:model eval-r4:model

Each argument is RUN_FOLDER:POLICY (the folder `evaluate-in-sim --out` wrote, a policy named
in its episodes.csv). The two must hold the same grasp episodes (same --seed, --episodes,
--objects and --split: checked episode by episode on the object drawn). Prints each success
rate with its Wilson interval, McNemar's counts and p, and the first's lead with the 95%
interval that resamples objects (evaluate.stats.difference_by_object), the figure to read
when the episodes of one object are not independent. Given more than one pair, it then prints
the same figures for every pair's episodes together, the interval resampling objects with each
object's episodes of every pair together (the pairs may hold the same episodes: two seeds of a
model on one evaluation set).

A word ending in ``=`` names a group: the pairs after it, up to the next name, are reported and
pooled as one comparison (say one lever's, over its seeds). ``--plot FILE`` draws each group's
pooled lead with its interval over objects, and each of its pairs' leads beside it.
"""

from __future__ import annotations

import argparse
import sys


def outcomes(spec: str) -> dict[int, tuple[int, str]]:
    """RUN:POLICY -> episode -> (success, object id) of its grasp episodes; exits unless it has some."""
    from pushgrasp.evaluate.cli import policy_outcomes

    try:
        return policy_outcomes(spec)
    except ValueError as err:
        sys.exit(str(err))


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


def report(names: tuple[str, str], sa: list[int], sb: list[int], objects: list[str]) -> dict:
    """Prints the pair's figures; returns the lead (``difference_by_object``)."""
    from pushgrasp.evaluate.stats import difference_by_object, mcnemar, wilson

    for name, s in zip(names, (sa, sb), strict=True):
        lo, hi = wilson(sum(s), len(s))
        print(f"{name}: {sum(s)} of {len(s)}, {sum(s) / len(s):.1%} [{lo:.1%}, {hi:.1%}]")
    m = mcnemar(sa, sb)
    d = difference_by_object(sa, sb, objects)
    lo, hi = d["ci95_by_object"]
    print(f"lead of the first: {100 * d['difference']:+.1f} points [{100 * lo:+.1f}, {100 * hi:+.1f}] over "
          f"{d['objects']} objects; McNemar {m['model_only']} won, {m['baseline_only']} lost, p = {m['p_value']:.2g}")
    return d


def groups(words: list[str]) -> list[tuple[str, list[tuple[str, str]]]]:
    """The command's words -> (name, pairs) of each group; one unnamed group when none is named."""
    found: list[tuple[str, list[str]]] = []
    for w in words:
        if w.endswith("=") and ":" not in w:
            found.append((w[:-1], []))
        else:
            if not found:
                found.append(("", []))
            found[-1][1].append(w)
    out = []
    for name, runs in found:
        where = f" in group {name!r}" if name else ""
        if not runs or len(runs) % 2:
            raise ValueError(f"expected pairs of RUN_FOLDER:POLICY{where}, got {len(runs)} arguments")
        out.append((name, list(zip(runs[0::2], runs[1::2], strict=True))))
    return out


def compare(pairs: list[tuple[str, str]]) -> dict:
    """Reports each pair and, given more than one, all pooled; returns the leads: ``pairs`` and
    ``pooled`` (the only pair's, given one)."""
    pooled: tuple[list[int], list[int], list[str]] = ([], [], [])
    leads = []
    for first, second in pairs:
        sa, sb, objects = paired(first, second)
        leads.append(report((first, second), sa, sb, objects))
        for into, part in zip(pooled, (sa, sb, objects), strict=True):
            into.extend(part)
    if len(pairs) == 1:
        return {"pairs": leads, "pooled": leads[0]}
    print(f"pooled over the {len(pairs)} pairs:")
    return {"pairs": leads, "pooled": report(("first of each pair", "second of each pair"), *pooled)}


def plot(results: list[tuple[str, dict]], path: str) -> None:
    """Each group's pooled lead (points) with its 95% interval over objects, its pairs' leads beside."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ends = [100 * v for _, r in results for v in (*r["pooled"]["ci95_by_object"],
                                                      *(p["difference"] for p in r["pairs"]), 0.0)]
    left, right = min(ends), max(ends)
    span = max(right - left, 1.0)
    fig, ax = plt.subplots(figsize=(9.0, 1.1 + 0.55 * len(results)))
    for row, (_, r) in enumerate(results):
        y = len(results) - 1 - row
        lo, hi = r["pooled"]["ci95_by_object"]
        d = r["pooled"]["difference"]
        colour = "tab:green" if lo > 0 else ("tab:red" if hi < 0 else "tab:grey")
        ax.plot([100 * lo, 100 * hi], [y, y], color=colour, lw=3, solid_capstyle="butt")
        ax.plot(100 * d, y, "o", color="black", ms=6, zorder=3)
        ax.plot([100 * p["difference"] for p in r["pairs"]], [y + 0.22] * len(r["pairs"]), "|", color="black",
                ms=7, alpha=0.6)
        ax.text(100 * hi + 0.02 * span, y, f"{100 * d:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}]", va="center",
                fontsize=8)
    ax.axvline(0, color="black", lw=0.8)
    ax.set_yticks(range(len(results)), [name or "pooled" for name, _ in reversed(results)])
    ax.set_xlabel("lead in points of success\n(bar: 95% interval over objects; ticks: each pair's lead)")
    ax.set_ylim(-0.6, len(results) - 0.3)
    ax.set_xlim(left - 0.05 * span, right + 0.35 * span)  # room for the figures on the right
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"plot -> {path}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", metavar="RUN_FOLDER:POLICY",
                   help="pairs: the first of each, whose lead is printed, then the one it is compared with; "
                        "NAME= before pairs makes them a group of their own")
    p.add_argument("--plot", metavar="FILE", help="draw each group's pooled lead and its pairs' to this image")
    a = p.parse_args()
    try:
        found = groups(a.runs)
    except ValueError as err:
        p.error(str(err))
    results = []
    for name, pairs in found:
        if name:
            print(f"== {name}")
        results.append((name, compare(pairs)))
    if a.plot:
        plot(results, a.plot)


if __name__ == "__main__":
    main()
