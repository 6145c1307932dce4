import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from pushgrasp.collect.cli import CollectConfig, main, run
from pushgrasp.dataset import schema as S
from pushgrasp.dataset.reader import DatasetError, load_task


def _collect(tmp_path, task, n=4, **kw):
    cfg = CollectConfig(task=task, n=n, out=str(tmp_path), workers=kw.pop("workers", 1), shard_size=kw.pop("shard_size", 2), **kw)
    return run(cfg)


@pytest.mark.parametrize("task", S.TASKS)
def test_small_run_fields(tmp_path, task):
    summary = _collect(tmp_path, task)
    assert summary["written"] + sum(summary["discarded"].values()) == 4
    d = load_task([tmp_path], task, "train")
    n = len(d[S.OBJECT_ID])
    assert n == summary["written"] > 0
    # no --save-images: every required field and the object's velocity at the frame, no other
    assert set(d) == set(S.required(task)) | {S.OBJECT_VELOCITY}
    for key, field in (S.required(task) | {S.OBJECT_VELOCITY: S.FIELDS[task][S.OBJECT_VELOCITY]}).items():
        assert d[key].shape[0] == n and d[key].ndim == 1 + len(field.shape)
        assert all(s is None or s == got for s, got in zip(field.shape, d[key].shape[1:], strict=False))
        assert d[key].dtype.kind == "S" if field.dtype == "S" else d[key].dtype == np.dtype(field.dtype), key
    with h5py.File(next(tmp_path.glob(f"{task}-train-*.h5"))) as f:
        assert f.attrs["task"] == task and f.attrs["format_version"] == S.FORMAT_VERSION
    if task == "grasp":
        assert d[S.PATCH].dtype == np.uint8 and d[S.SUCCESS].dtype == np.uint8
        assert set(np.unique(d[S.SUCCESS])) <= {0, 1}
        assert d[S.ANGLE_INDEX].min() >= 0 and d[S.ANGLE_INDEX].max() <= 17
    if task == "push":
        assert d[S.ACTION].dtype == np.float32
        assert np.abs(d[S.ACTION][:, :4]).max() <= 0.23
        assert ((d[S.ACTION][:, 4] >= 0.005) & (d[S.ACTION][:, 4] <= 0.03)).all()
    if task == "poke":
        assert d[S.FORCE].shape[1] == 50
        assert (d[S.FORCE] >= 0).all()
    assert json.loads((tmp_path / f"summary-{task}-train.json").read_text())["written"] == n
    with h5py.File(next(tmp_path.glob(f"{task}-train-*.h5"))) as f:
        shard = json.loads(f.attrs["stats"])
    assert shard["physics_steps"] > 0 and summary["physics_steps_per_episode"] > 0
    import mujoco  # loaded by now (the collection ran here), headless

    assert summary["mujoco"] == mujoco.__version__


def test_same_data_whatever_the_workers(tmp_path):
    _collect(tmp_path / "one", "grasp", n=6, workers=1)
    _collect(tmp_path / "two", "grasp", n=6, workers=2)
    a, b = load_task([tmp_path / "one"], "grasp", "train"), load_task([tmp_path / "two"], "grasp", "train")
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_killed_run_resumes_to_the_same_data(tmp_path):
    args = ["--task", "grasp", "--n", "10", "--shard-size", "2", "--workers", "1"]
    _collect(tmp_path / "whole", "grasp", n=10)
    env = os.environ | {"PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "pushgrasp.collect.cli", *args, "--out", str(tmp_path / "cut")], env=env)
    deadline = time.time() + 120
    while not list((tmp_path / "cut").glob("grasp-train-*.h5")) and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = list((tmp_path / "cut").glob("grasp-train-*.h5"))
    assert 1 <= len(finished) < 5
    for p in finished:  # whatever is under a final name is complete
        with h5py.File(p) as f:
            assert f.attrs["complete"]
    assert main([*args, "--out", str(tmp_path / "cut")]) == 0
    a, b = load_task([tmp_path / "whole"], "grasp", "train"), load_task([tmp_path / "cut"], "grasp", "train")
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_other_config_is_refused(tmp_path):
    _collect(tmp_path, "grasp", n=2)
    with pytest.raises(ValueError, match="another config"):
        _collect(tmp_path, "grasp", n=2, seed=5)
    summary = _collect(tmp_path, "grasp", n=2, seed=5, overwrite=True)
    assert summary["written"] + sum(summary["discarded"].values()) == 2


def test_a_second_writer_is_refused_while_the_first_holds_the_folder(tmp_path, capsys):
    import fcntl

    tmp_path.mkdir(exist_ok=True)
    with open(tmp_path / ".collect.lock", "w") as held:  # as a running collect holds it
        fcntl.flock(held, fcntl.LOCK_EX)
        held.write("pid 4242")
        held.flush()
        assert main(["--task", "grasp", "--n", "2", "--out", str(tmp_path), "--workers", "1"]) == 2
        assert "being written by another collect (pid 4242)" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.h5"))
    assert main(["--task", "grasp", "--n", "2", "--out", str(tmp_path), "--workers", "1"]) == 0  # released


def test_the_same_folder_spelled_otherwise_resumes(tmp_path, monkeypatch):
    first = _collect(tmp_path / "k", "grasp", n=4)
    monkeypatch.chdir(tmp_path)
    summary = run(CollectConfig(task="grasp", n=4, out="k/", workers=1, shard_size=2))
    assert summary["shards_resumed"] == 2
    # the data's figures survive a run that had nothing left to do; its speed is of nothing run
    for key in ("written", "success_rate", "physics_steps_per_episode"):
        assert summary[key] == first[key], key
    assert summary["episodes_per_second"] is None and summary["physics_seconds"] == 0


def test_a_larger_n_extends_to_the_same_data_as_asking_for_it_at_once(tmp_path):
    _collect(tmp_path / "whole", "grasp", n=9)
    _collect(tmp_path / "grown", "grasp", n=5)  # its last shard holds one episode of two
    summary = _collect(tmp_path / "grown", "grasp", n=9)
    assert summary["shards_resumed"] == 2 and summary["shards"] == 5
    a, b = load_task([tmp_path / "whole"], "grasp", "train"), load_task([tmp_path / "grown"], "grasp", "train")
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    with pytest.raises(ValueError, match="beyond --n 4 .*at least --n 10"):
        _collect(tmp_path / "grown", "grasp", n=4)
    assert _collect(tmp_path / "grown", "grasp", n=4, overwrite=True)["shards"] == 2
    assert len(list((tmp_path / "grown").glob("grasp-train-*.h5"))) == 2


def test_shards_of_another_config_are_refused_without_the_run_record(tmp_path):
    _collect(tmp_path, "grasp", n=4, seed=5)
    (tmp_path / "collect-grasp-train.json").unlink()
    with pytest.raises(ValueError, match="grasp-train-00000.h5 holds grasp/train data made with another config"):
        _collect(tmp_path, "grasp", n=4, seed=7)


def test_a_shard_shorter_than_it_says_is_collected_again(tmp_path):
    _collect(tmp_path, "grasp", n=4)
    whole = load_task([tmp_path], "grasp", "train")
    with h5py.File(tmp_path / "grasp-train-00001.h5", "a") as f:  # a write that went wrong
        data = f[S.SUCCESS][()]
        del f[S.SUCCESS]
        f[S.SUCCESS] = data[:1]
    assert _collect(tmp_path, "grasp", n=4)["shards_resumed"] == 1
    again = load_task([tmp_path], "grasp", "train")
    for key in whole:
        np.testing.assert_array_equal(whole[key], again[key], err_msg=key)


@pytest.mark.parametrize("argv, message", [
    (["--task", "grasp", "--n", "0"], "--n must be at least 1"),
    (["--task", "lift", "--n", "3"], "unknown task"),
    (["--task", "grasp", "--n", "3", "--out", "/proc/forbidden"], "cannot write"),
    (["--task", "grasp", "--n", "3", "--keep-workcells", "0"], "--keep-workcells must be at least 1"),
])
def test_bad_input_exits_nonzero(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_object_folder_without_index(tmp_path, capsys):
    assert main(["--task", "grasp", "--n", "2", "--objects", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "objects.json" in capsys.readouterr().err


def test_grasp_labels_match_known_outcomes(box):
    """A grasp at a pose known to succeed is labelled 1; in empty space, 0."""
    from pushgrasp.envs.primitives import grasp
    from pushgrasp.envs.workcell import Workcell

    cell = Workcell(box)
    cell.reset(np.random.default_rng(0), pose=(0.0, 0.0, 0.0))
    assert int(grasp(cell, 0.0, 0.0, 0.0).success) == 1
    cell.reset(np.random.default_rng(0), pose=(0.0, 0.0, 0.0))
    assert int(grasp(cell, 0.12, 0.12, 0.0).success) == 0


def test_loader_names_foreign_and_truncated_files(tmp_path):
    with h5py.File(tmp_path / "grasp-train-00000.h5", "w") as f:
        f.attrs["task"] = "grasp"
        f.attrs["format_version"] = 3
    with pytest.raises(DatasetError, match="format_version 3"):
        load_task([tmp_path], "grasp", "train")
    (tmp_path / "grasp-train-00000.h5").write_bytes(b"\x89HDF\r\n")
    with pytest.raises(DatasetError, match="cannot be read"):
        load_task([tmp_path], "grasp", "train")


def _rewrite_as_version_1(folder, task: str) -> None:
    """Make the folder's shards of ``task`` look like version 1 (attribute and fields)."""
    for path in folder.glob(f"{task}-train-*.h5"):
        with h5py.File(path, "a") as f:
            f.attrs["format_version"] = 1
            for key in (S.MATERIAL, S.OBJECT_EXTENT):
                del f[key]


@pytest.mark.parametrize("task", ["push", "poke"])
def test_version_1_push_and_poke_shards_name_the_command_that_recollects_them(tmp_path, task):
    run(CollectConfig(task=task, n=2, out=str(tmp_path), workers=1, shard_size=2))
    _rewrite_as_version_1(tmp_path, task)
    with pytest.raises(DatasetError, match=f"format_version 1.*collect --task {task} --n N --out .* --overwrite"):
        load_task([tmp_path], task, "train")


def test_version_1_grasp_shards_still_read(tmp_path):
    """Grasp fields and their meaning did not change in version 2."""
    run(CollectConfig(task="grasp", n=2, out=str(tmp_path), workers=1, shard_size=2))
    _rewrite_as_version_1(tmp_path, "grasp")
    d = load_task([tmp_path], "grasp", "train")
    assert len(d[S.SUCCESS]) == 2 and S.MATERIAL not in d


def test_pushes_aimed_at_a_flat_object_move_it(tmp_path):
    """An 8 mm plate: the fingers pass below its top (z under PUSH_TOP of its seen height), and
    nearly every sampled push moves it; before, most pushes passed over flat objects."""
    from pushgrasp.envs.workcell import Workcell
    from pushgrasp.episodes.policies import make
    from pushgrasp.episodes.tasks import push_episode
    from tests.helpers import box_object

    cell = Workcell(box_object(tmp_path, size=(0.06, 0.04, 0.008), material="wood"))
    rows = [push_episode(cell, np.random.default_rng([seed, 3]), make("push", "random")) for seed in range(10)]
    assert all(r[S.ACTION][4] < 0.008 for r in rows)
    assert sum(int(r[S.CONTACT]) for r in rows) >= 8


def test_writer_refuses_rows_off_the_contract(tmp_path):
    from pushgrasp.dataset.writer import RowError, ShardWriter

    _collect(tmp_path / "d", "grasp", n=2)
    row = {k: v[0] for k, v in load_task([tmp_path / "d"], "grasp", "train").items()}
    w = ShardWriter(tmp_path, "grasp", "train", 0, {})
    w.add(row)
    with pytest.raises(RowError, match="undeclared field"):
        w.add(row | {"graps_xy": row[S.GRASP_XY]})
    with pytest.raises(RowError, match="lacks the field"):
        w.add({k: v for k, v in row.items() if k != S.SUCCESS})
    with pytest.raises(RowError, match="'success' has dtype float64"):
        w.add(row | {S.SUCCESS: 1.0})
    with pytest.raises(RowError, match="'patch' has shape"):
        w.add(row | {S.PATCH: row[S.PATCH][:32]})
    with pytest.raises(RowError, match="one set of fields"):
        w.add(row | {S.FULL_IMAGE: np.zeros((256, 256, 3), np.uint8)})
    assert w.finalize().name == "grasp-train-00000.h5"
    assert len(load_task([tmp_path], "grasp", "train")[S.SUCCESS]) == 1


def test_dataset_format_doc_names_every_declared_field():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "dataset-format.md").read_text()
    for task, fields in S.FIELDS.items():
        for key in fields:
            assert f"`{key}`" in doc, (task, key)


def test_ctrl_c_ends_in_one_line_and_the_run_resumes(tmp_path):
    args = [sys.executable, "-m", "pushgrasp.collect.cli", "--task", "grasp", "--n", "40", "--shard-size", "2",
            "--workers", "2", "--out", str(tmp_path)]
    # SIGINT as an interactive shell leaves it (a shell runs background jobs with it ignored)
    proc = subprocess.Popen(args, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while not list(tmp_path.glob("grasp-train-*.h5")) and time.time() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal sends it: to the driver and its workers
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted; the finished shards are kept" in err
    assert main(["--task", "grasp", "--n", "40", "--shard-size", "2", "--workers", "1", "--out", str(tmp_path)]) == 0


def test_an_object_that_does_not_compile_is_named(tmp_path, box, capsys):
    import dataclasses
    import shutil

    from pushgrasp.envs.workcell import Workcell

    bad = dataclasses.replace(box, object_id="lopsided", fullinertia=(1e-4, 1e-4, 1e-4, 5e-4, 0.0, 0.0))
    with pytest.raises(ValueError, match="object lopsided .*does not compile.*inertia"):
        Workcell(bad)
    shutil.copytree(box.visual.parent, tmp_path / "m")
    (tmp_path / "objects.json").write_text("{ not json")
    assert main(["--task", "grasp", "--n", "2", "--objects", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "objects.json is not a readable object index" in capsys.readouterr().err


def test_a_bounded_workcell_cache_changes_no_data(tmp_path):
    """Workcells beyond the bound (--keep-workcells) are closed and built again when their object
    comes back; the summary counts the builds."""
    kept = _collect(tmp_path / "kept", "grasp", n=12, shard_size=12)
    rebuilt = _collect(tmp_path / "rebuilt", "grasp", n=12, shard_size=12, keep_workcells=1)
    a, b = load_task([tmp_path / "kept"], "grasp", "train"), load_task([tmp_path / "rebuilt"], "grasp", "train")
    objects = a[S.OBJECT_ID]
    assert len(set(objects)) > 3  # the objects change from episode to episode
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert kept["written"] == 12  # no discarded episode: every object met is in the rows, in episode order
    assert kept["workcells_built"] == len(set(objects))
    assert rebuilt["workcells_built"] == 1 + int(np.sum(objects[1:] != objects[:-1])) > kept["workcells_built"]


def test_a_full_disk_ends_in_an_error_line(tmp_path, monkeypatch, capsys):
    import errno

    from pushgrasp.dataset import writer

    def full(self):
        raise OSError(errno.ENOSPC, "No space left on device", str(self.path))

    monkeypatch.setattr(writer.ShardWriter, "finalize", full)
    assert main(["--task", "grasp", "--n", "2", "--out", str(tmp_path), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "error: No space left on device" in err and "grasp-train-00000.h5" in err and "Traceback" not in err


def test_a_push_shard_without_a_field_training_needs_is_named(tmp_path):
    _collect(tmp_path, "push", n=2)
    with h5py.File(next(tmp_path.glob("push-train-*.h5")), "a") as f:
        del f[S.WINDOW_CENTER]
    with pytest.raises(DatasetError, match="lacks the field 'window_center'"):
        load_task([tmp_path], "push", "train")


def test_the_short_grasp_schedule_takes_fewer_steps_and_is_recorded(tmp_path):
    long = _collect(tmp_path / "long", "grasp", n=6)
    short = _collect(tmp_path / "short", "grasp", n=6, schedule="short")
    assert short["physics_steps_per_episode"] < long["physics_steps_per_episode"]
    assert "schedule" not in long["config"] and short["config"]["schedule"] == "short"
    with pytest.raises(ValueError, match="another config"):  # the same folder, another schedule
        _collect(tmp_path / "long", "grasp", n=6, schedule="short")
    with pytest.raises(ValueError, match="does not apply to --task push"):
        CollectConfig(task="push", n=2, schedule="short")


@pytest.mark.parametrize("task", ["grasp", "push"])
def test_sleeping_is_recorded_and_keeps_the_episodes(tmp_path, task):
    awake = _collect(tmp_path / "awake", task)
    asleep = _collect(tmp_path / "asleep", task, sleep=True)
    assert "sleep" not in awake["config"] and asleep["config"]["sleep"] is True
    steps = asleep["physics_steps_per_episode"], awake["physics_steps_per_episode"]  # cheaper steps, not fewer
    if task == "grasp":  # the long schedule's phases are fixed
        assert steps[0] == steps[1]
    else:  # a push's plan comes from the frame, which a sleeping object may leave a hair apart
        assert steps[0] == pytest.approx(steps[1], rel=0.05)
    a, b = (load_task([tmp_path / name], task, "train") for name in ("awake", "asleep"))
    assert list(b[S.EPISODE_INDEX]) == list(a[S.EPISODE_INDEX]) and list(b[S.OBJECT_ID]) == list(a[S.OBJECT_ID])
    with h5py.File(next((tmp_path / "asleep").glob(f"{task}-train-*.h5")), "r") as f:
        assert "sleep_tolerance" in json.loads(f.attrs[S.ATTR_INPUTS])
    with pytest.raises(ValueError, match=r"'sleep': \(False, True\)"):  # the same folder, sleeping on
        _collect(tmp_path / "awake", task, sleep=True)
    with pytest.raises(ValueError, match=r"'sleep': \(True, False\)"):  # and off, a field the new config leaves out
        _collect(tmp_path / "asleep", task)


def test_near_heuristic_grasps_meet_the_random_scenes_and_are_recorded(tmp_path):
    """--policy draws only the grasp: the same scenes as random grasps, other grasps, recorded in
    the config, so a folder of one is never resumed into with the other."""
    random = _collect(tmp_path / "random", "grasp", n=6)
    near = _collect(tmp_path / "near", "grasp", n=6, policy="near-heuristic")
    assert "policy" not in random["config"] and near["config"]["policy"] == "near-heuristic"
    a, b = (load_task([tmp_path / d], "grasp", "train") for d in ("random", "near"))
    for key in (S.OBJECT_ID, S.EPISODE_SEED, S.OBJECT_POSE):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert not np.array_equal(a[S.GRASP_XY], b[S.GRASP_XY])
    with pytest.raises(ValueError, match="another config"):
        _collect(tmp_path / "random", "grasp", n=6, policy="near-heuristic")


@pytest.mark.parametrize("kw, message", [
    ({"task": "push", "policy": "near-heuristic"}, "does not apply to --task push"),
    ({"task": "grasp", "policy": "best"}, "--policy must be one of random, heuristic, near-heuristic"),
    ({"task": "grasp", "policy": "model"}, "give it without --policy"),
    ({"task": "grasp", "policy": "heuristic", "model": "run"}, "give it without --policy"),
])
def test_bad_policies_are_refused(kw, message):
    with pytest.raises(ValueError, match=message):
        CollectConfig(n=2, **kw)


@pytest.mark.parametrize("task", S.TASKS)
def test_random_appearance_changes_the_images_and_nothing_else(tmp_path, task):
    """--appearance random draws its looks from a stream of their own: the same episodes, every
    field to the bit but the images, which differ; and the choice is recorded."""
    fixed = _collect(tmp_path / "fixed", task, n=4)
    drawn = _collect(tmp_path / "random", task, n=4, appearance="random")
    a, b = load_task([tmp_path / "fixed"], task, "train"), load_task([tmp_path / "random"], task, "train")
    images = set(S.IMAGE_FIELDS[task])
    assert set(a) == set(b) and len(a[S.OBJECT_ID]) > 0
    for key in set(a) - images:
        assert np.array_equal(a[key], b[key]), key
    for key in images:
        assert all(not np.array_equal(x, y) for x, y in zip(a[key], b[key], strict=True)), key
    assert "appearance" not in fixed["config"] and drawn["config"]["appearance"] == "random"


def test_the_fixed_look_comes_back_to_the_bit(box):
    from pushgrasp.envs.appearance import FIXED, draw_appearance
    from pushgrasp.envs.workcell import Workcell

    cell = Workcell(box)
    frames = []
    for look in (None, draw_appearance(np.random.default_rng(3), box.material), FIXED):
        if look is not None:  # the first frame: the look the workcell was built with
            cell.set_appearance(look)
        cell.reset(np.random.default_rng(0), pose=(0.0, 0.0, 0.0))
        frames.append(cell.render_rgb())
    assert not np.array_equal(frames[0], frames[1]) and np.array_equal(frames[0], frames[2])
    with pytest.raises(ValueError, match="--appearance must be one of"):
        CollectConfig(task="grasp", n=1, appearance="sunset")


def test_a_worker_keeps_every_workcell_of_a_set_larger_than_the_fixed_bound(tmp_path, monkeypatch):
    """With no --keep-workcells a worker's bound covers the split's objects (memory allowing), so
    on a set of more than 256 training objects no workcell is built twice; --keep-workcells wins."""
    from pushgrasp.assets.index import SHIPPED as source
    from pushgrasp.collect import cli
    from pushgrasp.envs.workcell import CACHED_WORKCELLS

    pages = {"SC_PAGE_SIZE": 4096, "SC_PHYS_PAGES": 24 * 2**30 // 4096}  # a 24 GiB machine, whatever runs this
    monkeypatch.setattr(os, "sysconf", lambda name: pages[name])
    index = json.loads((source / "objects.json").read_text())
    train = [o for o in index["objects"] if o["split"] == "train"]
    n = CACHED_WORKCELLS + 44
    (tmp_path / "meshes").symlink_to(source / "meshes")
    index["objects"] = [dict(train[k % len(train)], object_id=f"wide_{k:04d}") for k in range(n)]
    (tmp_path / "objects.json").write_text(json.dumps(index))
    cli._init_worker(str(tmp_path), "train", "grasp", processes=2)
    assert len(cli._WORKER["objects"]) == n and cli._WORKER["cells"].size == n
    cli._init_worker(str(tmp_path), "train", "grasp", keep_workcells=5, processes=2)
    assert cli._WORKER["cells"].size == 5


def test_summary_line_names_each_discard_reason_once():
    from pushgrasp.collect.cli import _discarded
    assert _discarded({}) == "0"
    assert _discarded({"no contact": 1, "diverged": 2}) == "3 (diverged 2, no contact 1)"


def test_rows_record_the_objects_velocity_and_still_waits_only_for_moving_ones(tmp_path, capsys):
    """Each row holds the object's velocity as its frame was drawn and the summary counts the
    frames of objects still moving; --still draws those later, at rest, and leaves the episodes
    of objects already at rest as they were."""
    from pushgrasp.envs.workcell import moving

    n = 34  # seed 0's grasp episode 33 drops proc_0093, which still rolls 0.2 s after the drop
    runs = {}
    for name, still in (("now", 0.0), ("rest", 0.5)):
        summary = _collect(tmp_path / name, "grasp", n=n, shard_size=17, still=still)
        d = load_task([tmp_path / name], "grasp", "train")
        runs[name] = d, moving(d[S.OBJECT_VELOCITY])
        assert summary["frames_moving"] == runs[name][1].sum() and summary["frames_counted"] == summary["written"]
    (now, moved), (rest, moved_rest) = runs["now"], runs["rest"]
    assert np.array_equal(now[S.EPISODE_INDEX], rest[S.EPISODE_INDEX])
    at = int(np.flatnonzero(now[S.EPISODE_INDEX] == 33)[0])
    assert now[S.OBJECT_ID][at] == b"proc_0093" and moved[at] and not moved_rest[at]
    assert np.linalg.norm(rest[S.OBJECT_VELOCITY][at, :3]) < np.linalg.norm(now[S.OBJECT_VELOCITY][at, :3])
    for key in (S.PATCH, S.SUCCESS, S.OBJECT_POSE, S.GRASP_XY):  # at rest at 0.2 s: the same episode
        assert np.array_equal(now[key][~moved], rest[key][~moved]), key
    assert not np.array_equal(now[S.OBJECT_POSE][at], rest[S.OBJECT_POSE][at])
    shard = json.loads(h5py.File(next((tmp_path / "now").glob("grasp-train-*.h5"))).attrs["stats"])
    assert "frames_moving" in shard
    config = json.loads((tmp_path / "rest" / "collect-grasp-train.json").read_text())
    assert config.get("still") == 0.5 and "still" not in json.loads(
        (tmp_path / "now" / "collect-grasp-train.json").read_text())  # earlier folders resume
    for args, why in ((["--task", "poke", "--still", "0.5"], "always waits"), (["--task", "grasp", "--still", "-1"], "--still")):
        assert main([*args, "--n", "2", "--out", str(tmp_path / "bad")]) == 2
        assert why in capsys.readouterr().err and not (tmp_path / "bad").exists()


def test_a_field_some_shards_lack_is_left_out_or_refused_when_asked_for(tmp_path):
    """Shards of one folder made before and after an optional field joined the format: read
    whole, every array has one row per episode; asked for by name, the field is refused."""
    from pushgrasp.dataset.reader import DatasetError

    _collect(tmp_path, "grasp", n=4, shard_size=2)
    first = sorted(tmp_path.glob("grasp-train-*.h5"))[0]
    with h5py.File(first, "a") as f:
        del f[S.OBJECT_VELOCITY]
    d = load_task([tmp_path], "grasp", "train")
    assert S.OBJECT_VELOCITY not in d and {len(v) for v in d.values()} == {4}
    with pytest.raises(DatasetError, match="1 of the 2 grasp/train shards hold the field 'object_velocity'"):
        load_task([tmp_path], "grasp", "train", [S.SUCCESS, S.OBJECT_VELOCITY])
    assert len(load_task([tmp_path], "grasp", "train", [S.SUCCESS])[S.SUCCESS]) == 4
