"""Many workcells in one MuJoCo Warp model: every world its own object, all worlds one structure.

    >>> worlds = BatchedWorkcells(objects, nworld=4, device="cpu")   # pip install '.[gpu]'
    >>> worlds.place([0, 0, 3, 7])             # world w holds objects[k]
    >>> worlds.set_state(qpos, qvel, ctrl)     # (N, nq), (N, nv), (N, nu)
    >>> worlds.step(100)
    >>> worlds.qpos                            # (N, nq)

MuJoCo Warp (the GPU MuJoCo of MuJoCo's developers) advances every world of one model at
once, and the worlds share every array's layout. Objects differ in their convex parts, so the
object body carries as many part slots as the most divided object of the set, and each world
points its slots at its own object's meshes (a batched ``geom_dataid``; a slot at -1 is absent
from that world). Whatever else the object decides is batched per world too and copied from
the object's own compiled workcell (``envs.workcell.build_model``): each part's pose, size,
bounds, friction and contact softness, the body's mass, inertia and inverse weights, the
probe's contact pairs. Every mesh of the set is also held by a geom of the world body that
cannot collide: without a geom that may collide, the compiler builds no convex hull for a
mesh, and MuJoCo Warp's mesh contacts need one.

Physics only: no rendering, no primitives. Warp runs in float32 where C MuJoCo runs in
float64, so a world follows its object's own workcell closely, not to the bit
(tests/envs/test_batched.py measures how closely).
"""

from __future__ import annotations

import mujoco
import numpy as np

from pushgrasp.assets.index import ObjectEntry
from pushgrasp.envs.workcell import ASSETS, build_model

# The fields an object decides, per part slot, per body or dof (the whole array), per probe pair.
PART_FIELDS = ("geom_pos", "geom_quat", "geom_size", "geom_aabb", "geom_rbound", "geom_friction",
               "geom_solref", "geom_solimp", "geom_margin", "geom_gap")
BODY_FIELDS = ("body_mass", "body_ipos", "body_iquat", "body_inertia", "body_invweight0", "body_subtreemass",
               "dof_invweight0")
PAIR_FIELDS = ("pair_solref", "pair_solimp", "pair_friction")
HOLDER_Z = -5.0  # m: where the mesh-holding geoms of the world body sit, far below the table


def _import_warp():
    try:
        import mujoco_warp
        import warp
    except ImportError as err:
        raise ImportError("the batched workcells need MuJoCo Warp: pip install '.[gpu]'") from err
    return warp, mujoco_warp


def union_model(objects: list[ObjectEntry]) -> tuple[mujoco.MjModel, int]:
    """The workcell with an object body of as many part slots as the most divided of ``objects``,
    every part mesh of every object among its assets. Returns the model and the slot count."""
    slots = max(len(obj.parts) for obj in objects)
    spec = mujoco.MjSpec.from_file(str(ASSETS / "scene.xml"))
    for k, obj in enumerate(objects):
        for i, part in enumerate(obj.parts):
            spec.add_mesh(name=f"o{k}_p{i}", file=str(part))
            spec.worldbody.add_geom(name=f"hold_o{k}_p{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"o{k}_p{i}",
                                    contype=1, conaffinity=0, group=5, pos=[0, 0, HOLDER_Z])
    body = spec.worldbody.add_body(name="object", pos=[0, 0, 0])
    body.add_freejoint(name="object")
    first = objects[0]
    body.mass, body.ipos, body.fullinertia = first.mass, list(first.com), list(first.fullinertia)
    body.explicitinertial = True
    for i in range(slots):
        k = next(k for k, obj in enumerate(objects) if len(obj.parts) > i)  # any mesh compiles the slot
        body.add_geom(name=f"object_part{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"o{k}_p{i}",
                      group=3, density=0, condim=6)
        spec.add_pair(name=f"probe_part{i}", geomname1="probe", geomname2=f"object_part{i}", condim=3)
    model = spec.compile()
    for g in range(model.ngeom):
        if model.geom(g).name.startswith("hold_"):
            model.geom_contype[g] = 0  # the hull is built; now the holder never collides
    return model, slots


def object_rows(model: mujoco.MjModel, slots: int, k: int, obj: ObjectEntry) -> dict[str, np.ndarray]:
    """The per-world rows of every batched field for a world holding ``obj`` (``k``-th of the set)."""
    own = build_model(obj)
    first_slot, own_first = model.geom("object_part0").id, own.geom("object_part0").id
    parts = len(obj.parts)
    rows = {"geom_dataid": model.geom_dataid.copy()}
    rows["geom_dataid"][first_slot:first_slot + slots] = -1
    rows["geom_dataid"][first_slot:first_slot + parts] = [model.mesh(f"o{k}_p{i}").id for i in range(parts)]
    for f in PART_FIELDS:
        rows[f] = getattr(model, f).copy()
        rows[f][first_slot:first_slot + parts] = getattr(own, f)[own_first:own_first + parts]
    for f in BODY_FIELDS:
        rows[f] = getattr(own, f).copy()
    for f in PAIR_FIELDS:
        rows[f] = getattr(model, f).copy()
        rows[f][:parts] = getattr(own, f)[:parts]
    return rows


class BatchedWorkcells:
    """``nworld`` workcells on one device, each holding one of ``objects`` (see ``place``).

    Args:
        objects: the objects the worlds may hold.
        nworld: how many worlds step together.
        device: a Warp device ("cpu", "cuda:0"; None: Warp's default).
        nconmax, njmax: contacts and constraint rows each world may hold.
    """

    def __init__(self, objects: list[ObjectEntry], nworld: int, device: str | None = None,
                 nconmax: int = 64, njmax: int = 256):
        wp, mjw = _import_warp()
        self._wp, self._mjw = wp, mjw
        self.objects, self.nworld = list(objects), nworld
        self.device = wp.get_device(device)
        self.model, self.slots = union_model(self.objects)
        self._rows = [object_rows(self.model, self.slots, k, obj) for k, obj in enumerate(self.objects)]
        self.held = np.zeros(nworld, dtype=int)
        with wp.ScopedDevice(self.device):
            self._m = mjw.put_model(self.model, batch_sizes={f: nworld for f in self._rows[0]})
            self._d = mjw.put_data(self.model, mujoco.MjData(self.model), nworld=nworld,
                                   nconmax=nconmax * nworld, njmax=njmax)
        self.place(np.zeros(nworld, dtype=int))

    def place(self, held: np.ndarray) -> None:
        """World w holds ``objects[held[w]]`` from now on (its state is not changed)."""
        held = np.asarray(held, dtype=int)
        if held.shape != (self.nworld,) or held.min() < 0 or held.max() >= len(self.objects):
            raise ValueError(f"place takes one object index in [0, {len(self.objects)}) per world, got {held}")
        self.held = held.copy()
        for f in self._rows[0]:
            arr = getattr(self._m, f)
            stacked = np.stack([self._rows[k][f] for k in held])
            arr.assign(stacked.reshape(arr.numpy().shape).astype(arr.numpy().dtype))

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray, ctrl: np.ndarray) -> None:
        """Every world's joint positions (N, nq), velocities (N, nv) and controls (N, nu)."""
        self._d.qpos.assign(np.asarray(qpos, dtype=np.float32))
        self._d.qvel.assign(np.asarray(qvel, dtype=np.float32))
        self._d.ctrl.assign(np.asarray(ctrl, dtype=np.float32))

    def step(self, n: int) -> None:
        """Advance every world ``n`` physics steps."""
        with self._wp.ScopedDevice(self.device):
            for _ in range(n):
                self._mjw.step(self._m, self._d)

    @property
    def qpos(self) -> np.ndarray:
        return self._d.qpos.numpy().astype(np.float64)

    @property
    def qvel(self) -> np.ndarray:
        return self._d.qvel.numpy().astype(np.float64)

    @property
    def ctrl(self) -> np.ndarray:
        return self._d.ctrl.numpy().astype(np.float64)
