import pytest

from evaluate.cli import mcnemar, wilson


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
