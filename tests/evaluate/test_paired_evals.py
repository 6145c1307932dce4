"""benchmarks/paired_evals.py: one pair of evaluations, and several pooled."""

import csv
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "paired_evals.py"


def _evaluation(folder: Path, successes: list[int], objects: list[str]) -> str:
    folder.mkdir()
    with open(folder / "episodes.csv", "w", newline="") as f:
        w = csv.DictWriter(f, ["episode", "object_id", "policy", "success", "task"])
        w.writeheader()
        for i, (s, o) in enumerate(zip(successes, objects, strict=True)):
            w.writerow({"episode": i, "object_id": o, "policy": "model", "success": s, "task": "grasp"})
            w.writerow({"episode": i, "object_id": o, "policy": "heuristic", "success": 1, "task": "grasp"})
    return f"{folder}:model"


def _two_pairs(tmp_path: Path) -> list[str]:
    """Two pairs on objects a, a, b, b: 3 of 4 against 1 of 4, and 2 of 4 against 2 of 4."""
    objects = ["a", "a", "b", "b"]
    return [_evaluation(tmp_path / name, s, objects) for name, s in
            (("a1", [1, 1, 1, 0]), ("b1", [1, 0, 0, 0]), ("a2", [1, 1, 0, 0]), ("b2", [1, 1, 0, 0]))]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True)


def test_pairs_are_reported_and_pooled(tmp_path):
    a1, b1, a2, b2 = _two_pairs(tmp_path)
    r = _run(a1, b1, a2, b2)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[2].startswith("lead of the first: +50.0 points")  # 3 of 4 against 1 of 4
    assert lines[5].startswith("lead of the first: +0.0 points")
    assert lines[6] == "pooled over the 2 pairs:"
    assert lines[7].startswith("first of each pair: 5 of 8") and lines[8].startswith("second of each pair: 3 of 8")
    assert "+25.0 points" in lines[9] and "over 2 objects; McNemar 2 won, 0 lost" in lines[9]


def test_an_odd_count_or_other_episodes_is_refused(tmp_path):
    a = _evaluation(tmp_path / "a", [1, 0], ["x", "y"])
    b = _evaluation(tmp_path / "b", [1, 0], ["x", "z"])  # episode 1 drew another object
    r = _run(a, b, a)
    assert r.returncode != 0 and "expected pairs" in r.stderr
    r = _run(a, b)
    assert r.returncode != 0 and "not the same seeded episodes" in r.stderr


def test_named_groups_are_pooled_apart_and_drawn(tmp_path):
    a1, b1, a2, b2 = _two_pairs(tmp_path)
    picture = tmp_path / "leads.png"
    r = _run("--plot", str(picture), "first=", a1, b1, a2, b2, "second=", b1, a1)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert out.index("== first") < out.index("pooled over the 2 pairs") < out.index("== second")
    second = out[out.index("== second"):]
    assert "lead of the first: -50.0 points" in second and "pooled over" not in second  # one pair: no pooling
    assert picture.stat().st_size > 0


def test_a_group_without_whole_pairs_is_refused(tmp_path):
    a = _evaluation(tmp_path / "a", [1, 0], ["x", "y"])
    r = _run("one=", a, a, "two=", a)
    assert r.returncode != 0 and "in group 'two'" in r.stderr
