"""Procedural non-convex objects for the workcell, made with trimesh.

    >>> import numpy as np
    >>> from pushgrasp.assets.procedural import make_object
    >>> mesh, info = make_object(np.random.default_rng(0))
    >>> info["family"], mesh.is_watertight

Every generator returns a watertight mesh in metres, resting on z = 0, centred on its
bounding box in x and y. Sizes are drawn so that the widest extent lies between
``MIN_EXTENT`` and ``MAX_EXTENT``: the gripper's stroke (see ``envs.robot``) closes on some
of them across some axes and not others, which is what makes random grasps informative.
"""

from __future__ import annotations

import numpy as np
import shapely.affinity
import shapely.geometry
import shapely.ops
import trimesh

MIN_EXTENT = 0.03  # m, widest extent of the smallest object
MAX_EXTENT = 0.12  # m, widest extent of the largest object


def _extrude(polygon: shapely.geometry.Polygon, height: float) -> trimesh.Trimesh:
    return trimesh.creation.extrude_polygon(polygon, height)


def _star(rng: np.random.Generator) -> trimesh.Trimesh:
    """A flat prism whose outline is a random star-like polygon."""
    n = int(rng.integers(5, 10))
    angles = np.sort(rng.uniform(0, 2 * np.pi, n))
    radii = rng.uniform(0.4, 1.0, n)
    points = np.c_[radii * np.cos(angles), radii * np.sin(angles)]
    poly = shapely.geometry.Polygon(points).buffer(0.08)
    return _extrude(poly, rng.uniform(0.3, 0.9))


def _letter(rng: np.random.Generator) -> trimesh.Trimesh:
    """An L, T or U extrusion of bars of random width."""
    w = rng.uniform(0.18, 0.35)
    kind = rng.choice(["L", "T", "U"])
    bars = {
        "L": [(-1, -1, -1 + 2 * w, 1), (-1, -1, 1, -1 + 2 * w)],
        "T": [(-1, 1 - 2 * w, 1, 1), (-w, -1, w, 1)],
        "U": [(-1, -1, -1 + 2 * w, 1), (1 - 2 * w, -1, 1, 1), (-1, -1, 1, -1 + 2 * w)],
    }[kind]
    poly = shapely.ops.unary_union([shapely.geometry.box(*b) for b in bars])
    poly = shapely.affinity.scale(poly, 1.0, rng.uniform(0.5, 1.0))
    return _extrude(poly, rng.uniform(0.3, 0.8))


def _ring(rng: np.random.Generator) -> trimesh.Trimesh:
    """A flat ring lying on the table."""
    outer = 1.0
    inner = rng.uniform(0.45, 0.75)
    poly = shapely.geometry.Point(0, 0).buffer(outer, 24).difference(
        shapely.geometry.Point(0, 0).buffer(inner, 24)
    )
    return _extrude(poly, rng.uniform(0.25, 0.6))


def _revolve(profile: np.ndarray) -> trimesh.Trimesh:
    return trimesh.creation.revolve(profile, sections=20)


def _cup(rng: np.random.Generator) -> trimesh.Trimesh:
    """An open cup: a revolved U-shaped wall profile."""
    r = 1.0
    h = rng.uniform(0.8, 1.8)
    t = rng.uniform(0.12, 0.25)
    profile = np.array([[0, 0], [r, 0], [r, h], [r - t, h], [r - t, t], [0, t]])
    return _revolve(profile)


def _bottle(rng: np.random.Generator) -> trimesh.Trimesh:
    """A solid bottle: body, shoulder and neck."""
    r = 1.0
    body = rng.uniform(1.2, 2.2)
    neck_r = rng.uniform(0.3, 0.5)
    neck = rng.uniform(0.4, 0.9)
    profile = np.array(
        [[0, 0], [r, 0], [r, body], [neck_r, body + 0.6], [neck_r, body + 0.6 + neck],
         [0, body + 0.6 + neck]]
    )
    return _revolve(profile)


def _union(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    return trimesh.boolean.union(meshes, engine="manifold")


def _dumbbell(rng: np.random.Generator) -> trimesh.Trimesh:
    """Two spheres joined by a bar, lying along x."""
    r = rng.uniform(0.25, 0.45)
    bar = trimesh.creation.cylinder(radius=r * rng.uniform(0.3, 0.6), height=2.0 - 2 * r)
    bar.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    ends = [trimesh.creation.icosphere(2, radius=r * rng.uniform(0.8, 1.2)) for _ in range(2)]
    ends[0].apply_translation([-1 + r, 0, 0])
    ends[1].apply_translation([1 - r, 0, 0])
    return _union([bar, *ends])


def _blocks(rng: np.random.Generator) -> trimesh.Trimesh:
    """A cluster of two to four overlapping boxes."""
    boxes = []
    for i in range(int(rng.integers(2, 5))):
        box = trimesh.creation.box(extents=rng.uniform([0.3, 0.3, 0.3], [1.2, 0.8, 0.8]))
        box.apply_transform(trimesh.transformations.rotation_matrix(rng.uniform(0, np.pi), [0, 0, 1]))
        offset = np.zeros(3) if i == 0 else rng.uniform([-0.5, -0.5, 0.0], [0.5, 0.5, 0.3])
        box.apply_translation(offset)
        boxes.append(box)
    return _union(boxes)


def _blob(rng: np.random.Generator) -> trimesh.Trimesh:
    """An irregular lump: a sphere displaced by a few random low-frequency bumps."""
    mesh = trimesh.creation.icosphere(2, radius=1.0)
    v = mesh.vertices
    bumps = rng.normal(size=(4, 3))
    bumps /= np.linalg.norm(bumps, axis=1, keepdims=True)
    gain = rng.uniform(-0.35, 0.45, 4)
    scale = 1.0 + (np.exp(-3.0 * (1 - v @ bumps.T)) * gain).sum(axis=1)
    mesh.vertices = v * scale[:, None] * rng.uniform([0.6, 0.4, 0.4], [1.0, 0.8, 0.6])
    return mesh


def _vase(rng: np.random.Generator) -> trimesh.Trimesh:
    """A solid of revolution whose radius wanders between five heights."""
    h = rng.uniform(0.8, 2.5)
    radii = np.r_[rng.uniform(0.6, 1.0), rng.uniform(0.3, 1.0, 4)]
    heights = np.linspace(0.0, h, 5)
    profile = np.r_[[[0.0, 0.0]], np.c_[radii, heights], [[0.0, h]]]
    return _revolve(profile)


def _rod(rng: np.random.Generator) -> trimesh.Trimesh:
    """A thin bar lying along x: a pencil-like prism of six or four sides."""
    sides = int(rng.choice([4, 6]))
    rod = trimesh.creation.cylinder(radius=rng.uniform(0.08, 0.2), height=2.0, sections=sides)
    rod.apply_transform(trimesh.transformations.rotation_matrix(np.pi / sides, [0, 0, 1]))  # a face down
    rod.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    return rod


def _tower(rng: np.random.Generator) -> trimesh.Trimesh:
    """A tall, thin standing prism on a convex polygon of three to eight sides."""
    n = int(rng.integers(3, 9))
    angles = np.sort(rng.uniform(0, 2 * np.pi, n)) if n > 4 else np.linspace(0, 2 * np.pi, n, endpoint=False)
    poly = shapely.geometry.MultiPoint(np.c_[np.cos(angles), np.sin(angles)]).convex_hull
    if poly.area < 0.8:  # random angles bunched together: fall back to the regular polygon
        angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
        poly = shapely.geometry.Polygon(np.c_[np.cos(angles), np.sin(angles)])
    return _extrude(poly, rng.uniform(4.0, 7.0))


def _mug(rng: np.random.Generator) -> trimesh.Trimesh:
    """An open cup with a handle: a C-shaped loop on its side, joined to the wall."""
    h = rng.uniform(1.0, 1.8)
    t = rng.uniform(0.12, 0.2)
    cup = _revolve(np.array([[0, 0], [1.0, 0], [1.0, h], [1.0 - t, h], [1.0 - t, t], [0, t]]))
    outer = rng.uniform(0.3, 0.45) * h
    inner = outer * rng.uniform(0.45, 0.65)
    loop = shapely.geometry.Point(0, 0).buffer(outer, 16).difference(shapely.geometry.Point(0, 0).buffer(inner, 16))
    loop = loop.intersection(shapely.geometry.box(-0.05 * outer, -outer, outer, outer))
    handle = _extrude(loop, rng.uniform(0.15, 0.3))
    handle.apply_translation([0, 0, -handle.bounds[1][2] / 2])
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([1.0 - t / 2, 0, h / 2])
    return _union([cup, handle])


def _carved(rng: np.random.Generator) -> trimesh.Trimesh:
    """A block with one to three cuts: a hole through it, a notch from the top, a scoop."""
    a, b = rng.uniform(0.5, 1.0), rng.uniform(0.4, 0.9)
    block = trimesh.creation.box(extents=[2.0, 2 * a, b])
    block.apply_translation([0, 0, b / 2])
    cuts = []
    for kind in rng.choice(["hole", "notch", "scoop"], size=int(rng.integers(1, 4)), replace=False):
        x = rng.uniform(-0.5, 0.5)
        if kind == "hole":  # vertical, through the block, walled on every side
            r = rng.uniform(0.1, 0.3) * a
            cut = trimesh.creation.cylinder(radius=r, height=3 * b, sections=16)
            cut.apply_translation([x, rng.uniform(-1, 1) * (a - r) * 0.5, b / 2])
        elif kind == "notch":  # from the top, never deeper than 60% of the block
            cut = trimesh.creation.box(extents=[rng.uniform(0.2, 0.6), 3 * a, 2 * b])
            cut.apply_translation([x, 0, b + b * (1 - rng.uniform(0.3, 0.6))])
        else:  # a spherical scoop out of the top face
            r = rng.uniform(0.3, 0.6) * min(a, b)
            cut = trimesh.creation.icosphere(2, radius=r)
            cut.apply_translation([x, 0, b])
        cuts.append(cut)
    return trimesh.boolean.difference([block, *cuts], engine="manifold")


def _slab(rng: np.random.Generator) -> trimesh.Trimesh:
    """A thin plate, a rounded rectangle or an ellipse: 7-20% of its length thick."""
    w = rng.uniform(0.4, 1.0)
    if rng.uniform() < 0.5:
        poly = shapely.geometry.box(-1, -w, 1, w).buffer(-0.1 * w).buffer(0.1 * w)
    else:
        poly = shapely.affinity.scale(shapely.geometry.Point(0, 0).buffer(1.0, 24), 1.0, w)
    return _extrude(poly, rng.uniform(0.15, 0.4))


def _compound(rng: np.random.Generator) -> trimesh.Trimesh:
    """Two to four primitives (box, sphere, cylinder, capsule), each overlapping the last."""
    parts, centre = [], np.zeros(3)
    for i in range(int(rng.integers(2, 5))):
        size = rng.uniform(0.3, 0.7)
        kind = rng.choice(["box", "sphere", "cylinder", "capsule"])
        if kind == "box":
            part = trimesh.creation.box(extents=size * rng.uniform(0.6, 1.4, 3))
        elif kind == "sphere":
            part = trimesh.creation.icosphere(2, radius=size / 2)
        elif kind == "cylinder":
            part = trimesh.creation.cylinder(radius=size / 2, height=size * rng.uniform(0.8, 2.0), sections=16)
        else:
            part = trimesh.creation.capsule(height=size, radius=size / 3, count=[8, 8])
        part.apply_transform(trimesh.transformations.random_rotation_matrix(rng.uniform(size=3)))
        if i:
            step = rng.normal(size=3) * [1.0, 1.0, 0.3]
            centre = centre + 0.4 * size * step / np.linalg.norm(step)
        part.apply_translation(centre)
        parts.append(part)
    return _union(parts)


FAMILIES = {
    "star": _star,
    "letter": _letter,
    "ring": _ring,
    "cup": _cup,
    "bottle": _bottle,
    "dumbbell": _dumbbell,
    "blocks": _blocks,
    "blob": _blob,
    "vase": _vase,
    "rod": _rod,
    "tower": _tower,
    "mug": _mug,
    "carved": _carved,
    "slab": _slab,
    "compound": _compound,
}
CLASSIC = ("star", "letter", "ring", "cup", "bottle", "dumbbell", "blocks", "blob")
"""The eight families of the shipped object set and of every figure in docs/results.md."""
GROUPS = {"classic": CLASSIC, "extended": tuple(FAMILIES)}
"""Names ``build-assets --families`` takes besides a comma-separated list of families."""


def family_names(spec: str) -> tuple[str, ...]:
    """The families ``spec`` names: 'classic', 'extended' (all of them) or 'cup,mug,...'."""
    names = GROUPS.get(spec) or tuple(n.strip() for n in spec.split(",") if n.strip())
    unknown = sorted(set(names) - set(FAMILIES))
    if unknown or not names:
        raise ValueError(f"unknown object families {unknown or [spec]}; choose 'classic', 'extended' "
                         f"or a comma-separated list of {sorted(FAMILIES)}")
    return names


def normalise(mesh: trimesh.Trimesh, extent: float) -> tuple[trimesh.Trimesh, float]:
    """Scale a mesh so its widest extent is ``extent`` (m); rest it on z = 0, centred in x, y.

    Returns the mesh and the scale factor applied.
    """
    mesh = mesh.copy()
    scale = extent / float(np.max(mesh.extents))
    mesh.apply_scale(scale)
    lo, hi = mesh.bounds
    mesh.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    return mesh, scale


def make_object(rng: np.random.Generator, family: str | None = None,
                families: tuple[str, ...] = CLASSIC) -> tuple[trimesh.Trimesh, dict]:
    """Draw one procedural object.

    Args:
        rng: the generator every random choice is drawn from.
        family: one of ``FAMILIES``, or None to draw one uniformly from ``families``.
        families: the families drawn from; the default keeps the shipped set's draws.

    Returns:
        The watertight mesh (m) and a dict with its ``family`` and widest ``extent`` (m).
    """
    if family is None:
        family = str(rng.choice(sorted(families)))
    if family not in FAMILIES:
        raise ValueError(f"unknown object family {family!r}; choose one of {sorted(FAMILIES)}")
    mesh = FAMILIES[family](rng)
    # Random tilt about z only: objects are generated to lie stably on their base.
    mesh.apply_transform(trimesh.transformations.rotation_matrix(rng.uniform(0, 2 * np.pi), [0, 0, 1]))
    extent = float(rng.uniform(MIN_EXTENT + 0.01, MAX_EXTENT))
    mesh, _ = normalise(mesh, extent)
    mesh.merge_vertices()
    if not mesh.is_watertight:
        trimesh.repair.fill_holes(mesh)
    return mesh, {"family": family, "extent": extent}
