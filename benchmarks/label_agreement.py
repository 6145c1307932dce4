"""Labels of two collections of the same seeded episodes, compared episode by episode.

    $ .venv/bin/python benchmarks/label_agreement.py DATA_A DATA_B [--task grasp|push|poke]

Episodes are matched by ``episode_index`` (an episode discarded in one is left out).
- grasp: how many success labels agree, with a Wilson 95% interval, and each side's success rate;
  then the same split by whether the episode drew the same grasp point (a frame drawn from
  another state can draw another point of the silhouette) and how far the others moved;
- push: how far apart the object ends (``pose_after``, table plane, mm: median, 90th
  percentile, largest) beside how far the push moved it, and how many "missed" flags agree;
- poke: the slope of force against depth (N/mm), how far apart (median, 90th percentile,
  relative to the slope), and how many "touched" flags agree.
"""

import argparse

import numpy as np

from pushgrasp.dataset import schema as S
from pushgrasp.dataset.reader import load_task
from pushgrasp.evaluate.stats import wilson


def matched(a: str, b: str, task: str) -> tuple[dict, dict]:
    """Both collections' rows, restricted to the episodes both wrote, in episode order."""
    rows = [load_task([folder], task, "train") for folder in (a, b)]
    common = np.intersect1d(rows[0][S.EPISODE_INDEX], rows[1][S.EPISODE_INDEX])
    if not len(common):
        raise SystemExit(f"no episode index is in both {a} and {b}")
    out = []
    for r in rows:
        order = np.argsort(r[S.EPISODE_INDEX])
        keep = order[np.isin(r[S.EPISODE_INDEX][order], common)]
        out.append({k: v[keep] for k, v in r.items()})
    return out[0], out[1]


def agreement(x: np.ndarray, y: np.ndarray) -> str:
    agree, n = int((x == y).sum()), len(x)
    if not n:
        return "none of 0"
    lo, hi = wilson(agree, n)
    return f"{agree} of {n} ({agree / n:.1%}, [{lo:.1%}, {hi:.1%}])"


def spread(d: np.ndarray) -> str:
    return f"median {np.median(d):.2f}, 90th percentile {np.percentile(d, 90):.2f}, largest {d.max():.2f}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--task", default="grasp", choices=S.TASKS)
    args = ap.parse_args(argv)
    a, b = matched(args.a, args.b, args.task)
    head = f"{args.a} vs {args.b}:"
    if args.task == "grasp":
        sa, sb = a[S.SUCCESS].astype(bool), b[S.SUCCESS].astype(bool)
        print(f"{head} labels agree on {agreement(sa, sb)}; success {sa.mean():.1%} / {sb.mean():.1%}")
        moved = np.linalg.norm(a[S.GRASP_XY] - b[S.GRASP_XY], axis=1) * 1000
        same = moved == 0
        print(f"  grasp point the same in {int(same.sum())} of {len(same)}: labels agree on "
              f"{agreement(sa[same], sb[same])}")
        if not same.all():
            print(f"  grasp point moved in {int((~same).sum())}: labels agree on {agreement(sa[~same], sb[~same])}; "
                  f"it moved {spread(moved[~same])} mm")
    elif args.task == "push":
        apart = np.linalg.norm(a[S.POSE_AFTER][:, :2] - b[S.POSE_AFTER][:, :2], axis=1) * 1000
        moved = np.linalg.norm(a[S.POSE_AFTER][:, :2] - a[S.OBJECT_POSE][:, :2], axis=1) * 1000
        print(f"{head} the object ends {spread(apart)} mm apart; the push moved it median {np.median(moved):.1f} mm; "
              f"'missed' agrees on {agreement(a[S.CONTACT], b[S.CONTACT])}")
    else:
        print(f"{head} {poke_figures(a[S.RESPONSE][:, 0], b[S.RESPONSE][:, 0], a[S.CONTACT], b[S.CONTACT])}")


def poke_figures(slope_a: np.ndarray, slope_b: np.ndarray, touched_a: np.ndarray, touched_b: np.ndarray) -> str:
    """How far apart two runs' slopes (N/mm) are where both touched, and how often 'touched' agrees."""
    both = (touched_a == 1) & (touched_b == 1)
    apart, slope = np.abs(slope_a[both] - slope_b[both]), np.abs(slope_a[both])
    return (f"slopes {spread(apart)} N/mm apart (median slope {np.median(slope):.2f} N/mm; "
            f"relative: median {np.median(apart / np.maximum(slope, 1e-9)):.2%}); "
            f"'touched' agrees on {agreement(touched_a, touched_b)}")


if __name__ == "__main__":
    main()
