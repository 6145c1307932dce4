"""reproduce: the paper's grids, run keys, resuming, the summary's statistics, and the smoke
preset end to end."""

import csv
import importlib.util
import json
import math
import os
import sys

import numpy as np
import pytest

from pushgrasp.collect.cli import main as collect
from pushgrasp.learn import reproduce as R


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    d = tmp_path_factory.mktemp("data")
    for task, n in (("grasp", 60), ("push", 60), ("poke", 40)):
        for split in ("train", "test"):
            assert collect(["--task", task, "--n", str(n), "--out", str(d), "--split", split, "--workers", "2"]) == 0
    return d


def test_grids_are_the_papers():
    quick = R.PRESETS["quick"]
    fig5 = R.points("fig5", quick)
    assert len(fig5) == 2 * 2 * len(quick.fig5_totals)
    for p in fig5:
        assert sum(p.count.values()) == p.total and p.count["poke"] == 0
        if p.condition == "task-specific":
            assert p.count[p.task] == p.total and p.baseline is None
        else:
            assert p.count["grasp"] == p.count["push"] == p.total // 2 and p.baseline == "task-specific"
    fig6 = R.points("fig6", quick)
    assert sorted({p.ratio for p in fig6}) == [0.25, 0.5, 0.75, 1.0]
    assert all(p.count[p.task] == round(p.ratio * p.total) for p in fig6)
    fig7 = [p for p in R.points("fig7", quick) if p.task == "grasp"]
    assert [p.condition for p in fig7] == ["100% grasp", "50% grasp + 50% push", "50% grasp + 50% poke",
                                           "62.5% grasp + 25% push + 12.5% poke",
                                           "62.5% grasp + 12.5% push + 25% poke",
                                           "50% grasp + 25% push + 25% poke"]
    assert all(sum(p.count.values()) == 4000 for p in fig7)
    assert fig7[3].count == {"grasp": 2500, "push": 1000, "poke": 500}
    with pytest.raises(ValueError, match="unknown figure"):
        R.points("fig8", quick)


def test_every_condition_at_a_total_has_one_iteration_budget():
    for preset in R.PRESETS.values():
        for figure in R.FIGURES:
            by_total = {}
            for p in R.points(figure, preset, optional=True):
                by_total.setdefault(p.total, set()).add(preset.iterations(p.total))
            assert all(len(v) == 1 for v in by_total.values())


def test_run_key_ignores_where_and_how_fast(data, tmp_path):
    import dataclasses

    sweep = R.Sweep(figures=("fig5",), data=(str(data),), out=str(tmp_path), preset="smoke")
    cfg = R.train_config(sweep, {"grasp": 8, "push": 8, "poke": 0}, 0)
    fp = R.data_fingerprint(sweep.data)
    key = R.run_key(cfg, fp)
    assert R.run_key(dataclasses.replace(cfg, out="elsewhere", threads=1, device="cpu"), fp) == key
    assert R.run_key(dataclasses.replace(cfg, seed=1), fp) != key
    assert R.run_key(dataclasses.replace(cfg, n_grasp=9), fp) != key
    assert R.run_key(cfg, fp + [["extra.h5", 1]]) != key
    # --ema makes runs of their own
    averaged = R.Sweep(figures=("fig5",), data=(str(data),), out=str(tmp_path), preset="smoke", ema=0.99)
    assert R.train_config(averaged, {"grasp": 8, "push": 8, "poke": 0}, 0) == dataclasses.replace(cfg, ema=0.99)
    assert R.run_key(dataclasses.replace(cfg, ema=0.99), fp) != key
    # the small net's recipe keeps running averages; --bn-refresh re-estimates them, in runs of their own
    assert cfg.bn_refresh == 0
    fresh = R.Sweep(figures=("fig5",), data=(str(data),), out=str(tmp_path), preset="smoke", bn_refresh=20)
    assert R.train_config(fresh, {"grasp": 8, "push": 8, "poke": 0}, 0) == dataclasses.replace(cfg, bn_refresh=20)
    assert R.run_key(dataclasses.replace(cfg, bn_refresh=20), fp) != key
    assert R.run_key(dataclasses.replace(cfg, bn_refresh=0), fp) == key  # the recipe's value, spelt out
    # --budget scales every point's iterations alike and makes runs of their own
    longer = R.Sweep(figures=("fig5",), data=(str(data),), out=str(tmp_path), preset="smoke", budget=2)
    assert R.train_config(longer, {"grasp": 8, "push": 8, "poke": 0}, 0) == dataclasses.replace(cfg, iters=2 * cfg.iters)
    assert R.run_key(dataclasses.replace(cfg, iters=2 * cfg.iters), fp) != key
    keys = {(p.task, p.condition): k for p, fold, k, _ in R.plan(sweep) if p.total == 32}
    assert keys[("grasp", "50% grasp + 50% push")] == keys[("push", "50% grasp + 50% push")]  # trained once
    assert keys[("grasp", "task-specific")] != keys[("push", "task-specific")]


def test_runs_trained_at_once_share_the_cores(data, tmp_path, monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(8)), raising=False)

    def threads(**kw):
        sweep = R.Sweep(figures=("fig5",), data=(str(data),), out=str(tmp_path), preset="smoke", **kw)
        return {cfg.threads for *_, cfg in R.plan(sweep)}, {key for _, _, key, _ in R.plan(sweep)}

    one, keys = threads()
    assert one == {0}  # one run at a time: torch's default
    assert threads(workers=2)[0] == {4} and threads(workers=3)[0] == {2} and threads(workers=16)[0] == {1}
    assert threads(workers=2, threads=3)[0] == {3}  # asked for: as asked
    if importlib.util.find_spec("ray"):  # the cluster extra
        assert threads(backend="ray")[0] == {1}  # the one CPU a Ray task reserves without --threads
    assert threads(workers=2)[1] == keys  # the runs are the same runs


def test_a_sweep_narrowed_to_a_task_and_conditions_keeps_their_baselines(data, tmp_path):
    sweep = R.Sweep(figures=("fig7",), data=(str(data),), out=str(tmp_path), preset="quick", task=("push",),
                    condition=("62.5% push + 12.5% grasp + 25% poke", "50% push + 50% grasp"))
    pts = R.selected_points(sweep)
    assert [p.condition for p in pts] == ["100% push", "50% push + 50% grasp", "62.5% push + 12.5% grasp + 25% poke"]
    assert all(p.task == "push" for p in pts)
    # fig5's multitask label is the same for both tasks; each brings its own task's baseline
    both = R.Sweep(figures=("fig5",), data=(str(data),), out=str(tmp_path), preset="quick",
                   condition=("50% grasp + 50% push",))
    pts = R.selected_points(both)
    assert {(p.task, p.condition) for p in pts} == {(t, c) for t in ("grasp", "push")
                                                    for c in ("task-specific", "50% grasp + 50% push")}
    assert len(pts) == 2 * 2 * len(R.PRESETS["quick"].fig5_totals)
    at = R.Sweep(figures=("fig5",), data=(str(data),), out=str(tmp_path), preset="quick", task=("grasp",),
                 total=(5000,))
    assert [(p.total, p.condition) for p in R.selected_points(at)] == [(5000, "task-specific"),
                                                                        (5000, "50% grasp + 50% push")]
    # quick leaves the 20K points out of its grid, and runs them when --total names them
    assert 20000 not in {p.total for p in R.selected_points(both)}
    big = R.Sweep(figures=("fig5", "fig6"), data=(str(data),), out=str(tmp_path), preset="quick", task=("grasp",),
                  total=(20000,))
    assert [(p.figure, p.condition, p.count["grasp"]) for p in R.selected_points(big)] == [
        ("fig5", "task-specific", 20000), ("fig5", "50% grasp + 50% push", 10000),
        ("fig6", "r = 0.25", 5000), ("fig6", "r = 0.5", 10000), ("fig6", "r = 0.75", 15000), ("fig6", "r = 1", 20000)]
    assert {cfg.iters for *_, cfg in R.plan(big)} == {1400}
    with pytest.raises(ValueError, match="has the totals 1000 2500 5000 10000 20000"):
        R.Sweep(figures=("fig5",), data=(str(data),), out=str(tmp_path), total=(30000,))
    whole = R.Sweep(figures=("fig6",), data=(str(data),), out=str(tmp_path), preset="quick", task=("push", "grasp"))
    assert R.selected_points(whole) == R.points("fig6", R.PRESETS["quick"])  # the default: everything
    with pytest.raises(ValueError, match="unknown condition.*choose from"):
        R.Sweep(figures=("fig7",), data=(str(data),), out=str(tmp_path), task=("push",),
                condition=("100% grasp",))  # a grasp label in a push sweep
    with pytest.raises(ValueError, match="--task"):
        R.Sweep(figures=("fig7",), data=(str(data),), out=str(tmp_path), task=("poke",))


def test_interval_and_verdicts():
    r = R.interval([1.0, 2.0, 3.0])
    assert r["mean"] == 2.0 and r["n"] == 3
    assert r["ci95"] == pytest.approx([2 - 4.303 / math.sqrt(3), 2 + 4.303 / math.sqrt(3)])
    assert R.interval([5.0])["ci95"] == [None, None]
    assert R._verdict({"ci95": [-0.03, -0.01]}) == "holds"
    assert R._verdict({"ci95": [0.01, 0.02]}) == "reversed"
    assert R._verdict({"ci95": [-0.01, 0.02]}) == "not resolved"
    assert R._verdict({"ci95": [None, None]}) == "not resolved"


def test_bad_sweeps_are_refused(data, tmp_path, capsys):
    assert R.main(["fig5", "--data", str(data), "--out", str(tmp_path), "--preset", "huge"]) == 2
    assert "--preset" in capsys.readouterr().err
    assert R.main(["fig9", "--data", str(data), "--out", str(tmp_path), "--preset", "smoke"]) == 2
    # the quick preset asks for 10,000 grasps: refused before anything trains
    assert R.main(["fig5", "--data", str(data), "--out", str(tmp_path / "q")]) == 2
    assert "asks for more grasp examples" in capsys.readouterr().err
    assert not list((tmp_path / "q").glob("runs/*/metrics.json"))
    # --plan lists the runs, then says the data cannot serve them, as the sweep would
    assert R.main(["fig5", "--data", str(data), "--out", str(tmp_path / "q"), "--plan"]) == 2
    out = capsys.readouterr()
    assert "to train" in out.out and "asks for more grasp examples" in out.err
    assert R.main(["fig5", "--data", str(data), "--out", str(tmp_path / "s"), "--preset", "smoke", "--plan"]) == 0
    assert R.main(["fig7", "--data", str(data), "--out", str(tmp_path / "c"), "--task", "push",
                   "--condition", "50% grasp + 50% push"]) == 2  # the push family's label is '50% push + ...'
    assert "50% push + 50% grasp" in capsys.readouterr().err
    assert R.main(["fig5", "--data", str(data), "--out", str(tmp_path / "e"), "--preset", "smoke", "--ema", "1"]) == 2
    assert "--ema" in capsys.readouterr().err
    assert R.main(["fig5", "--data", str(data), "--out", str(tmp_path / "e"), "--preset", "smoke",
                   "--bn-refresh", "-1"]) == 2
    assert "--bn-refresh" in capsys.readouterr().err
    assert R.main(["fig5", "--data", str(data), "--out", str(tmp_path / "b"), "--preset", "smoke", "--budget", "0"]) == 2
    assert "--budget must be > 0" in capsys.readouterr().err


def test_smoke_sweep_end_to_end_and_resumes(data, tmp_path, monkeypatch):
    out = tmp_path / "sweep"
    sweep = R.Sweep(figures=R.FIGURES, data=(str(data),), out=str(out), preset="smoke")
    rows = R.plan(sweep)
    unique = {k for *_, k, _ in rows}
    table = R.execute(sweep, stop_after=5)  # a sweep stopped after 5 runs
    assert len(list(out.glob("runs/*/metrics.json"))) == 5
    assert 0 < len(table) < len(rows)

    trained = []
    from pushgrasp.learn import train as T

    real = T.run
    monkeypatch.setattr(T, "run", lambda cfg: trained.append(cfg.out) or real(cfg))
    table = R.execute(sweep)  # continues: only the runs not yet finished
    assert len(trained) == len(unique) - 5 and len(set(trained)) == len(trained)
    assert len(table) == len(rows)
    trained.clear()
    R.execute(sweep)
    assert trained == []  # nothing trains twice
    (out / "summary.json").unlink()
    assert R.main(["all", "--data", str(data), "--out", str(out), "--preset", "smoke", "--summarise"]) == 0
    assert trained == [] and (out / "summary.json").is_file()

    with open(out / "runs.csv") as f:
        csv_rows = list(csv.DictReader(f))
    assert len(csv_rows) == len(rows)
    first = csv_rows[0]
    assert {"figure", "task", "total", "n_grasp", "n_push", "n_poke", "fold", "seed", "preset", "ema", "code_version",
            "selected_iteration", "grasp_error", "grasp_balanced_error", "grasp_auc"} <= first.keys()
    assert first["code_version"].startswith("0.") and float(first["ema"]) == 0.0 and first["bn_refresh"] == "0"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["bn_refresh"] == 0  # the small net's recipe, resolved
    pts = summary["points"]
    assert len(pts) == len({(r["figure"], r["task"], r["total"], r["condition"]) for r in csv_rows})
    multi = next(p for p in pts if p["figure"] == "fig5" and p["condition"] != "task-specific")
    base = next(p for p in pts if p["figure"] == "fig5" and p["condition"] == "task-specific"
                and p["task"] == multi["task"] and p["total"] == multi["total"])
    assert multi["paired"]["per_fold"] == pytest.approx([multi["mean"] - base["mean"]])  # one fold
    other = "grasp_auc" if multi["task"] == "grasp" else "push_mse_m"
    value = {r["condition"]: float(r[other]) for r in csv_rows
             if (r["figure"], r["task"], r["total"]) == ("fig5", multi["task"], str(multi["total"]))}
    assert multi["paired_other"][other]["mean"] == pytest.approx(value[multi["condition"]] - value["task-specific"])
    assert multi["metric"] not in multi["paired_other"]
    assert any(v["claim"].startswith("replacing 50%") for v in summary["verdicts"])
    for f in ("fig5.png", "fig6.png", "fig7.png"):
        assert (out / f).stat().st_size > 10_000

    from pushgrasp.evaluate.mixes import main as mixes

    assert mixes(["--sweep", str(out), "--total", "32", "--episodes", "3"]) == 0
    report = json.loads((out / "closed-loop-32-shipped-test.json").read_text())
    assert set(report["conditions"]) == {"task-specific", "50% grasp + 50% push"}
    lead = report["conditions"]["50% grasp + 50% push"]["lead"]
    ts, mt = (report["conditions"][c]["success_rate"] for c in ("task-specific", "50% grasp + 50% push"))
    assert lead["difference"] == pytest.approx(mt - ts) and report["conditions"]["task-specific"]["trials"] == 3
    # another sweep's task-specific models on the same episodes: here the same models, so level
    assert mixes(["--sweep", str(out), "--total", "32", "--episodes", "3", "--also", str(out)]) == 0
    again = json.loads((out / "closed-loop-32-shipped-test.json").read_text())["conditions"]
    assert again["task-specific, sweep"]["per_fold"] == again["task-specific"]["per_fold"]
    assert again["task-specific, sweep"]["lead"]["difference"] == 0
    assert mixes(["--sweep", str(out), "--total", "32", "--episodes", "3", "--also", str(tmp_path)]) == 2
    assert mixes(["--sweep", str(out), "--total", "999", "--episodes", "3"]) == 2
    assert mixes(["--sweep", str(tmp_path), "--total", "32", "--episodes", "3"]) == 2  # no runs.csv


def test_sweeps_run_into_one_folder_are_summarised_together(data, tmp_path, capsys):
    out = tmp_path / "shared"
    common = ["--data", str(data), "--out", str(out), "--preset", "smoke"]
    assert R.main(["fig5", "--task", "grasp", *common]) == 0
    with open(out / "runs.csv") as f:
        fig5_rows = list(csv.DictReader(f))
    assert R.main(["fig6", "--task", "push", *common]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert {(p["figure"], p["task"]) for p in summary["points"]} == {("fig5", "grasp"), ("fig6", "push")}
    assert summary["headline"] == {"grasp": "grasp_error", "push": "push_mse"}
    with open(out / "runs.csv") as f:
        both = list(csv.DictReader(f))
    # the first sweep's rows unchanged beside the second's (the columns are both sweeps')
    assert [{k: r[k] for k in fig5_rows[0]} for r in both if r["figure"] == "fig5"] == fig5_rows
    assert len([r for r in both if r["figure"] == "fig6"]) == len(R.points("fig6", R.PRESETS["smoke"], ("push",)))
    assert (out / "fig5.png").is_file() and (out / "fig6.png").is_file()
    printed = capsys.readouterr().out
    assert "fig5.png, fig6.png" in printed and "| fig5 | grasp |" in printed
    record = json.loads((out / "sweep.json").read_text())["sweeps"]
    assert [(r["figures"], r["task"]) for r in record] == [(["fig5"], ["grasp"]), (["fig6"], ["push"])]
    assert R.main(["fig6", "--task", "push", *common]) == 0  # the same sweep again: recorded once
    assert len(json.loads((out / "sweep.json").read_text())["sweeps"]) == 2
    by_fig6 = (out / "summary.json").read_text()
    # --summarise of one figure writes the folder's whole summary, the same whichever sweep
    # asks, and trains nothing
    trained = len(list(out.glob("runs/*/metrics.json")))
    assert R.main(["fig5", "--task", "grasp", *common, "--summarise"]) == 0
    assert (out / "summary.json").read_text() == by_fig6
    # another setting's results cannot share the summary: refused by name, nothing trained or rewritten
    before = (out / "summary.json").read_text()
    capsys.readouterr()
    for other in (["--regime", "paper"], ["--bn-refresh", "3"], ["--budget", "2"]):
        assert R.main(["fig7", *common, *other]) == 2
        err = capsys.readouterr().err
        assert other[0] in err and "another --out" in err
        assert R.main(["fig7", *common, *other, "--plan"]) == 2
    # the same shards under another name are the same data; other shards are not
    alias = tmp_path / "alias"
    alias.symlink_to(data, target_is_directory=True)
    assert R.main(["fig5", "--task", "grasp", "--data", str(alias), "--out", str(out), "--preset", "smoke",
                   "--summarise"]) == 0
    assert (out / "summary.json").read_text() == before
    fewer = tmp_path / "fewer"
    fewer.mkdir()
    for shard in sorted(data.glob("*.h5"))[1:]:
        (fewer / shard.name).symlink_to(shard)
    assert R.main(["fig5", "--task", "grasp", "--data", str(fewer), "--out", str(out), "--preset", "smoke"]) == 2
    assert "other data" in capsys.readouterr().err
    assert len(list(out.glob("runs/*/metrics.json"))) == trained
    assert (out / "summary.json").read_text() == before
    assert len(json.loads((out / "sweep.json").read_text())["sweeps"]) == 2
    # a folder an earlier version wrote records its one sweep as a bare object, without its
    # shards: read as one entry, on the shards its folders hold now
    legacy = tmp_path / "legacy"
    assert R.main(["fig5", "--task", "grasp", "--data", str(data), "--out", str(legacy), "--preset", "smoke"]) == 0
    entry = json.loads((legacy / "sweep.json").read_text())["sweeps"][0]
    del entry["data_fingerprint"]
    (legacy / "sweep.json").write_text(json.dumps(entry))
    assert R.main(["fig6", "--task", "push", "--data", str(fewer), "--out", str(legacy), "--preset", "smoke",
                   "--plan"]) == 2
    assert R.main(["fig6", "--task", "push", "--data", str(data), "--out", str(legacy), "--preset", "smoke"]) == 0
    assert {p["figure"] for p in json.loads((legacy / "summary.json").read_text())["points"]} == {"fig5", "fig6"}
    assert len(json.loads((legacy / "sweep.json").read_text())["sweeps"]) == 2


def test_the_reported_iteration_is_the_validation_choice(data, tmp_path):
    from pushgrasp.learn.train import TrainConfig, run

    m = run(TrainConfig(data=(str(data),), out=str(tmp_path), n_grasp=24, n_push=20, iters=6, batch=8,
                        eval_every=1, val_share=0.3, val_max=50))
    with open(tmp_path / "metrics.csv") as f:
        log = list(csv.DictReader(f))
    for task, score, sign in (("grasp", "val_grasp_auc", -1), ("push", "val_push_mse", 1)):
        best = min(log, key=lambda r: sign * float(r[score]))  # the first best: ties keep the earlier
        chosen = m["selected"][task]
        assert chosen["iteration"] == int(best["iteration"])
        assert chosen[f"{task}_mse" if task == "push" else "grasp_error"] == pytest.approx(
            float(best[f"{task}_mse" if task == "push" else "grasp_error"]))
        assert (tmp_path / f"model-{task}.safetensors").is_file()
    assert m["val_counts"]["grasp"] > 0


def test_validation_objects_depend_on_the_object_alone():
    from pushgrasp.learn.train import held_out

    ids = np.array([f"proc_{i:04d}".encode() for i in range(400)])
    mask = held_out(ids, 0.1)
    assert 0.05 < mask.mean() < 0.15
    shuffled = np.random.default_rng(0).permutation(len(ids))
    np.testing.assert_array_equal(held_out(ids[shuffled], 0.1), mask[shuffled])
    repeated = np.repeat(ids[:50], 3)
    np.testing.assert_array_equal(held_out(repeated, 0.1), np.repeat(mask[:50], 3))  # all rows of an object
    assert not held_out(ids, 0.0).any()


def test_the_papers_class_regime():
    from pushgrasp.learn.train import rare_successes

    success = np.random.default_rng(1).random(4000) < 0.52
    keep = rare_successes(success, 0.075, 0)
    assert set(np.flatnonzero(~success)) <= set(keep)
    assert success[keep].mean() == pytest.approx(0.075, abs=0.002)
    np.testing.assert_array_equal(keep, rare_successes(success, 0.075, 0))
    assert not np.array_equal(keep, rare_successes(success, 0.075, 1))


def test_each_preset_carries_its_recipe(data, tmp_path):
    from pushgrasp.learn.train import RECIPES, TrainConfig

    cfg = TrainConfig(data=(str(data),), out=str(tmp_path), n_grasp=4)
    assert (cfg.lr, cfg.head_norm) == (RECIPES["small"]["lr"], RECIPES["small"]["head_norm"])
    cfg = TrainConfig(data=(str(data),), out=str(tmp_path), n_grasp=4, lr=0.0002, head_norm=False)
    assert (cfg.lr, cfg.head_norm) == (0.0002, False)
    with pytest.raises(ValueError, match="--lr"):
        TrainConfig(data=(str(data),), out=str(tmp_path), n_grasp=4, lr=-1.0)


def test_cpu_training_repeats_bit_for_bit(data, tmp_path):
    """Two runs with the same seed and thread count give the same weights and the same log. On
    one thread: with two, a rare first optimiser step differs (docs/results.md, "Runs that repeat")."""
    from safetensors.torch import load_file

    from pushgrasp.learn.train import TrainConfig, run

    for name in ("a", "b"):
        run(TrainConfig(data=(str(data),), out=str(tmp_path / name), n_grasp=24, n_push=20, n_poke=12, iters=12,
                        batch=8, eval_every=4, threads=1, device="cpu", seed=3, fold=1))
    a, b = (load_file(str(tmp_path / n / "model.safetensors")) for n in ("a", "b"))
    assert a.keys() == b.keys() and all(torch_equal(a[k], b[k]) for k in a)
    strip = [line.rsplit(",", 1)[0] for line in (tmp_path / "a" / "metrics.csv").read_text().splitlines()]
    assert strip == [line.rsplit(",", 1)[0] for line in (tmp_path / "b" / "metrics.csv").read_text().splitlines()]


def test_separate_processes_repeat_and_the_instruction_set_is_what_changes_the_bits(data, tmp_path):
    """Runs in separate processes repeat to the bit on one CPU, one thread each (with two, a
    rare first optimiser step differs: docs/results.md, "Runs that repeat"); capping the math
    libraries' kernels at AVX2 (as on an older CPU) gives other bits. The second half needs a
    CPU with AVX-512, where the cap changes which kernels run."""
    import subprocess

    import torch
    from safetensors.torch import load_file

    def train(name: str, env: dict) -> dict:
        subprocess.run([sys.executable, "-m", "pushgrasp.learn.train", "--data", str(data), "--out",
                        str(tmp_path / name), "--n-grasp", "24", "--n-push", "20", "--n-poke", "12", "--iters", "12",
                        "--batch", "8", "--eval-every", "4", "--threads", "1", "--device", "cpu", "--seed", "3",
                        "--fold", "1"], check=True, env=os.environ | env, capture_output=True)
        return load_file(str(tmp_path / name / "model.safetensors"))

    a, b = train("a", {}), train("b", {})
    assert all(torch_equal(a[k], b[k]) for k in a)
    config = json.loads((tmp_path / "a" / "config.json").read_text())
    assert config["cpu_capability"] == torch.backends.cpu.get_cpu_capability() and config["torch_threads"] == 1
    if not torch.backends.cpu.get_cpu_capability().startswith("AVX512"):
        pytest.skip("no AVX-512 here: capping the kernels at AVX2 would change nothing")
    avx2 = {"ONEDNN_MAX_CPU_ISA": "AVX2", "MKL_ENABLE_INSTRUCTIONS": "AVX2"}
    capped = train("avx2", avx2)
    assert not all(torch_equal(a[k], capped[k]) for k in a)


def torch_equal(x, y) -> bool:
    import torch

    return torch.equal(x, y)


def test_a_sweep_on_ray_trains_the_same_runs_as_locally(data, tmp_path):
    """Fig. 5's smoke runs as Ray tasks on a local instance of 2 CPUs, one torch thread each
    as locally: the same weights, to the bit, and the same table (but the seconds each took,
    and the push ceiling's last digits, which numpy's BLAS computes with however many threads
    the worker has)."""
    from safetensors.torch import load_file

    pytest.importorskip("ray")
    tables = {}
    for backend in ("local", "ray"):
        sweep = R.Sweep(figures=("fig5",), data=(str(data),), out=str(tmp_path / backend), preset="smoke",
                        threads=1, device="cpu", backend=backend, workers=2)
        tables[backend] = [{k: v for k, v in row.items() if k not in ("code_version", "seconds")}
                           for row in R.execute(sweep)]
    assert len(tables["local"]) == len(R.plan(sweep)) > 0
    for x, y in zip(tables["local"], tables["ray"], strict=True):
        assert x.keys() == y.keys()
        for k in x:
            assert x[k] == (pytest.approx(y[k], rel=1e-9, nan_ok=True) if isinstance(y[k], float) else y[k]), k
    for run in (tmp_path / "local" / "runs").iterdir():
        a, b = (load_file(str(tmp_path / where / "runs" / run.name / "model.safetensors")) for where in ("local", "ray"))
        assert a.keys() == b.keys() and all(torch_equal(a[k], b[k]) for k in a)


def _point(figure, task, total, condition, mean):
    p = {"figure": figure, "task": task, "total": total, "condition": condition, "mean": mean,
         "ci95": [mean - 0.04, mean + 0.04], "folds": [0, 1, 2], "metric": "push_mse" if task == "push" else "grasp_error"}
    if task == "push":
        p.update(push_mse_ceiling=0.39, push_mse_mean=0.98)
    return p


@pytest.mark.parametrize("totals", [(5000,), (1000, 2500, 5000, 10000)])
def test_legends_hide_no_marker_or_line(monkeypatch, tmp_path, totals):
    """In fig5 and fig6 no plotted point (means, error bars, the push references) lies under a
    legend: the push panel's training mean sits near the top, where an inside legend went."""
    from pushgrasp.learn import plots

    figures = []
    monkeypatch.setattr(plots, "_save", lambda plt, fig, path: figures.append(fig))
    points = []
    for task in ("grasp", "push"):
        for total in totals:
            points += [_point("fig5", task, total, "task-specific", 0.6), _point("fig5", task, total, "50% grasp + 50% push", 0.62)]
            points += [_point("fig6", task, total, f"r = {r}", 0.6 + 0.01 * i) for i, r in enumerate((0.25, 0.5, 0.75, 1.0))]
    summary = {"preset": "quick", "regime": "collected", "points": points}
    plots.fig5(summary, tmp_path / "fig5.png")
    plots.fig6(summary, tmp_path / "fig6.png")
    assert len(figures) == 2
    checked = 0
    for fig in figures:
        fig.canvas.draw()
        for ax in fig.axes:
            box = ax.get_legend().get_window_extent()
            for line in ax.lines:
                xy = line.get_transform().transform(line.get_xydata())
                assert box.count_contains(xy) == 0, (ax.get_title(), line.get_label())
                checked += len(xy)
    assert checked > 0


def test_push_references_differ_in_colour(monkeypatch, tmp_path):
    """At one total each push reference is a lone bar marker, so its line style never shows:
    the ceiling and the training mean must differ in colour to be told apart in the legend."""
    from matplotlib.colors import to_rgba

    from pushgrasp.learn import plots

    figures = []
    monkeypatch.setattr(plots, "_save", lambda plt, fig, path: figures.append(fig))
    points = [_point("fig5", "push", 5000, c, 0.6) for c in ("task-specific", "50% grasp + 50% push")]
    plots.fig5({"preset": "quick", "regime": "collected", "points": points}, tmp_path / "fig5.png")
    lines = {line.get_label(): line for line in figures[0].axes[0].lines}
    ceiling, mean = lines["ceiling: regression on true motion"], lines["training mean"]
    assert to_rgba(ceiling.get_color()) != to_rgba(mean.get_color())
