import re

from tests.helpers import benchmark_script


def test_sleep_share_counts_every_object_and_step(capsys):
    benchmark_script("sleep_share").main(["--split", "test", "--grasps", "3"])
    out = capsys.readouterr().out
    counts = [int(n) for n in re.findall(r"(?:drop|after any drop): (\d+)", out)]
    assert len(counts) == 3 and sum(counts) == 20, out  # the shipped set's 20 test objects, each counted once
    share, steps = re.search(r"asleep in (\d+)% of (\d+) physics steps", out).groups()
    assert int(steps) == 3 * 636  # three long-schedule grasps, every step counted
    assert 0 < int(share) < 100, out  # the object sleeps for part of each grasp, never the whole
