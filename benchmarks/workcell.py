"""Workcell speed: physics steps/s with an object, render ms, one scripted grasp's wall time.

    $ .venv/bin/python benchmarks/workcell.py
"""

import time

import numpy as np

import pushgrasp

pushgrasp.headless()  # before mujoco loads

from pushgrasp.assets.index import load_objects  # noqa: E402
from pushgrasp.envs.primitives import grasp  # noqa: E402
from pushgrasp.envs.render import OffscreenRenderer  # noqa: E402
from pushgrasp.envs.workcell import Workcell  # noqa: E402


def median_of(fn, runs=5):
    return float(np.median([fn() for _ in range(runs)]))


def main():
    obj = load_objects().objects[0]
    cell = Workcell(obj)
    cell.reset(np.random.default_rng(0))

    def steps():
        t = time.perf_counter()
        cell.step(2000)
        return 2000 / (time.perf_counter() - t)

    print(f"physics: {median_of(steps):,.0f} steps/s (median of 5 x 2000 steps, object {obj.object_id} at rest)")
    for size in (64, 256):
        r = OffscreenRenderer(cell.model, size, size, "overhead")
        r.rgb(cell.data)

        def render(r=r):
            t = time.perf_counter()
            for _ in range(50):
                r.rgb(cell.data)
            return (time.perf_counter() - t) / 50 * 1000

        print(f"render {size}x{size} RGB: {median_of(render):.2f} ms/frame (median of 5 x 50)")

    def one_grasp():
        cell.reset(np.random.default_rng(1))
        p = cell.object_pose()
        t = time.perf_counter()
        grasp(cell, p[0], p[1], 0.0)
        return (time.perf_counter() - t) * 1000

    print(f"one scripted grasp: {median_of(one_grasp):.1f} ms wall (median of 5)")


if __name__ == "__main__":
    main()
