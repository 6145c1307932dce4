"""benchmarks/dips.py: a run's one-evaluation worsenings of its validation figure (grasp AUC or push MSE), and two trainings of one run side by side."""

import csv
from pathlib import Path

from tests.helpers import benchmark_script


def _script():
    return benchmark_script("dips")


def _run(folder: Path, vals, tests=None, losses=None, every=500) -> Path:
    folder.mkdir(parents=True)
    tests = tests or [0.7] * len(vals)
    losses = losses or [0.5 - 0.01 * i for i in range(len(vals))]
    with (folder / "metrics.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["iteration", "loss", "grasp_auc", "grasp_loss", "val_grasp_auc"])
        w.writeheader()
        for i, (v, t, lo) in enumerate(zip(vals, tests, losses, strict=True)):
            w.writerow({"iteration": every * (i + 1), "loss": lo, "grasp_auc": t, "grasp_loss": 0.6, "val_grasp_auc": v})
    return folder


def test_a_dip_is_a_fall_beyond_the_threshold_from_the_evaluation_before():
    s = _script()
    evals = [{"iteration": 500 * (i + 1), "val": v} for i, v in enumerate([0.80, 0.90, 0.84, 0.86, 0.70, 0.66])]
    assert [(d["iteration"], round(d["fall"], 3)) for d in s.dips(evals, 0.05)] == [(1500, 0.06), (2500, 0.16)]
    assert s.dips(evals, 0.2) == []


def test_runs_sharing_a_start_count_once(tmp_path, capsys):
    s = _script()
    a = _run(tmp_path / "a", [0.8, 0.85, 0.86, 0.87])
    longer = _run(tmp_path / "a_continued", [0.8, 0.85, 0.86, 0.87, 0.70, 0.88])  # a, trained on: it dips later
    other = _run(tmp_path / "b", [0.7, 0.75, 0.8, 0.81])
    assert s.main([str(a), str(longer), str(other)]) == 0
    out = capsys.readouterr().out
    assert "1 of 2 distinct runs dip (1 sharing a start left out)" in out
    assert "a_continued" in out and f"{a}  [" not in out
    assert "2500 (-0.170" in out


def test_pairs_check_the_losses_and_count_where_the_second_is_higher(tmp_path, capsys):
    s = _script()
    first = _run(tmp_path / "r", [0.80, 0.60, 0.85], tests=[0.70, 0.55, 0.75])
    again = _run(tmp_path / "rr", [0.82, 0.84, 0.84], tests=[0.72, 0.74, 0.74])
    other = _run(tmp_path / "x", [0.82, 0.84, 0.84], losses=[0.1, 0.2, 0.3])
    r = s.pair(s.read(first), s.read(again))
    assert r["same_losses"] and (r["val_better"], r["test_better"], r["evaluations"]) == (2, 2, 3)
    assert not s.pair(s.read(first), s.read(other))["same_losses"]
    assert s.main(["--pairs", f"{first}:{again}"]) == 0
    out = capsys.readouterr().out
    assert "losses equal at every logged iteration: True" in out
    assert "validation AUC 0.600 DIP / 0.840    " in out
    assert "higher at 2 of 3 evaluations on validation" in out


def test_bad_input_is_named(tmp_path, capsys):
    s = _script()
    (tmp_path / "empty").mkdir()
    assert s.main([str(tmp_path / "empty")]) == 2
    assert "no metrics.csv" in capsys.readouterr().err
    _run(tmp_path / "r", [0.8, 0.9])
    assert s.main(["--pairs", str(tmp_path / "r")]) == 2
    assert "--pairs takes A:B" in capsys.readouterr().err
    _run(tmp_path / "often", [0.8, 0.9], every=250)
    assert s.main(["--pairs", f"{tmp_path / 'r'}:{tmp_path / 'often'}"]) == 2
    assert "not evaluated at the same iterations" in capsys.readouterr().err


def _push_run(folder: Path, vals, tests, losses=None) -> Path:
    folder.mkdir(parents=True)
    losses = losses or [1.5 - 0.1 * i for i in range(len(vals))]
    with (folder / "metrics.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["iteration", "loss", "push_mse", "val_push_mse", "grasp_auc", "val_grasp_auc"])
        w.writeheader()
        for i, (v, t, lo) in enumerate(zip(vals, tests, losses, strict=True)):
            w.writerow({"iteration": 100 * (i + 1), "loss": lo, "push_mse": t, "val_push_mse": v,
                        "grasp_auc": "", "val_grasp_auc": ""})  # a push-only run: no grasp figures
    return folder


def test_push_reads_the_mse_where_a_dip_is_a_rise_and_lower_is_better(tmp_path, capsys):
    s = _script()
    first = _push_run(tmp_path / "p", [0.9, 1.2, 0.7, 0.72], [0.95, 1.1, 0.75, 0.7])
    again = _push_run(tmp_path / "pr", [0.6, 0.58, 0.57, 0.59], [0.62, 0.6, 0.6, 0.61])
    evals = s.read(first, "push")
    assert [(d["iteration"], round(d["fall"], 3)) for d in s.dips(evals, 0.05, -1)] == [(200, 0.3)]
    r = s.pair(evals, s.read(again, "push"), -1)
    assert r["same_losses"] and (r["val_better"], r["test_better"]) == (4, 4)
    png = tmp_path / "pairs.png"
    assert s.main(["--task", "push", "--pairs", f"{first}:{again}", "--plot", str(png)]) == 0
    assert png.stat().st_size > 0
    out = capsys.readouterr().out
    assert "validation MSE 1.200 DIP / 0.580    " in out
    assert "lower at 4 of 4 evaluations on validation (median -0.215)" in out  # -0.62, -0.30, -0.13, -0.13
    assert s.main([str(first)]) == 2  # read as grasp, the push-only run has nothing to read
    assert "no grasp validation figures" in capsys.readouterr().err
