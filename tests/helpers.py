"""Shared fixtures' builders: a plain box as an object entry, for tests with a known answer;
a benchmark script loaded as a module."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import trimesh

from pushgrasp.assets.build import mass_properties
from pushgrasp.assets.index import ObjectEntry
from pushgrasp.assets.materials import draw_material


def box_object(folder: Path, size=(0.04, 0.06, 0.05), material: str = "wood") -> ObjectEntry:
    """A box of ``size`` (m) resting on z = 0, as ``build-assets`` would describe it."""
    import numpy as np

    mesh = trimesh.creation.box(extents=size)
    mesh.apply_translation([0, 0, size[2] / 2])
    folder.mkdir(parents=True, exist_ok=True)
    mesh.export(folder / "box.stl")
    mat = draw_material(np.random.default_rng(0), material)
    props = mass_properties(mesh, [mesh], mat["density"])
    return ObjectEntry(object_id="box", split="test", visual=folder / "box.stl", parts=(folder / "box.stl",),
                       mass=props["mass"], com=tuple(props["com"]), fullinertia=tuple(props["fullinertia"]),
                       material=mat, extent=max(size), source="test box")


def job_with_a_bar(job):
    """A pool job that shows a progress bar, as collect's and train-mtl's workers do (the bar
    leaves its lock, a semaphore, in the worker)."""
    from tqdm import tqdm

    for _ in tqdm(range(3), file=sys.stderr):
        pass
    return job


def benchmark_script(name: str):
    """``benchmarks/NAME.py`` loaded as a module (the scripts are not part of the package)."""
    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
