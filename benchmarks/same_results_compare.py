"""Compare two outputs of benchmarks/same_results.sh: every shard array, the checkpoint's
tensors, metrics.json (but its timings) and results.json. Prints each difference, then
"identical" or their count.

    $ .venv/bin/python benchmarks/same_results_compare.py OLD_OUT NEW_OUT
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import h5py
import numpy as np
from safetensors.numpy import load_file


def shards(a: Path, b: Path) -> list[str]:
    out = []
    for sub in ("d", "s"):
        names = sorted(p.name for p in (a / sub).glob("*.h5"))
        if names != sorted(p.name for p in (b / sub).glob("*.h5")):
            out.append(f"{sub}: shard names differ")
        for n in names:
            with h5py.File(a / sub / n) as x, h5py.File(b / sub / n) as y:
                if set(x) != set(y):
                    out.append(f"{n}: fields differ {sorted(set(x) ^ set(y))}")
                out += [f"{n}: {k} differs" for k in x if k in y and not np.array_equal(x[k][()], y[k][()])]
    return out


def run_outputs(a: Path, b: Path) -> list[str]:
    ta, tb = load_file(str(a / "r/model.safetensors")), load_file(str(b / "r/model.safetensors"))
    out = [f"tensor {k} differs" for k in ta if k not in tb or not np.array_equal(ta[k], tb[k])]
    ma, mb = (json.loads((x / "r/metrics.json").read_text()) for x in (a, b))
    out += [f"metric {k}: {ma[k]} / {mb.get(k)}" for k in ma if "second" not in k and ma[k] != mb.get(k)]
    ra, rb = (json.loads((x / "e/results.json").read_text()) for x in (a, b))
    out += [f"results.json {path} differs" for path in differing(ra, rb)]
    return out


def differing(x, y, path: str = "") -> list[str]:
    """The key paths at which two JSON values differ (a key in one only counts)."""
    if isinstance(x, dict) and isinstance(y, dict):
        return [p for k in sorted(set(x) | set(y), key=str)
                for p in (differing(x[k], y[k], f"{path}/{k}") if k in x and k in y else [f"{path}/{k}"])]
    return [] if x == y else [path or "/"]


def main() -> int:
    a, b = Path(sys.argv[1]), Path(sys.argv[2])
    diffs = shards(a, b) + run_outputs(a, b)
    print("\n".join(diffs) if diffs else "identical")
    if diffs:
        print(f"{len(diffs)} differences")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
