"""The simulated workcell and the three primitives (grasp, push, poke), defined once."""

import os

# Headless by default. Must be set before mujoco creates a GL context.
os.environ.setdefault("MUJOCO_GL", "egl")
