"""Each CLI end to end on a tiny budget, outputs reloaded and checked."""

import csv
import json

import numpy as np
import pytest

from pushgrasp.collect.cli import main as collect
from pushgrasp.evaluate.cli import EvalConfig
from pushgrasp.evaluate.cli import main as evaluate
from pushgrasp.evaluate.cli import run as evaluate_run
from pushgrasp.learn.train import TrainConfig
from pushgrasp.learn.train import main as train
from pushgrasp.learn.train import run as train_run


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    d = tmp_path_factory.mktemp("data")
    for task, n in (("grasp", 8), ("push", 6), ("poke", 6)):
        for split in ("train", "test"):
            assert collect(["--task", task, "--n", str(n), "--out", str(d), "--split", split,
                            "--workers", "1", "--shard-size", "4"]) == 0
    return d


@pytest.fixture(scope="module")
def run_dir(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    assert train(["--data", str(data), "--n-grasp", "6", "--n-push", "4", "--n-poke", "4", "--iters", "3",
                  "--batch", "8", "--eval-every", "2", "--out", str(out)]) == 0
    return out


def test_train_writes_run_folder(run_dir):
    m = json.loads((run_dir / "metrics.json").read_text())
    assert {"grasp_error", "push_mse", "push_mse_m", "poke_mse"} <= m.keys()
    assert 0 <= m["grasp_error"] <= 1
    assert m["train_counts"] == {"grasp": 6, "push": 4, "poke": 4}
    assert (run_dir / "model.safetensors").is_file()
    assert json.loads((run_dir / "config.json").read_text())["n_grasp"] == 6
    lines = (run_dir / "metrics.csv").read_text().splitlines()
    assert lines[0].startswith("iteration") and len(lines) == 3  # header, iteration 2, iteration 3


def test_train_count_above_available_is_an_error(data, tmp_path, capsys):
    assert train(["--data", str(data), "--n-grasp", "999", "--out", str(tmp_path)]) == 2
    assert "data hold" in capsys.readouterr().err


def test_train_folder_without_shards(tmp_path, capsys):
    assert train(["--data", str(tmp_path), "--n-push", "5", "--out", str(tmp_path / "r")]) == 2
    assert "no push-train" in capsys.readouterr().err


def test_task_specific_training(data, tmp_path):
    m = train_run(TrainConfig(data=(str(data),), out=str(tmp_path), n_grasp=6, iters=2, batch=4, eval_every=1))
    assert "grasp_error" in m and "push_mse" not in m


def test_evaluate_writes_results(run_dir, tmp_path):
    assert evaluate(["--checkpoint", str(run_dir), "--episodes", "2", "--out", str(tmp_path)]) == 0
    r = json.loads((tmp_path / "results.json").read_text())
    assert set(r["grasp"]) == {"model", "random", "heuristic"}
    assert r["grasp"]["model"]["trials"] == 2
    lo, hi = r["grasp"]["random"]["ci95"]
    assert lo <= r["grasp"]["random"]["success_rate"] <= hi
    paired = r["grasp"]["heuristic"]["paired_with_model"]
    assert paired["model_only"] + paired["baseline_only"] <= 2 and 0 < paired["p_value"] <= 1
    lo, hi = paired["ci95_by_object"]
    assert -1 <= lo <= paired["difference"] <= hi <= 1 and paired["objects"] >= 1
    assert set(r["push"]) >= {"model", "no push", "true action"}
    assert (tmp_path / "results.png").stat().st_size > 0 and (tmp_path / "episodes.csv").is_file()
    assert (tmp_path / "objects_grasp.png").stat().st_size > 0


def test_the_baselines_run_alone_without_a_checkpoint_as_they_run_beside_a_model(run_dir, tmp_path, capsys):
    alone = tmp_path / "alone"
    assert evaluate(["--task", "all", "--episodes", "3", "--out", str(alone)]) == 0
    r = json.loads((alone / "results.json").read_text())
    assert set(r) == {"grasp", "push"}  # no poke: that is the model's head alone
    assert set(r["grasp"]) == {"random", "heuristic"} and set(r["push"]) == {"no push", "random", "true action"}
    assert "paired_with_model" not in r["grasp"]["heuristic"]
    assert (alone / "results.png").stat().st_size > 0 and not (alone / "objects_grasp.png").exists()
    beside = tmp_path / "beside"
    evaluate_run(EvalConfig(checkpoint=str(run_dir), task="all", episodes=3, out=str(beside)))

    def rows(folder, policies):
        with open(folder / "episodes.csv", newline="") as f:
            return sorted((r["task"], r["episode"], r["policy"], r.get("success"), r.get("position_error_cm"))
                          for r in csv.DictReader(f) if r["policy"] in policies)

    names = {"random", "heuristic", "no push", "true action"}
    assert rows(alone, names) == rows(beside, names) and len(rows(alone, names)) == 6 + 9
    for argv, says in ((["--task", "poke", "--out", str(tmp_path / "p")], "needs --checkpoint"),
                       (["--task", "grasp"], "give --out"),
                       (["--task", "grasp", "--baselines", "", "--out", str(tmp_path / "n")], "nothing to evaluate"),
                       (["--out", str(tmp_path / "v"), "--veto", "0.3", "--axes"], "--axes, --veto")):
        assert evaluate(argv) == 2
        assert says in capsys.readouterr().err


def test_evaluation_is_deterministic(run_dir, tmp_path):
    cfg = dict(checkpoint=str(run_dir), task="grasp", episodes=3)
    a = evaluate_run(EvalConfig(**cfg, out=str(tmp_path / "a")))
    b = evaluate_run(EvalConfig(**cfg, out=str(tmp_path / "b")))
    assert a == b


def test_an_ensemble_evaluation_names_its_members_and_refuses_one_without_a_grasp_head(run_dir, data, tmp_path,
                                                                                     capsys):
    cfg = dict(checkpoint=str(run_dir), task="grasp", episodes=2, baselines=(), rollout_images=0)
    alone = evaluate_run(EvalConfig(**cfg, out=str(tmp_path / "a")))["grasp"]["model"]
    both = evaluate_run(EvalConfig(**cfg, ensemble=(str(run_dir),), out=str(tmp_path / "b")))["grasp"]["model"]
    assert alone["trials"] == both["trials"] == 2
    assert json.loads((tmp_path / "b" / "config.json").read_text())["ensemble"] == [str(run_dir)]
    from pushgrasp.evaluate.cli import _key

    assert _key(EvalConfig(**cfg)) != _key(EvalConfig(**cfg, ensemble=(str(run_dir),)))  # never resumed as the other
    train_run(TrainConfig(data=(str(data),), out=str(tmp_path / "p"), n_push=4, iters=1, batch=4))
    assert evaluate(["--checkpoint", str(run_dir), "--task", "grasp", "--episodes", "1", "--ensemble",
                     str(tmp_path / "p"), "--out", str(tmp_path / "c")]) == 2
    assert "--ensemble" in capsys.readouterr().err and not (tmp_path / "c" / "episodes.csv").exists()


def test_a_veto_evaluation_grasps_as_the_heuristic_or_as_the_model_alone(run_dir, tmp_path, capsys):
    """Each episode of a veto policy is the heuristic's grasp or the model's own, so at the two
    ends of the threshold its outcomes are the heuristic's and the model's, episode by episode."""
    from pushgrasp.evaluate.cli import _key

    cfg = dict(checkpoint=str(run_dir), task="grasp", episodes=4, baselines=("heuristic",), rollout_images=0)
    evaluate_run(EvalConfig(**cfg, out=str(tmp_path / "plain")))
    evaluate_run(EvalConfig(**cfg, veto=1e-12, out=str(tmp_path / "low")))
    evaluate_run(EvalConfig(**cfg, veto=1 - 1e-12, out=str(tmp_path / "high")))

    def grasps(folder, policy):  # episode -> (x, y, angle, success)
        with open(tmp_path / folder / "episodes.csv", newline="") as f:
            return {r["episode"]: (r["x"], r["y"], r["angle_index"], r["success"]) for r in csv.DictReader(f)
                    if r["policy"] == policy}

    heuristic, model = grasps("plain", "heuristic"), grasps("plain", "model")
    assert len(heuristic) == 4 and heuristic != model
    assert grasps("low", "model") == heuristic
    assert grasps("high", "model") == model
    assert _key(EvalConfig(**cfg)) != _key(EvalConfig(**cfg, veto=0.5))  # never resumed as the other
    assert evaluate(["--checkpoint", str(run_dir), "--task", "grasp", "--episodes", "1", "--veto", "1",
                     "--out", str(tmp_path / "bad")]) == 2
    assert "--veto" in capsys.readouterr().err and not (tmp_path / "bad").exists()


def test_a_near_axis_evaluation_grasps_at_the_heuristics_angle(run_dir, tmp_path, capsys):
    """With --near-axis 0 every grasp the model chooses closes across the short axis, as the
    heuristic's does in the same episode, wherever its point."""
    from pushgrasp.evaluate.cli import _key

    cfg = dict(checkpoint=str(run_dir), task="grasp", episodes=4, baselines=("heuristic",), rollout_images=0)
    evaluate_run(EvalConfig(**cfg, near_axis=0, out=str(tmp_path / "near")))
    with open(tmp_path / "near" / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    angle = {(r["episode"], r["policy"]): r["angle_index"] for r in rows}
    assert len(angle) == 8 and all(angle[e, "model"] == angle[e, "heuristic"] for e, _ in angle)
    assert _key(EvalConfig(**cfg)) != _key(EvalConfig(**cfg, near_axis=0)) != _key(EvalConfig(**cfg, near_axis=1))
    assert evaluate(["--checkpoint", str(run_dir), "--task", "grasp", "--episodes", "1", "--near-axis", "9",
                     "--out", str(tmp_path / "bad")]) == 2
    assert "--near-axis" in capsys.readouterr().err and not (tmp_path / "bad").exists()


def test_a_frame_drawn_at_rest_waits_only_for_a_moving_object(run_dir, tmp_path, capsys):
    """--still waits after the 0.2 s settle only while the object moves: on objects already at
    rest by then the episodes come out as without it, and the two are never resumed as one."""
    from pushgrasp.evaluate.cli import _key

    cfg = dict(checkpoint=str(run_dir), task="grasp", episodes=4, baselines=("heuristic",), rollout_images=0)
    rows = {}
    for name, still in (("now", 0.0), ("rest", 0.5)):
        evaluate_run(EvalConfig(**cfg, still=still, out=str(tmp_path / name)))
        with open(tmp_path / name / "episodes.csv", newline="") as f:
            rows[name] = list(csv.DictReader(f))
    from pushgrasp.assets.index import load_objects
    from pushgrasp.episodes.scene import observe
    from pushgrasp.evaluate.rollouts import EvalEpisodes

    eps, at_rest = EvalEpisodes(load_objects(None).split("test"), 0, "grasp"), {}
    for i in range(4):  # the settle's own test of rest, read at 0.2 s
        cell, rng = eps.get(i)
        observe(cell, rng)
        at_rest[str(i)] = cell.at_rest()
    assert len(rows["now"]) == 8 and 0 < sum(at_rest.values()) < 4  # these seeds have both kinds
    for now, rest in zip(rows["now"], rows["rest"], strict=True):
        assert int(now["moving"]) == (not at_rest[now["episode"]])  # each row says which frame moved
        if at_rest[now["episode"]]:
            assert rest == now
        else:  # the frame drawn later sees the object where it came to rest
            assert (rest["x"], rest["y"]) != (now["x"], now["y"])
    from pushgrasp.evaluate.report import format_table

    results = json.loads((tmp_path / "now" / "results.json").read_text())
    moved = 4 - sum(at_rest.values())
    for policy in ("model", "heuristic"):  # the same frames for every policy
        assert (results["grasp"][policy]["frames_moving"], results["grasp"][policy]["frames_counted"]) == (moved, 4)
    assert f"{moved} of 4 frames" in format_table(results)
    resumed = {p: {k: v for k, v in r.items() if not k.startswith("frames_")} for p, r in results["grasp"].items()}
    assert "frames" not in format_table({"grasp": resumed})  # rows of older versions do not say: no line
    assert _key(EvalConfig(**cfg)) != _key(EvalConfig(**cfg, still=0.5))
    assert _key(EvalConfig(**cfg)) == _key(EvalConfig(**cfg, still=0.0))  # evaluations of record resume
    assert evaluate(["--checkpoint", str(run_dir), "--task", "grasp", "--episodes", "1", "--still", "-1",
                     "--out", str(tmp_path / "bad")]) == 2
    assert "--still" in capsys.readouterr().err and not (tmp_path / "bad").exists()


def test_held_out_grasps_scores_the_rows_of_the_held_out_objects(data, run_dir):
    """benchmarks/held_out_grasps.py: as many rows as --val-share holds out of the folder, the
    share of them that held, and train-mtl's own figures on exactly those rows."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    from pushgrasp.dataset import schema as S
    from pushgrasp.dataset.reader import load_task
    from pushgrasp.learn.checkpoint import load
    from pushgrasp.learn.train import evaluate as figures
    from pushgrasp.learn.train import held_out

    share = 0.9
    d = load_task([data], "grasp", "train", [S.PATCH, S.ANGLE_INDEX, S.SUCCESS, S.OBJECT_ID])
    held = held_out(d[S.OBJECT_ID], share)
    assert 0 < held.sum() < len(held), "the fixture's objects give no split to check"
    net, norm = load(run_dir)
    rows = {"images": d[S.PATCH][held], "angle": d[S.ANGLE_INDEX][held].astype(np.int64),
            "success": d[S.SUCCESS][held].astype(np.float32)}
    want = figures(net, {"grasp": rows}, norm, "cpu")
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "held_out_grasps.py"
    r = subprocess.run([sys.executable, str(script), "--data", str(data), "--runs", str(run_dir),
                        "--val-share", str(share)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    m = re.search(r": (\d+) grasps, ([\d.]+)% held; error ([\d.]+)", r.stdout)
    assert m, r.stdout
    assert int(m[1]) == held.sum()
    assert float(m[2]) == pytest.approx(100 * rows["success"].mean(), abs=0.05)
    assert float(m[3]) == pytest.approx(want["grasp_error"], abs=5e-4)
    bad = subprocess.run([sys.executable, str(script), "--data", str(data), "--runs", str(run_dir),
                          "--val-share", "1"], capture_output=True, text=True)
    assert bad.returncode == 2 and "--val-share" in bad.stderr


def test_the_grasp_ceiling_tries_the_lost_scenes_and_a_grasp_it_found_holds_again(run_dir, tmp_path):
    """benchmarks/grasp_ceiling.py: every episode the first policy lost is tried on its own
    scene; a grasp it reports as held holds when run again on that scene; the ceiling is at
    least the listed policies' union; another episode count is refused."""
    import subprocess
    import sys
    from pathlib import Path

    from pushgrasp.assets.index import load_objects
    from pushgrasp.episodes.policies import GraspAction
    from pushgrasp.episodes.scene import observe
    from pushgrasp.episodes.tasks import execute_grasp
    from pushgrasp.evaluate.rollouts import EvalEpisodes

    episodes = 6
    evaluate_run(EvalConfig(checkpoint=str(run_dir), task="grasp", episodes=episodes, baselines=("random",),
                            out=str(tmp_path / "e"), rollout_images=0))
    with open(tmp_path / "e" / "episodes.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f)]
    random_lost = {int(r["episode"]) for r in rows if r["policy"] == "random" and r["success"] == "0"}
    assert random_lost, "the fixture's episodes give the search nothing to try"
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "grasp_ceiling.py"
    args = [sys.executable, str(script), f"{tmp_path / 'e'}:random", f"{tmp_path / 'e'}:model", "--tries", "2",
            "--until", "3", "--workers", "1", "--score", str(run_dir)]
    r = subprocess.run([*args, "--episodes", str(episodes), "--csv", str(tmp_path / "c.csv")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    with open(tmp_path / "c.csv", newline="") as f:
        tried = {int(t["episode"]): t for t in csv.DictReader(f)}
    assert set(tried) == random_lost
    eps = EvalEpisodes(load_objects(None).split("test"), 0, "grasp")
    for i, t in tried.items():
        held, n = int(t["held"]), int(t["tries"])
        assert 2 <= n <= 3 and 0 <= held <= n and (n == 2 or held <= 1)  # past --tries only while none held
        assert t["best_held_m0"] in ("0", "1")
        if held:
            cell, scene = eps.get(i)
            observe(cell, scene)
            again = GraspAction(np.array([float(t["x"]), float(t["y"])]), int(t["angle_index"]))
            assert execute_grasp(cell, again).success

    def line(name):
        return next(x for x in r.stdout.splitlines() if x.startswith(name))

    model_won = {int(x["episode"]) for x in rows if x["policy"] == "model" and x["success"] == "1"}
    lost_by_both = random_lost - model_won
    never = {i for i in lost_by_both if not int(tried[i]["held"])}
    assert f"{episodes - len(random_lost)} / {episodes}" in line(f"{tmp_path / 'e'}:random")
    assert f"{episodes - len(lost_by_both)} / {episodes}" in line("any listed policy")
    assert f"{episodes - len(never)} / {episodes}" in line("ceiling (some grasp held)")
    bad = subprocess.run([*args, "--episodes", str(episodes + 1)], capture_output=True, text=True)
    assert bad.returncode != 0 and "not episodes 0.." in bad.stderr


    # --repeat: the first policy's own grasp run again reproduces the evaluation's outcome,
    # on the episodes it lost and on those it won, and unmoved repeats repeat it
    won = sorted(set(range(episodes)) - random_lost)[:2]
    r = subprocess.run([*args[:-2], "--episodes", str(episodes), "--also-won", "2", "--repeat", "2", "--jitter", "0",
                        "--csv", str(tmp_path / "r.csv")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    searched = len(random_lost) + len(won)
    assert f"unmoved, the evaluation's outcome in {searched} of {searched}" in r.stdout
    with open(tmp_path / "r.csv", newline="") as f:
        again = {int(t["episode"]): t for t in csv.DictReader(f)}
    assert set(again) == random_lost | set(won)
    for i, t in again.items():
        assert int(t["unmoved"]) == int(i in won) and int(t["moved_held"]) == 2 * int(t["unmoved"])


def test_missing_head_is_named(data, tmp_path, capsys):
    train_run(TrainConfig(data=(str(data),), out=str(tmp_path / "g"), n_grasp=4, iters=1, batch=4))
    assert evaluate(["--checkpoint", str(tmp_path / "g"), "--task", "push", "--episodes", "1"]) == 2
    assert "no push head" in capsys.readouterr().err


def test_random_baseline_matches_collection_rate(run_dir, tmp_path):
    """Random grasps in evaluation succeed as often as random grasps in collection."""
    n = 40
    assert collect(["--task", "grasp", "--n", str(n), "--split", "test", "--out", str(tmp_path / "d"),
                    "--workers", "2"]) == 0
    col = json.loads((tmp_path / "d" / "summary-grasp-test.json").read_text())
    ev = evaluate_run(EvalConfig(checkpoint=str(run_dir), task="grasp", episodes=n, baselines=("random",),
                                 out=str(tmp_path / "e"), rollout_images=0))["grasp"]["random"]
    p1, p2 = col["success_rate"], ev["success_rate"]
    pooled = (p1 * col["written"] + p2 * n) / (col["written"] + n)
    se = np.sqrt(pooled * (1 - pooled) * (1 / col["written"] + 1 / n))
    assert abs(p1 - p2) <= 3 * se + 1e-9, (p1, p2)


def test_augmented_training_runs_every_head(data, tmp_path):
    m = train_run(TrainConfig(data=(str(data),), out=str(tmp_path), n_grasp=6, n_push=4, n_poke=4, iters=2,
                              batch=4, eval_every=1, augment=True))
    assert {"grasp_error", "grasp_auc", "push_mse", "poke_mse"} <= m.keys()
    assert json.loads((tmp_path / "config.json").read_text())["augment"] is True


def test_model_chosen_grasps(run_dir, data, tmp_path, capsys):
    """A second stage: collect lets a checkpoint choose each grasp; the same seeds give the
    same data, and the config records which weights chose them."""
    import h5py

    from pushgrasp.dataset.reader import load_task

    args = ["--task", "grasp", "--n", "4", "--workers", "1", "--model", str(run_dir)]
    assert collect([*args, "--out", str(tmp_path / "a")]) == 0
    assert collect([*args, "--out", str(tmp_path / "b")]) == 0
    a, b = load_task([tmp_path / "a"], "grasp", "train"), load_task([tmp_path / "b"], "grasp", "train")
    assert len(a["success"]) == 4
    np.testing.assert_array_equal(a["grasp_xy"], b["grasp_xy"])
    np.testing.assert_array_equal(a["angle_index"], b["angle_index"])
    random_rows = load_task([data], "grasp", "train")
    assert not np.array_equal(a["grasp_xy"], random_rows["grasp_xy"][:4])  # not the random policy's
    with h5py.File(next((tmp_path / "a").glob("grasp-train-*.h5")), "r") as f:
        assert len(json.loads(f.attrs["config"])["model"]) == 24
    assert collect(["--task", "push", "--n", "2", "--out", str(tmp_path / "c"), "--model", str(run_dir)]) == 2
    assert "does not apply" in capsys.readouterr().err
    assert collect([*args[:-1], str(tmp_path / "nothing"), "--out", str(tmp_path / "d")]) == 2
    assert "no checkpoint" in capsys.readouterr().err


def test_warmup_and_lr_drops_follow_the_schedule(data, tmp_path):
    """The lr column of metrics.csv (the rate for the next iteration) rises linearly over
    --warmup iterations and drops x0.1 every --lr-step, as StepLR would alone."""
    train_run(TrainConfig(data=(str(data),), out=str(tmp_path), n_grasp=6, iters=4, batch=4, eval_every=1,
                          lr=0.001, warmup=4, lr_step=3))
    lines = (tmp_path / "metrics.csv").read_text().splitlines()[1:]
    lrs = [float(line.split(",")[1]) for line in lines]
    np.testing.assert_allclose(lrs, [0.0005, 0.00075, 0.0001, 0.0001])


def test_bad_warmup_is_an_error(data, tmp_path, capsys):
    assert train(["--data", str(data), "--n-grasp", "4", "--warmup", "-1", "--out", str(tmp_path)]) == 2
    assert "--warmup" in capsys.readouterr().err


@pytest.mark.parametrize("keep", [False, True])
def test_push_misses_are_left_out_of_the_push_loss_unless_kept(data, tmp_path, keep):
    """Rows marked ``contact`` 0 (the push did not move the object) do not train or score the
    push head by default; ``--push-misses`` keeps them."""
    import shutil

    import h5py

    from pushgrasp.dataset import schema as S

    folder = tmp_path / "data"
    shutil.copytree(data, folder)
    marked = 0
    for path in sorted(folder.glob("push-*.h5")):
        with h5py.File(path, "a") as f:
            contact = f[S.CONTACT][()]
            contact[0] = 0  # the first push of every shard becomes a miss
            f[S.CONTACT][...] = contact
            marked += int(path.name.startswith("push-train")) * int((contact == 0).sum())
    m = train_run(TrainConfig(data=(str(folder),), out=str(tmp_path / "run"), n_push=6, iters=1, batch=4,
                              eval_every=1, push_misses=keep))
    assert m["train_counts"]["push"] == (6 if keep else 6 - marked)
    assert m["test_counts"]["push"] < 6 or keep
    assert {"push_mse_ceiling", "push_mse_mean"} <= m.keys()


def test_a_run_folder_of_another_config_is_refused_unless_overwritten(data, tmp_path, capsys):
    args = ["--data", str(data), "--n-grasp", "6", "--iters", "2", "--batch", "4", "--out", str(tmp_path)]
    assert train(args) == 0
    assert train([*args, "--lr", "1e6"]) == 2
    assert "holds a run of another configuration" in capsys.readouterr().err
    assert json.loads((tmp_path / "config.json").read_text())["lr"] == 0.002  # untouched
    assert train([*args, "--lr", "0.01", "--overwrite"]) == 0
    assert json.loads((tmp_path / "config.json").read_text())["lr"] == 0.01


def test_a_run_made_before_the_modality_existed_is_the_same_run(data, tmp_path, capsys):
    """A config.json without ``modality`` (every run before it was added) holds an RGB run."""
    args = ["--data", str(data), "--n-grasp", "6", "--iters", "2", "--batch", "4", "--out", str(tmp_path)]
    assert train(args) == 0
    config = json.loads((tmp_path / "config.json").read_text())
    del config["modality"]
    (tmp_path / "config.json").write_text(json.dumps(config))
    capsys.readouterr()
    assert train(args) == 0  # not refused as a run of another configuration
    assert "another configuration" not in capsys.readouterr().err
    assert json.loads((tmp_path / "config.json").read_text())["modality"] == "rgb"


def test_precision_auto_is_fp32_on_a_cpu_and_bf16_autocast_trains_there_too(data, tmp_path):
    import torch
    from safetensors.torch import load_file

    args = ["--data", str(data), "--n-grasp", "6", "--n-push", "4", "--n-poke", "4", "--iters", "3", "--batch", "8",
            "--eval-every", "3", "--threads", "1", "--device", "cpu"]
    runs = {"auto": [], "fp32": ["--precision", "fp32"], "bf16": ["--precision", "bf16"]}
    for name, extra in runs.items():
        assert train([*args, *extra, "--out", str(tmp_path / name)]) == 0
    w = {name: load_file(str(tmp_path / name / "model.safetensors")) for name in runs}
    assert all(torch.equal(w["auto"][k], w["fp32"][k]) for k in w["auto"])  # a CPU run is what it was
    assert not all(torch.equal(w["auto"][k], w["bf16"][k]) for k in w["auto"])  # the autocast ran
    assert {v.dtype for v in w["bf16"].values() if v.is_floating_point()} == {torch.float32}  # weights stay float32
    resolved = {n: json.loads((tmp_path / n / "config.json").read_text())["resolved_precision"] for n in runs}
    assert resolved == {"auto": "fp32", "fp32": "fp32", "bf16": "bf16"}


def _with_and_without(args: list[str], option: list[str], tmp_path) -> tuple[list[dict], list[dict]]:
    """metrics.csv rows of a run of ``args`` (in tmp_path/plain) and of the same run with
    ``option`` (tmp_path/with), after checking that every iteration's losses are the same."""
    assert train([*args, "--out", str(tmp_path / "plain")]) == 0
    assert train([*args, *option, "--out", str(tmp_path / "with")]) == 0
    plain, other = ([r for r in csv.DictReader(open(tmp_path / d / "metrics.csv"))] for d in ("plain", "with"))
    for a, b in zip(plain, other, strict=True):
        assert [a[k] for k in ("loss", "loss_grasp", "loss_push")] == [b[k] for k in ("loss", "loss_grasp", "loss_push")]
    return plain, other


def test_ema_evaluates_an_average_of_the_weights_and_leaves_training_as_it_was(data, tmp_path):
    """With --ema the losses of every iteration are those of the same run without it (training
    is unchanged); the figures and the saved weights are the average's."""
    from safetensors.numpy import load_file

    args = ["--data", str(data), "--n-grasp", "6", "--n-push", "4", "--iters", "6", "--batch", "4",
            "--eval-every", "2", "--threads", "1"]
    plain, ema = _with_and_without(args, ["--ema", "0.9"], tmp_path)
    assert [a["push_mse"] for a in plain] != [b["push_mse"] for b in ema]
    w = {d: load_file(str(tmp_path / d / "model.safetensors")) for d in ("plain", "with")}
    assert any(not np.array_equal(w["plain"][k], w["with"][k]) for k in w["plain"])
    assert json.loads((tmp_path / "with" / "config.json").read_text())["ema"] == 0.9


def test_weight_average_follows_its_ramped_decay():
    """The n-th update moves the average 1 - min(decay, (1 + n) / (10 + n)) of the way to the
    net; counters are copied; the net itself is not touched."""
    import torch

    from pushgrasp.learn.train import WeightAverage

    net = torch.nn.Sequential(torch.nn.Linear(2, 2), torch.nn.BatchNorm1d(2))
    start = net[0].weight.detach().clone()
    avg = WeightAverage(net, 0.5)
    expected = start.clone()
    for n, value in enumerate((1.0, 3.0, -2.0), start=1):
        with torch.no_grad():
            net[0].weight.fill_(value)
        net[1].num_batches_tracked.fill_(10 * n)
        avg.update(net)
        keep = min(0.5, (1 + n) / (10 + n))
        expected = keep * expected + (1 - keep) * value
        torch.testing.assert_close(avg.net[0].weight, expected)
        assert int(avg.net[1].num_batches_tracked) == 10 * n
    assert torch.equal(net[0].weight, torch.full((2, 2), -2.0))
    assert not any(p.requires_grad for p in avg.net.parameters()) and not avg.net.training


def test_bn_refresh_re_estimates_the_averages_and_leaves_training_as_it_was(data, tmp_path):
    """With --bn-refresh the losses of every iteration are those of the same run without it;
    the saved weights are the same, and the saved BatchNorm averages are those of the training
    rows themselves (one batch holding every row: conv1's mean over them)."""
    import torch
    from safetensors.torch import load_file

    from pushgrasp.learn.checkpoint import load
    from pushgrasp.learn.model import to_tensor
    from pushgrasp.learn.train import load_training_data

    args = ["--data", str(data), "--n-grasp", "6", "--n-push", "4", "--iters", "4", "--batch", "6",
            "--eval-every", "2", "--threads", "1"]
    plain, fresh = _with_and_without(args, ["--bn-refresh", "1"], tmp_path)
    assert [a["push_mse"] for a in plain] != [b["push_mse"] for b in fresh]
    w = {d: load_file(str(tmp_path / d / "model.safetensors")) for d in ("plain", "with")}
    for k in w["plain"]:
        if "running" not in k and "num_batches" not in k:
            assert torch.equal(w["plain"][k], w["with"][k]), k
    # the one refresh batch: all 6 grasp patches and both images of all 4 pushes, one tower pass
    cfg = TrainConfig(data=(str(data),), out="", n_grasp=6, n_push=4)
    train_rows, _, _ = load_training_data(cfg)
    images = np.concatenate([train_rows["grasp"]["images"], train_rows["push"]["begin"], train_rows["push"]["end"]])
    net, _ = load(tmp_path / "with")
    with torch.no_grad():
        conv1 = net.tower[0](to_tensor(images, "cpu"))
    torch.testing.assert_close(net.tower[1].running_mean, conv1.mean(dim=(0, 2, 3)), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(net.tower[1].running_var, conv1.var(dim=(0, 2, 3)), atol=1e-5, rtol=1e-4)
    assert json.loads((tmp_path / "with" / "config.json").read_text())["bn_refresh"] == 1
    assert train(["--data", str(data), "--n-grasp", "4", "--bn-refresh", "-1", "--out", str(tmp_path / "bad")]) == 2


def test_bad_ema_is_an_error(data, tmp_path, capsys):
    assert train(["--data", str(data), "--n-grasp", "4", "--ema", "1", "--out", str(tmp_path)]) == 2
    assert "--ema" in capsys.readouterr().err


def test_a_diverging_run_ends_in_an_error_line_and_leaves_no_model(data, tmp_path, capsys):
    assert train(["--data", str(data), "--n-grasp", "6", "--iters", "50", "--batch", "4", "--lr", "1e12",
                  "--optimizer", "adam", "--out", str(tmp_path)]) == 2
    assert "the loss became" in capsys.readouterr().err
    assert not (tmp_path / "model.safetensors").exists() and not (tmp_path / "metrics.json").exists()


def test_out_naming_a_file_is_an_error(data, tmp_path, capsys):
    (tmp_path / "f").write_text("")
    assert train(["--data", str(data), "--n-grasp", "4", "--out", str(tmp_path / "f")]) == 2
    assert "is a file" in capsys.readouterr().err


@pytest.mark.parametrize("content", [b"not a checkpoint at all", b"\x08\x00\x00\x00\x00\x00\x00\x00{}"])
def test_a_broken_checkpoint_is_named(data, tmp_path, capsys, content):
    (tmp_path / "model.safetensors").write_bytes(content)
    assert evaluate(["--checkpoint", str(tmp_path), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "model.safetensors is not a train-mtl checkpoint" in err and "Traceback" not in err
    assert collect(["--task", "grasp", "--n", "2", "--out", str(tmp_path / "d"), "--model", str(tmp_path)]) == 2
    assert "not a train-mtl checkpoint" in capsys.readouterr().err


@pytest.mark.parametrize("average", [[], ["--ema", "0.9"]], ids=["weights", "ema"])
def test_a_killed_run_resumes_to_the_same_weights(data, tmp_path, average):
    """SIGKILL after a saved state, then the same command: the weights (or their average) and
    the validation choices equal those of a run never interrupted."""
    import signal
    import subprocess
    import sys
    import time

    from safetensors.numpy import load_file

    args = ["--data", str(data), "--n-grasp", "4", "--n-push", "3", "--n-poke", "3", "--iters", "400",
            "--batch", "4", "--eval-every", "5", "--val-share", "0.3", "--threads", "1", *average]
    assert train([*args, "--out", str(tmp_path / "whole")]) == 0
    cut = tmp_path / "cut"
    proc = subprocess.Popen([sys.executable, "-m", "pushgrasp.learn.train", *args, "--out", str(cut)],
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while not (cut / "state.pt").exists() and time.time() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (cut / "metrics.json").exists(), "the run finished before it was killed: give it more iterations"
    assert train([*args, "--out", str(cut)]) == 0
    a, b = load_file(str(tmp_path / "whole" / "model.safetensors")), load_file(str(cut / "model.safetensors"))
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    ma, mb = (json.loads((d / "metrics.json").read_text()) for d in (tmp_path / "whole", cut))
    assert ma["selected"] == mb["selected"] and ma["grasp_error"] == mb["grasp_error"]
    assert not (cut / "state.pt").exists()
    rows = (cut / "metrics.csv").read_text().splitlines()[1:]
    assert [r.split(",")[0] for r in rows] == [str(i) for i in range(5, 401, 5)]


def test_a_killed_evaluation_resumes_to_the_same_figures(run_dir, tmp_path):
    """On one thread, in processes of their own: with two, a model's scores do not always repeat
    in their last bits under load (docs/results.md, "Runs that repeat")."""
    import signal
    import subprocess
    import sys
    import time

    args = ["--checkpoint", str(run_dir), "--task", "grasp", "--episodes", "30", "--rollout-images", "1",
            "--threads", "1"]
    subprocess.run([sys.executable, "-m", "pushgrasp.evaluate.cli", *args, "--out", str(tmp_path / "whole")],
                   check=True, capture_output=True)
    cut = tmp_path / "cut"
    proc = subprocess.Popen([sys.executable, "-m", "pushgrasp.evaluate.cli", *args, "--out", str(cut)],
                            stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    progress = cut / ".progress-grasp.jsonl"
    deadline = time.time() + 120
    while (not progress.exists() or len(progress.read_text().splitlines()) < 5) and time.time() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (cut / "results.json").exists()
    subprocess.run([sys.executable, "-m", "pushgrasp.evaluate.cli", *args, "--out", str(cut)], check=True,
                   capture_output=True)
    assert json.loads((cut / "results.json").read_text()) == json.loads((tmp_path / "whole/results.json").read_text())
    assert (cut / "episodes.csv").read_text() == (tmp_path / "whole/episodes.csv").read_text()
    assert not progress.exists()


def test_an_unreachable_grasp_fails_its_episode_and_the_evaluation_goes_on(run_dir, tmp_path, monkeypatch):
    from pushgrasp.episodes.scene import Discard
    from pushgrasp.evaluate import rollouts

    real, calls = rollouts.execute_grasp, []

    def sometimes_unreachable(cell, action):
        calls.append(1)
        if len(calls) % 3 == 2:  # the random baseline's grasp of every episode
            raise Discard("target unreachable")
        return real(cell, action)

    monkeypatch.setattr(rollouts, "execute_grasp", sometimes_unreachable)
    r = evaluate_run(EvalConfig(checkpoint=str(run_dir), task="grasp", episodes=3, out=str(tmp_path)))
    assert r["grasp"]["random"]["trials"] == 3 and r["grasp"]["random"]["successes"] == 0
    assert "target unreachable" in (tmp_path / "episodes.csv").read_text()


def test_training_reads_only_the_fields_it_trains_on(tmp_path, monkeypatch):
    """The full frames of --save-images stay on disk: train-mtl asks the reader for its fields."""
    from pushgrasp.dataset import reader
    from pushgrasp.dataset import schema as S

    for split in ("train", "test"):
        assert collect(["--task", "grasp", "--n", "4", "--out", str(tmp_path / "d"), "--split", split,
                        "--workers", "1", "--save-images"]) == 0
    asked, real = [], reader._read
    monkeypatch.setattr(reader, "_read", lambda folders, task, split, fields: asked.append(fields)
                        or real(folders, task, split, fields))
    train_run(TrainConfig(data=(str(tmp_path / "d"),), out=str(tmp_path / "r"), n_grasp=3, iters=1, batch=2))
    assert asked and all(f and S.FULL_IMAGE not in f and S.PATCH in f for f in asked)
