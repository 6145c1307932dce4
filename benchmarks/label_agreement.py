"""Grasp labels of two collections of the same seeded episodes, compared episode by episode.

    $ .venv/bin/python benchmarks/label_agreement.py DATA_A DATA_B

Episodes are matched by ``episode_index`` (an episode discarded in one is left out). Prints
how many labels agree, with a Wilson 95% interval, and each collection's success rate on the
episodes both wrote.
"""

import argparse

import numpy as np

from pushgrasp.dataset.reader import load_task
from pushgrasp.dataset.schema import EPISODE_INDEX
from pushgrasp.evaluate.stats import wilson


def labels(folder: str) -> dict[int, bool]:
    rows = load_task([folder], "grasp", "train")
    return dict(zip(rows[EPISODE_INDEX].tolist(), rows["success"].astype(bool).tolist(), strict=True))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a")
    ap.add_argument("b")
    args = ap.parse_args(argv)
    a, b = labels(args.a), labels(args.b)
    common = sorted(set(a) & set(b))
    if not common:
        raise SystemExit(f"no episode index is in both {args.a} and {args.b}")
    agree = sum(a[i] == b[i] for i in common)
    lo, hi = wilson(agree, len(common))
    print(f"{args.a} vs {args.b}: labels agree on {agree} of {len(common)} ({agree / len(common):.1%}, "
          f"[{lo:.1%}, {hi:.1%}]); success {np.mean([a[i] for i in common]):.1%} / "
          f"{np.mean([b[i] for i in common]):.1%}")


if __name__ == "__main__":
    main()
