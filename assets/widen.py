"""An existing object set with its objects' masses and friction drawn wider: the same meshes
and convex parts, file for file, so only the physics differs.

    $ python -m pushgrasp.assets.widen --set assets/objects --mass-spread 1.5 --friction-spread 0.5 --out heavier

`build-assets --mass-spread/--friction-spread` draws them while it makes a set; this draws them
for a set that exists. Built again on another CPU, a set would not come back bit for bit (the
procedural meshes' vertex order and last bits, and so CoACD's parts, differ between CPUs), so
a set's own files are what keeps a comparison of physics alone. Each object's draws come from
its own stream of ``--seed``, in the index's order; the spreads mean what they mean for
`build-assets` (``build.widen_physics``).
"""

from __future__ import annotations

import argparse
import copy
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from pushgrasp.assets import build


def widen(source: str | Path, out: str | Path, mass_spread: float, friction_spread: float, seed: int = 0) -> dict:
    """Copy the object set in ``source`` to ``out`` with masses and friction drawn wider.

    Returns:
        The new index. Its config is the source's with the spreads, ``widen_seed`` and
        ``widened_from`` (the source folder's name) added.

    Raises:
        ValueError: a spread outside [0, 3], ``source`` not an object set or one widened
            already, or ``out`` not a new or empty folder (nothing is written then).
    """
    build.check_spread("mass-spread", mass_spread)
    build.check_spread("friction-spread", friction_spread)
    source, out = Path(source).resolve(), Path(out).resolve()
    if not (source / build.INDEX_NAME).is_file():
        raise ValueError(f"--set {source} is not an object set (it has no {build.INDEX_NAME})")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ValueError(f"--out {out} is not empty; choose a new folder")
    index = json.loads((source / build.INDEX_NAME).read_text())
    if "mass_spread" in index["config"] or "friction_spread" in index["config"]:
        raise ValueError(f"{source} was drawn wider already; widen the set it came from")
    widened = copy.deepcopy(index)
    streams = np.random.SeedSequence(seed).spawn(len(widened["objects"]))
    for obj, stream in zip(widened["objects"], streams, strict=True):
        build.widen_physics(np.random.default_rng(stream), obj, mass_spread, friction_spread)
    widened["config"].update(mass_spread=mass_spread, friction_spread=friction_spread, widen_seed=seed,
                             widened_from=source.name)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copytree(source / "meshes", out / "meshes")
    (out / build.INDEX_NAME).write_text(json.dumps(widened, indent=1))
    return widened


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m pushgrasp.assets.widen", description=__doc__.split("\n\n")[0])
    p.add_argument("--set", required=True, help="the object set to copy (e.g. assets/objects)")
    p.add_argument("--out", required=True, help="a new folder for the widened set")
    p.add_argument("--mass-spread", type=float, default=0.0, help="mass times 2**u, u uniform in [-S, S]")
    p.add_argument("--friction-spread", type=float, default=0.0, help="friction times 2**v, v uniform in [-S, S]")
    p.add_argument("--seed", type=int, default=0, help="seed of the draws")
    a = p.parse_args(argv)
    try:
        index = widen(a.set, a.out, a.mass_spread, a.friction_spread, a.seed)
    except ValueError as err:
        print(f"widen: error: {err}", file=sys.stderr)
        return 2
    masses = np.array([o["mass"] for o in index["objects"]])
    friction = np.array([o["material"]["friction"] for o in index["objects"]])
    print(f"widened {len(masses)} objects -> {a.out}: mass {masses.min():.3f} to {masses.max():.3f} kg "
          f"(median {np.median(masses):.3f}), friction {friction.min():.2f} to {friction.max():.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
