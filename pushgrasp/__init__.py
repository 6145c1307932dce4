"""pushgrasp: self-supervised grasp, push and poke data in MuJoCo and the multitask ConvNet of
"Learning to Push by Grasping" (Pinto & Gupta, ICRA 2017).

    >>> from pushgrasp.envs import Workcell
    >>> from pushgrasp.assets.index import load_objects

The source tree keeps one folder per layer (``envs/``, ``assets/``, ``collect/``, ``learn/``,
``evaluate/``); the installed package holds them as ``pushgrasp.envs`` and so on
(``pyproject.toml``'s package-dir). Importing changes nothing in the environment: the
commands choose headless rendering themselves (``headless``); a library user without a
display sets ``MUJOCO_GL=egl`` before importing mujoco.
"""

from __future__ import annotations

import os

__version__ = "0.1.0"


def register_environments() -> None:
    """Register pushgrasp/Grasp-v0, Push-v0 and Poke-v0 with Gymnasium, by name only: the
    environments (and mujoco) load when one is made (``pushgrasp.episodes.environments``)."""
    try:
        import gymnasium
    except ImportError:  # the environments need it; nothing else does
        return
    for name in ("Grasp", "Push", "Poke"):
        if f"pushgrasp/{name}-v0" not in gymnasium.registry:
            gymnasium.register(f"pushgrasp/{name}-v0", entry_point=f"pushgrasp.episodes.environments:{name}Env")


def headless() -> None:
    """Render offscreen with EGL unless the user chose a backend: for a command's ``main``,
    before anything imports mujoco (mujoco reads MUJOCO_GL once, when it is imported)."""
    os.environ.setdefault("MUJOCO_GL", "egl")


def installed_version(distribution: str) -> str:
    """An installed distribution's version; 'unknown' for one without package metadata (a
    source tree on the path, a library built by hand)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(distribution)
    except PackageNotFoundError:
        return "unknown"


register_environments()
