"""Where a command's independent jobs run: in this process, in local processes, or as Ray tasks.

    >>> for result in run_jobs(run_shard, jobs, workers=2, backend="ray", init=setup, initargs=(...)):
    ...     record(result)

A job is a picklable argument to ``fn``, a function importable by name on every worker (a
module-level function of the installed package). ``init(*initargs)`` prepares a worker's
process once (objects, workcells, a policy); jobs then reuse it. Results come back in the
order jobs finish. Each job must be idempotent (its output a function of its argument alone,
written by write-then-rename): Ray runs a job again when the worker running it dies
(``RETRIES`` times), and a driver that is run again after dying submits the unfinished jobs
again; neither may lose or duplicate anything, and every command built on this module makes
its jobs so.

Ray is the optional ``cluster`` extra (``pip install .[cluster]``). ``--address`` joins a
running cluster (``auto``, ``ray://HOST:10001`` or ``HOST:6379``); without it the driver
starts a local instance of ``workers`` CPUs and stops it at the end. On a cluster every node
must have the package installed at the same version, and the folders the jobs read and write
(object set, data, run folders) must lie at the same path on every node (docs/scaling.md).
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import multiprocessing
import os
import sys
from collections.abc import Callable, Iterable, Iterator

BACKENDS = ("local", "ray")
RETRIES = 3  # times Ray runs a job again whose worker died (not when the job itself raised)


def check(backend: str, address: str | None) -> None:
    """Raise ValueError for a backend this install cannot run, before anything starts."""
    if backend not in BACKENDS:
        raise ValueError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if address is not None and backend != "ray":
        raise ValueError("--address names a Ray cluster; use it with --backend ray")
    if backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise ValueError("--backend ray needs Ray: pip install 'pushgrasp[cluster]'") from None


def run_jobs(fn: Callable, jobs: Iterable, workers: int = 1, backend: str = "local", address: str | None = None,
             init: Callable | None = None, initargs: tuple = (), resources: dict | None = None) -> Iterator:
    """``fn(job)`` for every job, yielded as each finishes. ``local``: in this process when
    ``workers`` is 1, else in a pool of ``workers`` spawned processes. ``ray``: one task per job;
    ``resources`` is what each task asks of a node (default one CPU; ``{"num_gpus": 1}`` for a
    GPU job)."""
    jobs = list(jobs)
    check(backend, address)
    if not jobs:
        return
    fn, init = _importable(fn), _importable(init)
    if backend == "ray":
        yield from _ray(fn, jobs, workers, address, init, initargs, resources or {"num_cpus": 1})
    elif workers == 1:
        if init is not None:
            init(*initargs)
        for job in jobs:
            yield fn(job)
    else:
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(workers, initializer=_start, initargs=(init, initargs)) as pool:
            yield from pool.imap_unordered(functools.partial(_pool_job, fn), jobs)
            # let the workers exit on their own: the pool's exit terminates them, which leaves
            # the semaphores they made (tqdm's lock) for the resource tracker to warn about
            pool.close()
            pool.join()


_START_ERROR: list = []  # in a pool worker: what its init raised, if it raised


def _start(init: Callable | None, initargs: tuple) -> None:
    """A pool worker's initializer: ``init(*initargs)``, keeping what it raises for the worker's
    jobs. An initializer that raises would make the pool start another worker in its place,
    without end, and the command would hang printing the same traceback."""
    if init is None:
        return
    try:
        init(*initargs)
    except Exception as error:
        _START_ERROR.append(error)


def _pool_job(fn: Callable, job):
    """``fn(job)`` in a pool worker, or the error that kept the worker from starting: raised in
    the driver by the pool, which then stops."""
    if _START_ERROR:
        raise _START_ERROR[0]
    return fn(job)


def _importable(fn: Callable | None) -> Callable | None:
    """``fn`` by its module's import name when the command runs as ``python -m MODULE``: a
    function of ``__main__`` would travel to workers by value, each with its own copy of the
    module's globals, and what ``init`` prepared would not be where the job looks."""
    if fn is None or fn.__module__ != "__main__":
        return fn
    spec = getattr(sys.modules["__main__"], "__spec__", None)
    if spec is None:
        return fn
    return getattr(importlib.import_module(spec.name), fn.__name__)


# ------------------------------------------------------------------ Ray
_PREPARED: dict = {}  # in a Ray worker: the (init, initargs) this process was last prepared with


def _task(fn: Callable, init: Callable | None, initargs: tuple, job):
    """What a Ray worker runs for a job: prepare the process (once per init and arguments), then
    the job. Rendering is headless, as in every command's own process."""
    from pushgrasp import headless

    headless()
    if init is not None and _PREPARED.get("init") != (init, initargs):
        init(*initargs)
        _PREPARED["init"] = (init, initargs)
    return fn(job)


def job_resources(backend: str, device: str, threads: int) -> dict | None:
    """What one training job asks of a Ray node: a GPU for ``--device cuda``, and for ``auto``
    when the cluster has GPUs; else ``threads`` CPUs (one when 0). None for the local backend.
    Call with the Ray connection open."""
    if backend != "ray":
        return None
    import ray

    gpus = ray.cluster_resources().get("GPU", 0) if device == "auto" else int(device.startswith("cuda"))
    return {"num_gpus": 1} if gpus else {"num_cpus": max(1, threads)}


@contextlib.contextmanager
def connection(backend: str, workers: int = 1, address: str | None = None):
    """Hold one Ray connection for several ``run_jobs`` calls (a command's tasks one after
    another) instead of starting one per call; nothing for the local backend."""
    if backend != "ray":
        yield
        return
    import ray

    if ray.is_initialized():
        yield
        return
    _connect(workers, address)
    try:
        yield
    finally:
        ray.shutdown()


def _connect(workers: int, address: str | None) -> None:
    import ray

    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    if address is None:
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    else:
        ray.init(address=address, log_to_driver=False, logging_level="ERROR")


def _ray(fn, jobs, workers, address, init, initargs, resources) -> Iterator:
    import ray

    with connection("ray", workers, address):
        task = ray.remote(max_retries=RETRIES, retry_exceptions=False, **resources)(_task)
        pending = [task.remote(fn, init, initargs, job) for job in jobs]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
