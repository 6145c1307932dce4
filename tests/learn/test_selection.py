"""benchmarks/selection.py: what a sweep's validation objects chose, against the last iteration
and the test split's own best."""

import csv
from pathlib import Path

import pytest

from tests.helpers import benchmark_script


def _script():
    return benchmark_script("selection")


def _write(path: Path, rows: list[dict]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _sweep(tmp_path: Path, chosen: int = 200) -> Path:
    """One grasp run of four evaluations: the validation AUC peaks at 200, the test error is
    lowest at 300 and the last is 400; and one push run that no grasp reading may pick up."""
    run = tmp_path / "runs" / "k1"
    run.mkdir(parents=True)
    _write(run / "metrics.csv", [
        {"iteration": it, "grasp_error": err, "val_grasp_auc": auc, "push_mse": "", "val_push_mse": ""}
        for it, err, auc in ((100, 0.40, 0.70), (200, 0.33, 0.80), (300, 0.30, 0.75), (400, 0.35, 0.72))])
    (tmp_path / "runs" / "k2").mkdir()
    _write(tmp_path / "runs" / "k2" / "metrics.csv", [
        {"iteration": 100, "grasp_error": "", "val_grasp_auc": "", "push_mse": 0.7, "val_push_mse": 0.8}])
    _write(tmp_path / "runs.csv", [
        {"task": "grasp", "total": 1000, "condition": "task-specific", "fold": 0, "run": "k1", "selected_iteration": chosen},
        {"task": "push", "total": 1000, "condition": "task-specific", "fold": 0, "run": "k2", "selected_iteration": 100}])
    return tmp_path


def test_chosen_last_and_bound_read_from_the_run(tmp_path):
    s = _script()
    (run,) = s.read_sweep(_sweep(tmp_path), "grasp")
    assert (run["chosen"], run["chosen_iteration"]) == (0.33, 200)
    assert (run["last"], run["last_iteration"]) == (0.35, 400)
    assert (run["best"], run["best_iteration"]) == (0.30, 300)
    # validation badness (-AUC) ranks 100, 400, 300, 200 from worst; the test error 100, 400, 200, 300
    assert run["rho"] == pytest.approx(0.8)
    assert "| 1000 | task-specific | 0 | 4 | 0.330 (200) | 0.350 | 0.300 (300) | +0.80 |" in s.report(tmp_path, [run], "grasp")


def test_spearman_ranks_ties_and_constants():
    s = _script()
    assert s.spearman([3.0, 1.0, 3.0], [2.0, 1.0, 2.0]) == pytest.approx(1.0)  # tied ranks alike
    assert s.spearman([1, 2, 3], [3, 2, 1]) == pytest.approx(-1.0)
    assert s.spearman([1, 1, 1], [1, 2, 3]) is None


def test_bad_sweeps_say_why(tmp_path, capsys):
    s = _script()
    assert s.main([str(tmp_path / "nowhere")]) == 2
    assert "no runs.csv" in capsys.readouterr().err
    assert s.main([str(_sweep(tmp_path, chosen=250))]) == 2
    assert "chose iteration 250" in capsys.readouterr().err
