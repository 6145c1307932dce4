"""Statistics of closed-loop results: intervals for rates and means, paired comparisons.

    >>> wilson(143, 200)                       # 95% interval of a success rate
    >>> mcnemar(model, baseline)               # paired, on the same episodes
    >>> difference_by_object(model, baseline, objects)   # interval over objects, not episodes
"""

from __future__ import annotations

import math

import numpy as np


def wilson(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a success rate."""
    if trials == 0:
        return (0.0, 1.0)
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def mcnemar(model: list[int], baseline: list[int]) -> dict:
    """Paired comparison of two policies' successes on the same episodes: the episodes only
    one of them won, and the exact two-sided McNemar p-value (a binomial test on those)."""
    b = sum(1 for m, x in zip(model, baseline, strict=True) if m and not x)
    c = sum(1 for m, x in zip(model, baseline, strict=True) if x and not m)
    tail = sum(math.comb(b + c, k) for k in range(min(b, c) + 1)) / 2 ** (b + c)
    return {"model_only": b, "baseline_only": c, "p_value": min(1.0, 2 * tail)}


BOOTSTRAP_RESAMPLES = 2000


def difference_by_object(model: list[int], baseline: list[int], objects: list[str], seed: int = 0) -> dict:
    """Model's success rate less the baseline's on the same episodes, with a 95% interval that
    resamples objects, not episodes (percentile bootstrap over objects, their episodes together).

    Episodes of one object share its shape and material, so they are not independent: with
    few objects the episode-level intervals (Wilson, McNemar) are too narrow. The population
    a claim about novel objects is about is objects, and this interval is drawn over them.
    """
    ids = sorted(set(objects))
    index = {o: k for k, o in enumerate(ids)}
    obj = np.array([index[o] for o in objects])
    diff = np.asarray(model, dtype=float) - np.asarray(baseline, dtype=float)
    sums = np.bincount(obj, weights=diff, minlength=len(ids))
    counts = np.bincount(obj, minlength=len(ids)).astype(float)
    draws = np.random.default_rng(seed).integers(len(ids), size=(BOOTSTRAP_RESAMPLES, len(ids)))
    resampled = sums[draws].sum(axis=1) / counts[draws].sum(axis=1)
    lo, hi = np.percentile(resampled, [2.5, 97.5])
    return {"difference": float(diff.mean()), "ci95_by_object": [float(lo), float(hi)], "objects": len(ids)}


def mean_ci(values: list[float]) -> dict:
    a = np.asarray(values, dtype=float)
    half = 1.96 * a.std(ddof=1) / np.sqrt(len(a)) if len(a) > 1 else float("nan")
    return {"mean": float(a.mean()), "ci95": [float(a.mean() - half), float(a.mean() + half)], "n": len(a)}
