"""How the scene looks: the table's colour, the lights, the object's colour within its material's
range. ``collect --appearance random`` draws one per episode, so that a network cannot read a
patch by its colour alone; nothing that moves changes.

    >>> cell.set_appearance(draw_appearance(np.random.default_rng(seed), cell.obj.material))
    >>> cell.set_appearance(FIXED)                    # the scene as scene.xml and the object set made it

The ranges hold the fixed look (scene.xml's table and lights) near their middle. The object's
colour stays in its material class's colour family (``assets.materials``), because the poke
task depends on the camera seeing the class.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pushgrasp.assets import materials

TABLE_VALUE = (0.3, 0.8)  # grey level of the table
TABLE_TINT = 0.06  # per-channel departure from grey
LIGHT_DIFFUSE = (0.25, 0.65)  # the overhead directional light
LIGHT_TILT = np.deg2rad(30.0)  # its largest angle from straight down
AMBIENT = (0.1, 0.4)  # the camera's headlight, ambient part
HEADLIGHT_DIFFUSE = (0.15, 0.45)  # and its diffuse part
APPEARANCES = ("fixed", "random")  # collect --appearance
STREAM = 0x100C  # the appearance's own stream of an episode's seed: the episode's draws stay as they are


@dataclasses.dataclass(frozen=True)
class Appearance:
    table_rgb: tuple[float, float, float] | None
    """The table top's colour; None keeps scene.xml's."""
    light_diffuse: float | None = None
    """Grey level of the overhead light; None keeps scene.xml's (and its direction)."""
    light_dir: tuple[float, float, float] = (0.0, 0.0, -1.0)
    """Unit direction the overhead light shines in."""
    ambient: float | None = None
    """Headlight ambient grey level; None keeps scene.xml's headlight."""
    headlight: float | None = None
    """Headlight diffuse grey level."""
    object_rgb: tuple[float, float, float] | None = None
    """The object's colour; None keeps the one the object set gave it."""


FIXED = Appearance(table_rgb=None)
"""The look of every dataset before appearances were drawn."""


def draw_appearance(rng: np.random.Generator, material: dict | None) -> Appearance:
    """A look drawn from ``rng``: the table, the lights, and (given the object's ``material``)
    the object's colour within its class's range."""
    grey = rng.uniform(*TABLE_VALUE)
    table = np.clip(grey + rng.uniform(-TABLE_TINT, TABLE_TINT, 3), 0, 1)
    tilt, turn = rng.uniform(0, LIGHT_TILT), rng.uniform(0, 2 * np.pi)
    direction = (np.sin(tilt) * np.cos(turn), np.sin(tilt) * np.sin(turn), -np.cos(tilt))
    return Appearance(
        table_rgb=tuple(float(c) for c in table),
        light_diffuse=float(rng.uniform(*LIGHT_DIFFUSE)),
        light_dir=tuple(float(c) for c in direction),
        ambient=float(rng.uniform(*AMBIENT)),
        headlight=float(rng.uniform(*HEADLIGHT_DIFFUSE)),
        object_rgb=None if material is None else tuple(materials.draw_colour(rng, material["name"])),
    )


def episode_appearance(seed: int, material: dict | None) -> Appearance:
    """The look of the episode of ``seed``, from a stream of its own."""
    return draw_appearance(np.random.default_rng([seed, STREAM]), material)
