"""benchmarks/label_agreement.py: two collections' labels compared episode by episode."""

import numpy as np

from pushgrasp.dataset import schema as S
from tests.helpers import benchmark_script


def test_grasp_labels_are_split_by_whether_the_grasp_point_moved(monkeypatch, capsys):
    la = benchmark_script("label_agreement")
    a = {S.SUCCESS: np.array([1, 0, 1, 1], np.uint8), S.GRASP_XY: np.zeros((4, 2), np.float32)}
    b = {S.SUCCESS: np.array([1, 0, 0, 0], np.uint8),
         S.GRASP_XY: np.array([[0, 0], [0, 0], [0, 0], [0.003, 0]], np.float32)}
    monkeypatch.setattr(la, "matched", lambda *args: (a, b))
    la.main(["A", "B", "--task", "grasp"])
    out = capsys.readouterr().out
    assert "labels agree on 2 of 4 (50.0%" in out
    assert "grasp point the same in 3 of 4: labels agree on 2 of 3 (66.7%" in out
    assert "grasp point moved in 1: labels agree on 0 of 1 (0.0%" in out and "median 3.00" in out


def test_the_same_grasp_points_print_no_moved_line(monkeypatch, capsys):
    la = benchmark_script("label_agreement")
    a = {S.SUCCESS: np.array([1, 0], np.uint8), S.GRASP_XY: np.ones((2, 2), np.float32)}
    monkeypatch.setattr(la, "matched", lambda *args: (a, a))
    la.main(["A", "A"])
    out = capsys.readouterr().out
    assert "grasp point the same in 2 of 2: labels agree on 2 of 2" in out and "moved in" not in out


def test_poke_figures_compare_slopes_only_where_both_runs_touched():
    la = benchmark_script("label_agreement")
    line = la.poke_figures(np.array([1.0, 2.0, 5.0]), np.array([1.5, 2.0, 0.0]),
                           np.array([1, 1, 1]), np.array([1, 1, 0]))
    assert "slopes median 0.25, 90th percentile 0.45, largest 0.50 N/mm apart" in line
    assert "median slope 1.50 N/mm" in line
    assert "'touched' agrees on 2 of 3" in line
    assert la.agreement(np.array([]), np.array([])) == "none of 0"
