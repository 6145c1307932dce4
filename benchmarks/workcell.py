"""Workcell speed: physics steps/s with an object, render ms, one scripted grasp's wall time,
and what a workcell for another object costs: its build, its first frame through the process's
shared MjrContext (which uploads its meshes), and an MjrContext of its own, for comparison.

    $ .venv/bin/python benchmarks/workcell.py
"""

import time

import mujoco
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

    build, first, later, own = [], [], [], []
    for other in load_objects().split("train")[:30]:
        t = time.perf_counter()
        c = Workcell(other)
        build.append(time.perf_counter() - t)
        c.reset(np.random.default_rng(0))
        for kept in (first, later):  # the first frame uploads the object's meshes, the second does not
            c._frame = None
            t = time.perf_counter()
            c.render_rgb_height()
            kept.append(time.perf_counter() - t)
        t = time.perf_counter()
        mujoco.MjrContext(c.model, mujoco.mjtFontScale.mjFONTSCALE_50).free()
        own.append(time.perf_counter() - t)
        c.close()
    ms = {k: 1000 * float(np.median(v)) for k, v in
          {"build": build, "first": first, "later": later, "own": own}.items()}
    print(f"another object's workcell (median of 30): build {ms['build']:.2f} ms; first frame {ms['first']:.2f} ms "
          f"against {ms['later']:.2f} for a later one; an MjrContext of its own would cost {ms['own']:.2f} ms more")


if __name__ == "__main__":
    main()
