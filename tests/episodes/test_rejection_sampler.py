"""benchmarks/rejection_sampler.py: grasp points drawn by rejection, on the silhouette, and
moved by a changed pixel only where the change is."""

import numpy as np
import pytest

from pushgrasp.episodes.scene import iter_on_mask
from tests.helpers import benchmark_script


class _Camera:
    def pixel_to_table(self, uv):
        return uv / 100.0


def _draws(mask, seed, n=200, draw=None):
    draw = draw or benchmark_script("rejection_sampler").iter_on_mask_by_rejection
    rng = np.random.default_rng(seed)
    return [uv for _, uv in draw(_Camera(), mask, rng, n)], rng


def test_points_fall_on_the_silhouette_and_cost_one_draw_each():
    mask = np.zeros((64, 64), bool)
    mask[20:30, 10:40] = True
    points, rng = _draws(mask, 0)
    assert all(mask[int(v), int(u)] for u, v in points)
    ref = np.random.default_rng(0)
    for _ in range(200):
        ref.integers(2**63)
    assert rng.integers(2**63) == ref.integers(2**63)  # the episode's generator moved by one draw a point


def test_a_changed_pixel_moves_few_points():
    mask = np.zeros((64, 64), bool)
    mask[20:30, 10:40] = True
    grown = mask.copy()
    grown[30, 10:40] = True  # one more row of pixels along an edge

    def moved(draw=None):
        a, _ = _draws(mask, 1, draw=draw)
        b, _ = _draws(grown, 1, draw=draw)
        return sum(not np.array_equal(x, y) for x, y in zip(a, b, strict=True))

    assert moved() < 40  # the new row is a tenth of the silhouette
    assert moved(iter_on_mask) > 150  # the package's draw by index moves nearly every point


def test_an_empty_silhouette_is_refused():
    with pytest.raises(ValueError, match="empty"):
        _draws(np.zeros((8, 8), bool), 0, n=1)
