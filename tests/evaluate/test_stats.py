import numpy as np
import pytest

from pushgrasp.evaluate.stats import difference_by_object, mcnemar, wilson


def test_wilson_known_values():
    lo, hi = wilson(143, 200)  # 71.5%
    assert lo == pytest.approx(0.6488, abs=1e-3) and hi == pytest.approx(0.7731, abs=1e-3)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == 1.0
    assert wilson(0, 0) == (0.0, 1.0)


def test_mcnemar_counts_and_exact_p():
    model = [1, 1, 1, 1, 1, 0, 1, 0]
    base = [0, 0, 0, 0, 0, 0, 1, 1]
    r = mcnemar(model, base)
    assert (r["model_only"], r["baseline_only"]) == (5, 1)
    assert r["p_value"] == pytest.approx(2 * (1 + 6) / 64)  # 2 P(X <= 1), X ~ Bin(6, 1/2)
    assert mcnemar([1, 0], [0, 1])["p_value"] == 1.0
    assert mcnemar([1, 1], [1, 1]) == {"model_only": 0, "baseline_only": 0, "p_value": 1.0}


def test_difference_of_identical_policies_is_zero():
    r = difference_by_object([1, 0, 1, 1], [1, 0, 1, 1], ["a", "a", "b", "c"])
    assert r == {"difference": 0.0, "ci95_by_object": [0.0, 0.0], "objects": 3}


def test_difference_interval_resamples_objects_not_episodes():
    """Ten objects, 20 episodes each; the model wins every episode of three objects and the
    two policies tie on the rest. Over episodes the gain looks sure; over objects it rests on
    three of ten, so the interval must be wide, contain the true 30%, and stay above zero
    only as far as those three objects carry it."""
    objects = [f"o{k}" for k in range(10) for _ in range(20)]
    model = [1] * 200
    base = [0 if int(o[1:]) < 3 else 1 for o in objects]
    r = difference_by_object(model, base, objects)
    assert r["difference"] == pytest.approx(0.3) and r["objects"] == 10
    lo, hi = r["ci95_by_object"]
    assert lo < 0.3 < hi
    assert hi - lo > 0.3  # an episode-level interval here would be about 0.13 wide
    assert lo >= 0.0  # no resample can make the model worse: it never loses an episode


def test_difference_interval_is_seeded():
    objects = [f"o{k % 7}" for k in range(70)]
    rng = np.random.default_rng(3)
    model, base = rng.integers(0, 2, 70).tolist(), rng.integers(0, 2, 70).tolist()
    assert difference_by_object(model, base, objects) == difference_by_object(model, base, objects)
