"""The local process pool of pushgrasp.backends."""

import subprocess
import sys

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
