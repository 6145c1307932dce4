"""train-mtl on several processes: the same gradient as one process on the same global batch."""

import json
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import torch

from pushgrasp.learn import distributed
from pushgrasp.learn.model import MultiTaskNet

TASKS = ("grasp", "push", "poke")
GLOBAL = 8  # examples per task in the global batch


def _batch(ranks: distributed.Ranks, order: np.ndarray | None = None) -> dict:
    """The global batch (its examples in ``order`` when given), this rank's share of it."""
    rng = np.random.default_rng(0)
    order = np.arange(GLOBAL) if order is None else order

    def images():
        return torch.as_tensor(ranks.share(rng.integers(0, 256, (GLOBAL, 64, 64, 3), dtype=np.uint8)[order]))

    def floats(*shape):
        return torch.as_tensor(ranks.share(rng.normal(size=(GLOBAL, *shape)).astype(np.float32)[order]))

    return {"grasp": {"images": images(), "angle": torch.as_tensor(ranks.share(rng.integers(0, 18, GLOBAL)[order])),
                      "success": torch.as_tensor(ranks.share(rng.integers(0, 2, GLOBAL).astype(np.float32)[order]))},
            "push": {"begin": images(), "end": images(), "target": floats(5)},
            "poke": {"images": images(), "target": floats(2)}}


def _gradients(ranks: distributed.Ranks, order: np.ndarray | None = None) -> dict:
    torch.manual_seed(0)
    net = MultiTaskNet("small", TASKS, head_norm=True)
    for m in net.modules():
        if isinstance(m, torch.nn.Dropout):
            m.p = 0.0  # dropout masks are per rank by design; the rest must agree
    if ranks.world > 1:
        distributed.global_batchnorm(net)
    loss_of = distributed.loss_module(net, "cpu", ranks)
    sum(loss_of(_batch(ranks, order)).values()).backward()
    return {k: p.grad.clone() for k, p in net.named_parameters()}


def _threads() -> list[str]:
    """The names of this process's threads that Python did not start (the C++ libraries' own)."""
    python = {t.native_id for t in threading.enumerate()}
    return sorted(Path(f"/proc/self/task/{t}/comm").read_text().strip()
                  for t in os.listdir("/proc/self/task") if int(t) not in python)


def _join(rank: int, world: int, port: int) -> None:
    os.environ.update(RANK=str(rank), WORLD_SIZE=str(world), MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)


def _rank(rank: int, world: int, port: int, out: str) -> None:
    _join(rank, world, port)
    ranks = distributed.setup(use_cuda=False)
    grads = _gradients(ranks)
    if ranks.main:
        torch.save(grads, out)
    distributed.close(ranks)


def _training_rank(rank: int, world: int, port: int, data: str, out: str, n_grasp: int) -> None:
    """train-mtl on this rank; in OUT.RANK its exit status and the threads before it, once it
    joined the process group, and after it returned."""
    from pushgrasp.learn.train import main

    _join(rank, world, port)
    before, joined = _threads(), []
    join = distributed.setup

    def setup(use_cuda: bool) -> distributed.Ranks:
        ranks = join(use_cuda)
        joined.extend(_threads())
        return ranks

    distributed.setup = setup
    rc = main(["--data", data, "--out", out, "--n-grasp", str(n_grasp), "--iters", "2", "--batch", "8",
               "--eval-every", "2", "--threads", "1"])
    Path(f"{out}.{rank}").write_text(json.dumps([rc, before, joined, _threads()]))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_give_one_process_gradient(tmp_path):
    """To float rounding: as close as one process comes to itself when the same global batch is
    merely put in another order. (Behind BatchNorm the first layers' weight gradients are sums
    that cancel almost to zero, so rounding moves them by up to 1e-3 of their size.)"""
    out = tmp_path / "grads.pt"
    torch.multiprocessing.spawn(_rank, args=(2, _free_port(), str(out)), nprocs=2)
    two = torch.load(out)
    one = _gradients(distributed.Ranks())
    reordered = _gradients(distributed.Ranks(), order=np.random.default_rng(5).permutation(GLOBAL))
    assert two.keys() == one.keys()
    for k in one:
        rounding = float((reordered[k] - one[k]).abs().max())
        scale = float(one[k].abs().max())
        assert float((two[k] - one[k]).abs().max()) <= 2 * rounding + 1e-5 * scale + 1e-8, k


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    from pushgrasp.collect.cli import main as collect

    d = tmp_path_factory.mktemp("data")
    for split in ("train", "test"):
        assert collect(["--task", "grasp", "--n", "12", "--out", str(d), "--split", split, "--workers", "1"]) == 0
    return d


def test_torchrun_trains_and_rank_0_writes_a_checkpoint_one_process_loads(data, tmp_path):
    from pushgrasp.learn import checkpoint

    out, logs = tmp_path / "run", tmp_path / "logs"
    # Each rank's output is also kept in its own file, with Python's stack dumped on a fatal
    # signal, so that a rank that dies says where, not only torchrun's report of it.
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
           "--log-dir", str(logs), "--tee", "3",
           "-m", "pushgrasp.learn.train", "--data", str(data), "--n-grasp", "8", "--iters", "4", "--batch", "8",
           "--eval-every", "2", "--threads", "1", "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300,
                          env=os.environ | {"PYTHONFAULTHANDLER": "1"})
    ranks = "\n".join(f"--- {f.relative_to(logs)}\n{f.read_text()[-3000:]}" for f in sorted(logs.rglob("stderr.log")))
    assert done.returncode == 0, f"{done.stderr[-2000:]}\n{ranks}"
    assert done.stdout.count("train-mtl: 4 iterations") == 1  # rank 0 reports, once
    net, _ = checkpoint.load(out)
    assert net.tasks == ("grasp",)
    assert json.loads((out / "metrics.json").read_text())["iterations"] == 4
    assert len((out / "metrics.csv").read_text().splitlines()) == 3  # header, iterations 2 and 4


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads a process's threads from Linux's /proc")
@pytest.mark.parametrize("n_grasp, status", [(8, 0), (10**6, 2)], ids=["trained", "refused"])
def test_a_rank_ends_the_process_groups_threads_before_it_exits(data, tmp_path, n_grasp, status):
    """After train-mtl, trained or stopped by an error once it joined the group (more grasps
    asked for than the data hold), a rank runs no thread beside Python's that it did not run
    before: none of the process group's (gloo's, the store's) may be left for the
    interpreter's shutdown, where one made a rank abort now and then ("terminate called
    without an active exception")."""
    out = tmp_path / "run"
    torch.multiprocessing.spawn(_training_rank, args=(2, _free_port(), str(data), str(out), n_grasp), nprocs=2)
    for rank in (0, 1):
        rc, before, joined, after = json.loads(Path(f"{out}.{rank}").read_text())
        assert rc == status, rank
        assert len(joined) > len(before), (rank, before, joined)  # the group's threads can be seen
        assert after == before, (rank, before, after)


def test_a_batch_that_does_not_split_is_refused(data, tmp_path, monkeypatch):
    from pushgrasp.learn.train import TrainConfig, run

    monkeypatch.setattr(distributed, "setup", lambda use_cuda: distributed.Ranks(0, 3, 0))
    with pytest.raises(ValueError, match="--batch 8 does not split into 3 equal shares"):
        run(TrainConfig(data=(str(data),), out=str(tmp_path), n_grasp=4, batch=8, iters=1))


def test_an_error_names_the_rank_only_under_torchrun(monkeypatch, capsys):
    from pushgrasp.learn import train

    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("RANK", "1")
    train._error("no data")
    assert capsys.readouterr().err == "train-mtl: error (rank 1 of 2): no data\n"
    monkeypatch.delenv("WORLD_SIZE")
    train._error("no data")
    assert capsys.readouterr().err == "train-mtl: error: no data\n"
