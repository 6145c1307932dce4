"""The poke measures the material: slopes ordered by stiffness, free of the object's mass,
below the rigid limit of a press on the bare table, and no force before the press begins."""

import dataclasses

import numpy as np
import pytest

from pushgrasp.envs.primitives import PokePose, poke, poke_pose
from pushgrasp.envs.workcell import Workcell
from tests.helpers import box_object

MATERIALS = ("foam", "rubber", "wood", "metal")  # softest first


def _slope(obj, xy=(0.0, 0.0)) -> float:
    cell = Workcell(obj)
    cell.reset(np.random.default_rng(0), pose=(*xy, 0.0))
    outcome = poke(cell, *xy)
    assert outcome.contact
    assert outcome.force[0] < 0.05  # the press starts above the surface
    return outcome.response[0]


@pytest.fixture(scope="module")
def slopes(tmp_path_factory):
    root = tmp_path_factory.mktemp("boxes")
    return {m: _slope(box_object(root / m, material=m)) for m in MATERIALS}


@pytest.fixture(scope="module")
def table_slope():
    cell = Workcell(None)
    cell.reset(np.random.default_rng(0))
    outcome = poke(cell, 0.05, 0.05, PokePose(yaw=0.0, surface_z=0.0, clearance=np.inf))
    assert outcome.contact
    return outcome.response[0]


@pytest.mark.parametrize("softer, stiffer", list(zip(MATERIALS, MATERIALS[1:], strict=False)))
def test_stiffer_material_reads_a_steeper_slope(slopes, softer, stiffer):
    assert slopes[stiffer] > 1.6 * slopes[softer]


def test_every_material_reads_below_the_rigid_limit(slopes, table_slope):
    """The bare table is the arm's own give: a material must read below it, or the slope
    would measure the servo, not the object."""
    assert max(slopes.values()) < 0.7 * table_slope


@pytest.mark.parametrize("mass", [0.02, 0.2])
def test_slope_is_the_materials_not_the_objects_mass(tmp_path, slopes, mass):
    """MuJoCo's soft contact scales with the effective mass; the probe's pair undoes that."""
    obj = box_object(tmp_path, material="rubber")
    scale = mass / obj.mass
    heavy = dataclasses.replace(obj, mass=mass, fullinertia=tuple(np.array(obj.fullinertia) * scale))
    assert _slope(heavy) == pytest.approx(slopes["rubber"], rel=0.1)


def test_no_spot_to_poke_on_bare_table():
    """poke_pose takes only a spot on the object: the table under the probe is no material."""
    cell = Workcell(None)
    cell.reset(np.random.default_rng(0))
    assert poke_pose(cell, 0.0, 0.0) is None


@pytest.mark.parametrize("family", ["cup", "bottle"])
def test_first_sample_is_near_zero_on_hollow_and_tall_objects(family):
    """Cups and bottles read tens of newtons in the first sample when the fingers caught a rim
    on the way down or the press began inside a convex part."""
    from pushgrasp.assets.index import load_objects
    from pushgrasp.dataset import schema as S
    from pushgrasp.episodes.tasks import Discard, poke_episode

    objects = [o for o in load_objects().objects if o.source == f"procedural:{family}"][:4]
    first = []
    for obj in objects:
        cell = Workcell(obj)
        for seed in range(3):
            try:
                row = poke_episode(cell, np.random.default_rng([seed, 17]))
            except Discard:
                continue
            first.append(float(row[S.FORCE][0]))
            assert row[S.CONTACT], obj.object_id
    assert len(first) >= 8
    assert max(first) < 0.5
