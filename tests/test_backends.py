"""The local process pool of pushgrasp.backends."""

import subprocess
import sys
from pathlib import Path

from pushgrasp.backends import run_jobs


def test_a_pool_returns_every_job_once():
    assert sorted(run_jobs(abs, [-3, 1, -2, 4], workers=2)) == [1, 2, 3, 4]


def test_a_worker_that_cannot_start_stops_the_command_with_its_error():
    # Every worker's init fails (no such folder). In a separate process with a time limit, since
    # the failure this guards against is a pool that starts new workers forever.
    code = ("import os; from pushgrasp.backends import run_jobs; "
            "list(run_jobs(abs, [1, 2, 3], workers=2, init=os.chdir, initargs=('no-such-folder-here',)))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode != 0
    assert "FileNotFoundError" in done.stderr and "no-such-folder-here" in done.stderr
    assert done.stderr.count("Traceback (most recent call last)") <= 2  # the worker's traceback and the driver's, not one per restart


def test_a_pool_lets_its_workers_exit_so_nothing_warns_of_leaked_semaphores():
    # a worker killed at the pool's exit leaves its semaphores (tqdm's lock, in every command's
    # workers) to the resource tracker, which warns once the command ends
    # (three pools in one command: one killed pool is reported only about half the time)
    code = ("from pushgrasp.backends import run_jobs; from tests.helpers import job_with_a_bar; "
            "print([sorted(run_jobs(job_with_a_bar, [1, 2, 3, 4], workers=2)) for _ in range(3)])")
    root = Path(__file__).resolve().parent.parent
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=root)
    assert done.returncode == 0 and done.stdout.strip() == str([[1, 2, 3, 4]] * 3)
    assert "leaked semaphore" not in done.stderr, done.stderr
