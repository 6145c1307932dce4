"""`build-assets`: procedural or imported meshes -> CoACD convex parts -> an object set.

    $ build-assets --source procedural --n 100 --out assets/objects --seed 0
    $ build-assets --source ~/scans --out my_objects --workers 2

An object set is a folder holding ``objects.json`` (the index: every object, its files,
material, scale, source and split) and ``meshes/<object_id>/`` with ``visual.stl`` (the
whole mesh, for rendering) and ``part_NN.stl`` (its convex parts, for contact).

CoACD is slow (seconds to minutes a mesh), so its result is cached by a hash of the mesh's
vertices and faces and of the CoACD parameters: nothing is decomposed twice.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import multiprocessing
import os
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

from pushgrasp import headless
from pushgrasp.assets import materials, procedural
from pushgrasp.config import build, parser

log = logging.getLogger(__name__)

INDEX_NAME = "objects.json"
INDEX_VERSION = 1
MIN_MASS = 0.02  # kg: lighter objects are scaled up in mass; feathers make MuJoCo stiff
TEST_EVERY = 5  # procedural: every 5th object (index % 5 == 4) is held out as a test object
MESH_SUFFIXES = {".obj", ".stl", ".ply", ".off", ".glb", ".gltf", ".dae", ".3mf"}
DEFAULT_CACHE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "pushgrasp" / "coacd"
SHIPPED = Path(__file__).resolve().parent / "objects"


@dataclasses.dataclass(frozen=True)
class CoacdParams:
    """CoACD settings, recorded with every result. See coacd.run_coacd."""

    threshold: float = 0.08
    """CoACD's concavity tolerance; its default 0.05 costs about 3x more time."""
    max_convex_hull: int = 12
    """Most convex parts per object; fewer keep contact cheap."""
    preprocess_resolution: int = 30
    """CoACD's voxel resolution of the manifold preprocessing."""
    resolution: int = 1000
    """CoACD's sampling resolution of the Hausdorff distance."""
    mcts_nodes: int = 15
    """CoACD's tree search: children per node."""
    mcts_iterations: int = 80
    """CoACD's tree search: iterations."""
    mcts_max_depth: int = 2
    """CoACD's tree search: depth."""
    seed: int = 0
    """CoACD's random seed."""


@dataclasses.dataclass(frozen=True)
class BuildConfig:
    source: str
    """'procedural', or a folder whose mesh files are imported."""
    out: str
    """Output folder of the object set."""
    n: int = 100
    """Number of procedural objects (procedural only)."""
    seed: int = 0
    """Seed of shapes, sizes, materials and (imports) splits."""
    families: str = "classic"
    """Procedural shape families: 'classic' (the shipped set's eight), 'extended' (all of
    ``assets.procedural.FAMILIES``) or a comma-separated list of them."""
    workers: int = 0
    """Parallel CoACD processes; 0 = one per core."""
    cache: str = str(DEFAULT_CACHE)
    """Folder of cached CoACD results."""
    mass_spread: float = 0.0
    """Widen the objects' masses: each object's mass (after the MIN_MASS floor) times 2**u, u
    drawn uniformly in [-mass_spread, mass_spread], floored again; its inertia scales with
    it. 0: every object's mass is its material's density times its volume."""
    friction_spread: float = 0.0
    """Widen the objects' sliding friction: each object's material friction times 2**u, u
    uniform in [-friction_spread, friction_spread]. 0: the material class's own friction."""
    test_fraction: float = 0.2
    """Imported sets: share of objects held out as novel test objects (1.0: all of them, to
    evaluate on every imported object)."""
    stable_pose: bool = False
    """Imported sets: turn each mesh onto its most probable stable resting pose on a flat table
    (trimesh's quasi-static estimate over the faces of its convex hull) before it is scaled and
    decomposed. Off: the file's own orientation, in which a mesh may topple when dropped."""
    coacd: CoacdParams = CoacdParams()
    """CoACD settings (--coacd-threshold, --coacd-max-convex-hull, ...)."""

    def __post_init__(self):
        if self.source == "procedural" and self.n < 1:
            raise ValueError(f"--n must be >= 1 for a procedural build, got {self.n}")
        if self.source != "procedural" and not Path(self.source).is_dir():
            raise ValueError(f"--source {self.source!r} is neither 'procedural' nor a folder")
        procedural.family_names(self.families)  # raises, naming the known families
        if self.workers < 0:
            raise ValueError(f"--workers must be >= 0 (0 = one per core), got {self.workers}")
        check_spread("mass-spread", self.mass_spread)
        check_spread("friction-spread", self.friction_spread)
        if self.stable_pose and self.source == "procedural":
            raise ValueError("--stable-pose is for imported meshes (--source a folder), not procedural objects")
        if not 0.0 <= self.test_fraction <= 1.0:
            raise ValueError(f"--test-fraction must be in [0, 1], got {self.test_fraction}")


class MeshRejected(ValueError):
    """A source file that cannot become an object; the message names the reason."""


def mesh_hash(mesh: trimesh.Trimesh, params: CoacdParams) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    h.update(json.dumps(dataclasses.asdict(params), sort_keys=True).encode())
    return h.hexdigest()[:24]


def decompose(mesh: trimesh.Trimesh, params: CoacdParams, cache: Path) -> tuple[list[trimesh.Trimesh], bool]:
    """Convex parts of ``mesh`` by CoACD, from the cache when this mesh was seen before.

    Returns:
        The parts and whether they came from the cache.
    """
    key = mesh_hash(mesh, params)
    entry = cache / f"{key}.npz"
    if entry.exists():
        with np.load(entry) as z:
            n = int(z["n"])
            return [trimesh.Trimesh(z[f"v{i}"], z[f"f{i}"]) for i in range(n)], True
    import coacd  # imported here: it prints a banner and is only needed on a cache miss

    coacd.set_log_level("error")
    raw = coacd.run_coacd(coacd.Mesh(mesh.vertices, mesh.faces), **dataclasses.asdict(params))
    parts = [trimesh.Trimesh(v, f).convex_hull for v, f in raw]
    cache.mkdir(parents=True, exist_ok=True)
    arrays = {"n": np.array(len(parts))}
    for i, p in enumerate(parts):
        arrays[f"v{i}"], arrays[f"f{i}"] = p.vertices, p.faces
    tmp = entry.with_suffix(".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, entry)
    return parts, False


RESCALE_REPORTED = 10.0  # a file scaled by more than this factor (either way) is named in the summary


def load_source_mesh(path: Path, stable_pose: bool = False) -> tuple[trimesh.Trimesh, float]:
    """Read, check, repair and rescale a user's mesh file (``stable_pose``: after turning it
    onto the resting pose ``rest_pose`` finds).

    Returns:
        The mesh in metres, resting on z = 0, and the scale factor applied.

    Raises:
        MeshRejected: with the reason the file cannot be used.
    """
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as err:  # trimesh raises many types for unreadable files
        raise MeshRejected(f"not a readable mesh ({type(err).__name__}: {err})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshRejected("empty: no faces in the file")
    if len(mesh.faces) < 4 or len(mesh.vertices) < 4:
        raise MeshRejected(f"{len(mesh.faces)} face(s) on {len(mesh.vertices)} vertices: too few to enclose a solid")
    if not np.all(np.isfinite(mesh.vertices)):
        bad = int((~np.isfinite(mesh.vertices)).any(axis=1).sum())
        raise MeshRejected(f"{bad} vertices are NaN or infinite")
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    trimesh.repair.fix_normals(mesh)
    trimesh.repair.fill_holes(mesh)
    extent = float(np.max(mesh.extents)) if len(mesh.faces) else 0.0
    if not 1e-6 < extent < 1e4:
        raise MeshRejected(f"absurd size: widest extent {extent:g} (units unknown)")
    if mesh.convex_hull.volume < 1e-3 * extent**3:
        raise MeshRejected("zero volume: the mesh is flat or degenerate")
    if stable_pose:
        mesh = rest_pose(mesh)
        extent = float(np.max(mesh.extents))
    target = float(np.clip(extent, procedural.MIN_EXTENT, procedural.MAX_EXTENT))
    mesh, scale = procedural.normalise(mesh, target)
    return mesh, scale


def off_support(mesh: trimesh.Trimesh, com: np.ndarray, within: float = 0.001) -> bool:
    """Whether the plumb line of the centre of mass ``com`` misses the polygon of the mesh's
    vertices within ``within`` m of its lowest: a mesh lying so topples when set down."""
    from scipy.spatial import ConvexHull, QhullError

    z = mesh.vertices[:, 2]
    low = mesh.vertices[z < z.min() + within][:, :2]
    if len(low) < 3:
        return True
    try:
        edges = ConvexHull(low).equations  # rows (a, b, c): a x + b y + c <= 0 inside
    except QhullError:  # the lowest vertices on one line
        return True
    return bool((edges[:, :2] @ np.asarray(com)[:2] + edges[:, 2]).max() > 0)


def rest_pose(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh turned onto its most probable stable pose on a plane z = 0 (a face of its convex
    hull under its centre of mass; trimesh's ``compute_stable_poses``, deterministic).

    The centre of mass is the solid's where the mesh is watertight, else its convex hull's (an
    approximation: ``mass_properties`` later uses the union of the convex parts for such a mesh).
    """
    solid = mesh.is_watertight and mesh.volume > 0
    com = mesh.center_mass if solid else mesh.convex_hull.center_mass
    transforms, _ = mesh.compute_stable_poses(center_mass=com)  # most probable first
    posed = mesh.copy()
    posed.apply_transform(transforms[0])
    return posed


def mass_properties(mesh: trimesh.Trimesh, parts: list[trimesh.Trimesh], density: float) -> dict:
    """Mass (kg), centre of mass (m) and inertia about it (kg m^2) at ``density``.

    The watertight mesh is used where it is one; otherwise the union of its convex parts.
    """
    bodies = [mesh] if mesh.is_watertight and mesh.volume > 0 else parts
    volume = sum(b.volume for b in bodies)
    com = sum(b.volume * b.center_mass for b in bodies) / volume
    inertia = np.zeros((3, 3))
    for b in bodies:
        # moment_inertia is about the body's own centre of mass at unit density
        d = b.center_mass - com
        inertia += b.moment_inertia + b.volume * (d @ d * np.eye(3) - np.outer(d, d))
    mass = density * volume
    if mass < MIN_MASS:
        density *= MIN_MASS / mass
        mass = MIN_MASS
    inertia *= density
    return {
        "mass": float(mass),
        "com": [float(c) for c in com],
        # MuJoCo's fullinertia order: Ixx Iyy Izz Ixy Ixz Iyz
        "fullinertia": [float(inertia[i, j]) for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))],
    }


def check_spread(flag: str, spread: float) -> None:
    """Raise ValueError unless ``spread`` (the option ``--flag``) is in [0, 3]."""
    if not 0.0 <= spread <= 3.0:
        raise ValueError(f"--{flag} must be in [0, 3] (a factor of at most 8 either way), got {spread}")


def widen_physics(rng: np.random.Generator, obj: dict, mass_spread: float, friction_spread: float) -> None:
    """Scale one index entry's mass (and inertia) and its material's friction in place: mass
    times 2**u, u uniform in [-mass_spread, mass_spread], floored at MIN_MASS; friction times
    2**v, v uniform in [-friction_spread, friction_spread]. Draws nothing for a spread of 0,
    so a default build's objects are unchanged."""
    if mass_spread > 0:
        mass = max(MIN_MASS, obj["mass"] * 2.0 ** rng.uniform(-mass_spread, mass_spread))
        k = mass / obj["mass"]
        obj["mass"] = float(mass)
        obj["fullinertia"] = [float(i * k) for i in obj["fullinertia"]]
    if friction_spread > 0:
        f = obj["material"]["friction"] * 2.0 ** rng.uniform(-friction_spread, friction_spread)
        obj["material"]["friction"] = round(float(f), 3)


def _build_one(job: dict) -> dict:
    """Make one object: mesh, decomposition, files, index entry. Runs in a worker."""
    cfg: BuildConfig = job["cfg"]
    rng = np.random.default_rng(job["seed"])
    if job["path"] is None:
        mesh, info = procedural.make_object(rng, families=procedural.family_names(cfg.families))
        source, scale = f"procedural:{info['family']}", 1.0
    else:
        try:
            mesh, scale = load_source_mesh(Path(job["path"]), cfg.stable_pose)
        except MeshRejected as err:
            return {"skipped": job["path"], "reason": str(err)}
        source = job["source"]  # relative to the source folder: no path of the machine that built it
    parts, cached = decompose(mesh, cfg.coacd, Path(cfg.cache))
    material = materials.draw_material(rng)
    props = {"material": material, **mass_properties(mesh, parts, material["density"])}
    widen_physics(rng, props, cfg.mass_spread, cfg.friction_spread)
    folder = Path(cfg.out) / "meshes" / job["object_id"]
    folder.mkdir(parents=True, exist_ok=True)
    mesh.export(folder / "visual.stl")
    names = []
    for i, part in enumerate(parts):
        names.append(f"part_{i:02d}.stl")
        part.export(folder / names[-1])
    return {
        "object_id": job["object_id"],
        "split": job["split"],
        "source": source,
        "scale": scale,
        "extent": float(np.max(mesh.extents)),
        "visual": f"meshes/{job['object_id']}/visual.stl",
        "parts": [f"meshes/{job['object_id']}/{n}" for n in names],
        **props,
        "content_hash": mesh_hash(mesh, cfg.coacd),
        "cached": cached,
        "path": job["path"],
        "off_support": job["path"] is not None and off_support(mesh, np.asarray(props["com"])),
    }


def _jobs(cfg: BuildConfig) -> list[dict]:
    seeds = np.random.SeedSequence(cfg.seed).spawn(cfg.n if cfg.source == "procedural" else 0)
    if cfg.source == "procedural":
        return [
            {"cfg": cfg, "path": None, "seed": seeds[i], "object_id": f"proc_{i:04d}",
             "split": "test" if i % TEST_EVERY == TEST_EVERY - 1 else "train"}
            for i in range(cfg.n)
        ]
    root = Path(cfg.source)
    files = sorted(p for p in root.rglob("*") if p.is_file())
    jobs = []
    for path in files:
        rel = path.relative_to(root).as_posix()
        # A stable id and split from the file's relative path: adding files keeps old splits.
        digest = hashlib.sha256(f"{cfg.seed}:{rel}".encode()).hexdigest()
        split = "test" if int(digest[:8], 16) / 2**32 < cfg.test_fraction else "train"
        stem = "".join(c if c.isalnum() else "_" for c in path.stem)[:40]
        jobs.append({"cfg": cfg, "path": str(path), "source": rel, "seed": int(digest[8:16], 16),
                     "object_id": f"{stem}_{digest[:6]}", "split": split})
    return jobs


def recorded_config(cfg: BuildConfig) -> dict:
    """What decided the objects, for objects.json: not where they were written, the cache or the
    workers, and for an import the source folder's name, not its path."""
    d = json.loads(json.dumps(dataclasses.asdict(cfg)))
    for k in ("out", "cache", "workers"):
        d.pop(k)
    if cfg.families == "classic" or cfg.source != "procedural":
        d.pop("families")  # as recorded before other families existed
    for k in ("mass_spread", "friction_spread", "stable_pose"):
        if not d[k]:
            d.pop(k)  # as recorded before the option existed
    if cfg.source != "procedural":
        d["source"] = Path(cfg.source).resolve().name
    return d


def _write_index(cfg: BuildConfig, out: Path, objects: list[dict]) -> None:
    config = recorded_config(cfg)
    index = {"index_version": INDEX_VERSION, "source": config["source"], "config": config, "objects": objects}
    tmp = out / (INDEX_NAME + ".tmp")
    tmp.write_text(json.dumps(index, indent=1))
    os.replace(tmp, out / INDEX_NAME)


def run(cfg: BuildConfig) -> dict:
    """Build the object set described by ``cfg``; returns the build summary."""
    start = time.perf_counter()
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = _jobs(cfg)
    skipped = []
    if cfg.source != "procedural":
        keep = []
        for job in jobs:
            if Path(job["path"]).suffix.lower() in MESH_SUFFIXES:
                keep.append(job)
            else:
                skipped.append({"skipped": job["path"], "reason": "not a mesh file type trimesh reads"})
        jobs = keep
    workers = cfg.workers or os.cpu_count() or 1
    results = []
    from tqdm import tqdm

    with multiprocessing.get_context("fork").Pool(min(workers, max(len(jobs), 1))) as pool:
        bar = tqdm(pool.imap(_build_one, jobs), total=len(jobs), unit="obj", desc="build-assets",
                   mininterval=0.1 if sys.stderr.isatty() else 30)
        for result in bar:
            (skipped if "skipped" in result else results).append(result)
    for s in skipped:
        log.warning("skipped %s: %s", s["skipped"], s["reason"])
    objects = [{k: v for k, v in r.items() if k not in ("cached", "path", "off_support")} for r in results]
    rescaled = [{"file": r["path"], "scale": r["scale"]} for r in results
                if r["path"] and not 1 / RESCALE_REPORTED <= r["scale"] <= RESCALE_REPORTED]
    if objects:  # a build that made nothing leaves an existing index as it was
        _write_index(cfg, out, objects)
    return {
        "imported": len(results),
        "skipped": skipped,
        "decomposed": sum(not r["cached"] for r in results),
        "cached": sum(r["cached"] for r in results),
        "train": sum(r["split"] == "train" for r in results),
        "test": sum(r["split"] == "test" for r in results),
        "rescaled": rescaled,
        "off_support": [r["path"] for r in results if r["off_support"]],
        "seconds": time.perf_counter() - start,
    }


def main(argv: list[str] | None = None) -> int:
    headless()  # before mujoco loads
    p = parser(BuildConfig, prog="build-assets", description=__doc__.split("\n\n")[0])
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    try:
        cfg = build(BuildConfig, args)
    except ValueError as err:
        print(f"build-assets: error: {err}", file=sys.stderr)
        return 2
    summary = run(cfg)
    print(f"imported {summary['imported']} objects ({summary['train']} train, {summary['test']} test), "
          f"skipped {len(summary['skipped'])}; decomposed {summary['decomposed']}, "
          f"from cache {summary['cached']}; {summary['seconds']:.1f} s")
    for s in summary["skipped"]:
        print(f"  skipped {s['skipped']}: {s['reason']}")
    for r in summary["rescaled"]:
        print(f"  rescaled {r['file']} by {r['scale']:.3g} to fit 3-12 cm (units unknown: check it is the object you meant)")
    if summary["off_support"]:
        n = len(summary["off_support"])
        print(f"  {n} of {summary['imported']} meshes lie off their support as their files give them and topple when "
              f"dropped, so frames are drawn while they fall" + ("; --stable-pose turns each onto a face it rests on"
                                                                 if not cfg.stable_pose else ""))
    if not summary["imported"]:
        source = "the procedural draws" if cfg.source == "procedural" else f"the files in {cfg.source}"
        why = (f"none of the {len(summary['skipped'])} of {source} made an object (reasons above)"
               if summary["skipped"] else f"{cfg.source} holds no files")
        print(f"build-assets: error: {why}, so no object set was written to {cfg.out}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
