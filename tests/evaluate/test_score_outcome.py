"""benchmarks/score_outcome.py: the recorded scores ranked against the grasps' outcomes."""

import csv

import pytest

from tests.helpers import benchmark_script


def _evaluation(folder, rows):
    folder.mkdir()
    with open(folder / "episodes.csv", "w", newline="") as f:
        w = csv.DictWriter(f, ["episode", "policy", "success", "task", "model_probability"])
        w.writeheader()
        for i, (policy, success, p) in enumerate(rows):
            w.writerow({"episode": i, "policy": policy, "success": success, "task": "grasp", "model_probability": p})
    return folder


def test_the_auc_counts_pairs_a_held_grasp_outscores(tmp_path, capsys):
    # held at 0.9, 0.6, 0.3; failed at 0.5, 0.1: of the 6 (held, failed) pairs, 5 ranked right
    rows = [("model", 1, 0.9), ("model", 0, 0.5), ("model", 1, 0.6), ("model", 0, 0.1), ("model", 1, 0.3),
            ("heuristic", 0, ""), ("model", 0, "")]  # unscored rows and other policies left out
    run = _evaluation(tmp_path / "eval", rows)
    out = benchmark_script("score_outcome").report(f"{run}:model")
    assert out["episodes"] == 5 and out["failures"] == 2
    assert out["auc"] == pytest.approx(5 / 6)
    assert out["median_failed"] == pytest.approx(0.3) and out["median_held"] == pytest.approx(0.6)
    assert "5 grasps, 2 failed" in capsys.readouterr().out


def test_a_policy_without_scores_is_refused(tmp_path):
    run = _evaluation(tmp_path / "eval", [("heuristic", 1, "")])
    with pytest.raises(SystemExit, match="no scored grasp episodes of policy 'heuristic'"):
        benchmark_script("score_outcome").report(f"{run}:heuristic")
