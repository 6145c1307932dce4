"""Material classes: one draw sets an object's look, its density, friction and contact softness.

    >>> import numpy as np
    >>> from pushgrasp.assets.materials import draw_material
    >>> draw_material(np.random.default_rng(0))["name"]

The poke task only teaches something if the tactile response differs between objects in a
way the camera can see, as it did for the real robot (a foam toy looks and feels unlike a
metal can). So colour family and contact stiffness come from the same class.

``solref`` is MuJoCo's (timeconst s, dampratio) for the object's contacts with the table
and the fingers. ``stiffness`` is what the poke probe feels: the probe-object contact's
spring constant in N/mm, the same for a light and a heavy object of one class. MuJoCo's
soft contacts are mass-normalised (a timeconst gives a stiffness proportional to the
contact's effective mass), so ``envs.workcell`` turns ``stiffness`` into a per-object
solref of the probe's contact pair. It is looked up here by the class's name, so object
sets built before it existed need no rebuild.
Densities are those of hollow household objects of each class, not of the bulk material,
so that the largest objects stay liftable by a 20 N gripper.
"""

from __future__ import annotations

import numpy as np

# name: density kg/m^3, friction (slide), solref timeconst s, solimp (dmin, dmax, width m),
# probe contact stiffness N/mm (each class about 2.5x the next softer one), and the
# colour family as an RGB centre with a spread.
MATERIALS: dict[str, dict] = {
    "foam": {"density": 60.0, "friction": 0.9, "timeconst": 0.030, "solimp": (0.6, 0.9, 0.010), "stiffness": 1.0,
             "rgb": (0.95, 0.85, 0.25), "spread": 0.08},
    "rubber": {"density": 700.0, "friction": 1.1, "timeconst": 0.012, "solimp": (0.8, 0.95, 0.004), "stiffness": 2.5,
               "rgb": (0.75, 0.15, 0.15), "spread": 0.10},
    "wood": {"density": 450.0, "friction": 0.7, "timeconst": 0.006, "solimp": (0.9, 0.95, 0.002), "stiffness": 6.0,
             "rgb": (0.55, 0.38, 0.2), "spread": 0.08},
    "metal": {"density": 900.0, "friction": 0.5, "timeconst": 0.004, "solimp": (0.95, 0.99, 0.001), "stiffness": 15.0,
              "rgb": (0.45, 0.55, 0.75), "spread": 0.08},
}


def probe_stiffness(material: dict) -> float:
    """The probe contact's stiffness (N/mm) of an object's material, by its class name."""
    name = material["name"]
    if name not in MATERIALS:
        raise ValueError(f"unknown material {name!r}; choose one of {sorted(MATERIALS)}")
    return MATERIALS[name]["stiffness"]


def draw_colour(rng: np.random.Generator, name: str) -> list[float]:
    """An RGB colour (0..1, 3 decimals) of material class ``name``'s colour family."""
    spec = MATERIALS[name]
    rgb = np.clip(np.asarray(spec["rgb"]) + rng.uniform(-spec["spread"], spec["spread"], 3), 0, 1)
    return [round(float(c), 3) for c in rgb]


def draw_material(rng: np.random.Generator, name: str | None = None) -> dict:
    """Draw a material of class ``name`` (or of a uniformly drawn class).

    Returns:
        A JSON-ready dict: ``name``, ``density`` (kg/m^3), ``friction``, ``solref``
        (timeconst s, dampratio), ``solimp`` (MuJoCo's 3 numbers), ``rgba`` (0..1).
    """
    if name is None:
        name = str(rng.choice(sorted(MATERIALS)))
    if name not in MATERIALS:
        raise ValueError(f"unknown material {name!r}; choose one of {sorted(MATERIALS)}")
    spec = MATERIALS[name]
    rgb = draw_colour(rng, name)
    return {
        "name": name,
        "density": spec["density"],
        "friction": spec["friction"],
        "solref": [spec["timeconst"], 1.0],
        "solimp": list(spec["solimp"]),
        "rgba": rgb + [1.0],
    }
