"""--backend ray on a local Ray instance of 2 workers: the same shards and evaluations as the
local backend, when a worker dies mid-shard and when the driver dies and is run again."""

import csv
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from pushgrasp.collect.cli import CollectConfig, main, run  # noqa: E402
from pushgrasp.dataset.reader import load_task  # noqa: E402
from pushgrasp.dataset.schema import EPISODE_INDEX  # noqa: E402

N, SHARD = 12, 2
ARGS = ["--task", "grasp", "--n", str(N), "--shard-size", str(SHARD)]


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    run(CollectConfig(task="grasp", n=N, out=str(out), workers=1, shard_size=SHARD))
    return load_task([out], "grasp", "train")


def _same(a: dict, folder: Path) -> None:
    b = load_task([folder], "grasp", "train")
    assert set(a) == set(b)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert len(set(b[EPISODE_INDEX].tolist())) == len(b[EPISODE_INDEX])  # no episode twice
    assert len(list(folder.glob("grasp-train-*.h5"))) == N // SHARD
    assert not list(folder.glob(".*.tmp"))


def _ray_workers_running(name: str) -> list[int]:
    """Pids of the processes Ray runs a task of function ``name`` in (its process title)."""
    pids = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if cmdline.read_bytes().startswith(f"ray::{name}".encode()):
                pids.append(int(cmdline.parent.name))
        except OSError:
            continue
    return pids


def test_a_worker_killed_mid_shard_is_retried_to_the_same_shards(local, tmp_path):
    killed = []

    def kill_one_worker():
        deadline = time.time() + 120
        while not killed and time.time() < deadline:
            pids = _ray_workers_running("_task")
            if pids and list(tmp_path.glob("grasp-train-*.h5")):  # mid-run: a shard done, others under way
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
            time.sleep(0.05)

    killer = threading.Thread(target=kill_one_worker)
    killer.start()
    summary = run(CollectConfig(task="grasp", n=N, out=str(tmp_path), workers=2, shard_size=SHARD, backend="ray"))
    killer.join()
    assert killed, "no Ray worker was running a shard to kill"
    assert summary["backend"] == "ray" and summary["shards"] == N // SHARD
    _same(local, tmp_path)


def test_a_driver_killed_and_run_again_finishes_without_duplicates(local, tmp_path):
    cmd = [sys.executable, "-m", "pushgrasp.collect.cli", *ARGS, "--out", str(tmp_path), "--backend", "ray",
           "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 180
    while not list(tmp_path.glob("grasp-train-*.h5")) and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = len(list(tmp_path.glob("grasp-train-*.h5")))
    assert 1 <= finished < N // SHARD
    assert main([*ARGS, "--out", str(tmp_path), "--backend", "ray", "--workers", "2"]) == 0
    _same(local, tmp_path)


def test_evaluation_on_ray_matches_local(tmp_path):
    from pushgrasp.evaluate.cli import EvalConfig
    from pushgrasp.evaluate.cli import run as evaluate
    from pushgrasp.learn.train import TrainConfig
    from pushgrasp.learn.train import run as train

    data = tmp_path / "data"
    for task in ("grasp", "push", "poke"):
        run(CollectConfig(task=task, n=6, out=str(data), workers=1, shard_size=3))
    train(TrainConfig(data=(str(data),), out=str(tmp_path / "run"), n_grasp=5, n_push=4, n_poke=4, iters=2,
                      batch=4, eval_every=2, val_share=0.0))
    common = dict(checkpoint=str(tmp_path / "run"), episodes=4, rollout_images=1, split="train")
    a = evaluate(EvalConfig(**common, out=str(tmp_path / "local")))
    b = evaluate(EvalConfig(**common, out=str(tmp_path / "ray"), backend="ray", workers=2))
    assert a == b
    rows = [list(csv.DictReader(open(tmp_path / where / "episodes.csv"))) for where in ("local", "ray")]
    assert len(rows[0]) == len(rows[1]) > 0
    for x, y in zip(*rows, strict=True):
        # one torch thread per Ray worker against the local process's several: the model's
        # probabilities agree to float32 rounding, every choice and outcome exactly
        px, py = x.pop("model_probability"), y.pop("model_probability")
        assert x == y
        assert (px == py == "") or abs(float(px) - float(py)) < 1e-5


def test_ray_is_refused_where_it_cannot_run():
    with pytest.raises(ValueError, match="--address names a Ray cluster"):
        CollectConfig(task="grasp", n=2, address="auto")
    with pytest.raises(ValueError, match="--backend must be one of"):
        CollectConfig(task="grasp", n=2, backend="slurm")
