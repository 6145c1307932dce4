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

``run`` plays the project's own episode code in the worlds, unchanged: each world's episode
runs on a workcell of its own state, and its ``step`` calls are served by the batch. Warp
runs in float32 where C MuJoCo runs in float64, so a world follows its object's own workcell
closely, not to the bit (tests/envs/test_batched.py measures how closely).

Its overhead frames are drawn by the CPU renderer from each world's workcell (``render="cpu"``,
the default) or by MuJoCo Warp's batched renderer, every world that asks for one in one draw
(``render="warp"``): for that the object body also carries a visual slot, each world pointing
it at its own object's visual mesh and colour, as the workcell draws it.
"""

from __future__ import annotations

import copy
import functools
import time
from collections.abc import Callable, Iterable, Iterator

import mujoco
import numpy as np

from pushgrasp.assets.index import ObjectEntry
from pushgrasp.envs.appearance import FIXED
from pushgrasp.envs.workcell import ASSETS, PhysicsError, Workcell, WorkcellCache, build_model

# The fields an object decides, per part slot, per body or dof (the whole array), per probe pair.
PART_FIELDS = ("geom_pos", "geom_quat", "geom_size", "geom_aabb", "geom_rbound", "geom_friction",
               "geom_solref", "geom_solimp", "geom_margin", "geom_gap")
BODY_FIELDS = ("body_mass", "body_ipos", "body_iquat", "body_inertia", "body_invweight0", "body_subtreemass",
               "dof_invweight0")
PAIR_FIELDS = ("pair_solref", "pair_solimp", "pair_friction")
VISUAL_FIELDS = ("geom_pos", "geom_quat", "geom_size", "geom_aabb", "geom_rbound", "geom_rgba")  # the visual slot's
HOLDER_Z = -5.0  # m: where the mesh-holding geoms of the world body sit, far below the table
RENDERERS = ("cpu", "warp")
DEPTH_RANGE = 4.0  # m: MuJoCo Warp's depth image is clamped to [0, 1] of its scale; the camera sees ~1 m


def check_warp() -> None:
    """Raise ValueError, naming the extra to install, where MuJoCo Warp is missing."""
    try:
        import mujoco_warp  # noqa: F401
        import warp  # noqa: F401
    except ImportError:
        raise ValueError("--backend warp needs MuJoCo Warp: pip install 'pushgrasp[gpu]'") from None


def _import_warp():
    check_warp()
    import mujoco_warp
    import warp

    warp.config.quiet = True  # no banner
    warp.config.log_level = warp.LOG_WARNING  # nor a line per kernel module loaded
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
        spec.add_mesh(name=f"o{k}_visual", file=str(obj.visual))
    body = spec.worldbody.add_body(name="object", pos=[0, 0, 0])
    body.add_freejoint(name="object")
    first = objects[0]
    body.mass, body.ipos, body.fullinertia = first.mass, list(first.com), list(first.fullinertia)
    body.explicitinertial = True
    # drawn, never colliding, as build_model's: what the batched renderer shows of each world's object
    body.add_geom(name="object_visual", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="o0_visual",
                  contype=0, conaffinity=0, group=2, rgba=first.material["rgba"], density=0)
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
    visual, own_visual = model.geom("object_visual").id, own.geom("object_visual").id
    rows["geom_dataid"][visual] = model.mesh(f"o{k}_visual").id
    for f in VISUAL_FIELDS:
        rows.setdefault(f, getattr(model, f).copy())[visual] = getattr(own, f)[own_visual]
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
        nconmax, njmax: contacts and constraint rows each world may hold; a world that needs
            more is reported by ``overflowed`` (and ``run`` fails its step).
        render: who draws the overhead frames in ``run``: "cpu" (each world's workcell) or
            "warp" (MuJoCo Warp's batched renderer, ``frames``).
        image_size: side of the frames ``frames`` draws, px (the workcell's).
    """

    def __init__(self, objects: list[ObjectEntry], nworld: int, device: str | None = None,
                 nconmax: int = 128, njmax: int = 1024, render: str = "cpu", image_size: int | None = None):
        if render not in RENDERERS:
            raise ValueError(f"render must be one of {', '.join(RENDERERS)}, got {render!r}")
        wp, mjw = _import_warp()
        self._wp, self._mjw = wp, mjw
        self.objects, self.nworld = list(objects), nworld
        self.device = wp.get_device(device)
        self.model, self.slots = union_model(self.objects)
        self._rows = [object_rows(self.model, self.slots, k, obj) for k, obj in enumerate(self.objects)]
        self.held = np.full(nworld, -1)
        self.step_seconds = 0.0  # s spent stepping, for the collect summary
        with wp.ScopedDevice(self.device):
            self._m = mjw.put_model(self.model, batch_sizes={f: nworld for f in self._rows[0]})
            self._m.opt.warn_overflow = 0  # reported per world by overflowed(), not printed
            self._d = mjw.put_data(self.model, mujoco.MjData(self.model), nworld=nworld,
                                   nconmax=nconmax * nworld, njmax=njmax)
        self.render = render
        self._rc = None
        if render == "warp":
            from pushgrasp.envs.workcell import IMAGE_SIZE

            size = image_size or IMAGE_SIZE
            with wp.ScopedDevice(self.device):  # the scene.xml look: no shadows, no textures, as drawn on the CPU
                self._rc = mjw.create_render_context(self.model, nworld=nworld, cam_res=(size, size),
                                                     render_rgb=True, render_depth=True, cam_active=["overhead"],
                                                     use_textures=False, use_shadows=False)
                self._rgb = wp.zeros((nworld, size, size), dtype=wp.vec3)
                self._depth = wp.zeros((nworld, size, size), dtype=float)
        self.place(np.zeros(nworld, dtype=int))

    def place(self, held: np.ndarray) -> None:
        """World w holds ``objects[held[w]]`` from now on (its state is not changed)."""
        held = np.asarray(held, dtype=int)
        if held.shape != (self.nworld,) or held.min() < 0 or held.max() >= len(self.objects):
            raise ValueError(f"place takes one object index in [0, {len(self.objects)}) per world, got {held}")
        for w, k in enumerate(held):
            self.place_one(w, int(k), force=True)

    def place_one(self, w: int, k: int, force: bool = False) -> None:
        """World ``w`` holds ``objects[k]`` from now on; the other worlds are not touched."""
        if self.held[w] == k and not force:
            return
        self.held[w] = k
        for f, row in self._rows[k].items():
            view = getattr(self._m, f)[w]
            like = view.numpy()
            view.assign(row.reshape(like.shape).astype(like.dtype))

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray, ctrl: np.ndarray,
                  warmstart: np.ndarray | None = None) -> None:
        """Every world's joint positions (N, nq), velocities (N, nv) and controls (N, nu), and
        the constraint solver's warm start (N, nv; kept as it is when None)."""
        self._d.qpos.assign(np.asarray(qpos, dtype=np.float32))
        self._d.qvel.assign(np.asarray(qvel, dtype=np.float32))
        self._d.ctrl.assign(np.asarray(ctrl, dtype=np.float32))
        if warmstart is not None:
            self._d.qacc_warmstart.assign(np.asarray(warmstart, dtype=np.float32))

    def step(self, n: int) -> None:
        """Advance every world ``n`` physics steps."""
        t0 = time.perf_counter()
        with self._wp.ScopedDevice(self.device):
            for _ in range(n):
                self._mjw.step(self._m, self._d)
            self._wp.synchronize_device(self.device)
        self.step_seconds += time.perf_counter() - t0

    def _host(self, name: str) -> np.ndarray:
        return getattr(self._d, name).numpy().astype(np.float64)

    @property
    def qpos(self) -> np.ndarray:
        return self._host("qpos")

    @property
    def qvel(self) -> np.ndarray:
        return self._host("qvel")

    @property
    def ctrl(self) -> np.ndarray:
        return self._host("ctrl")

    def overflowed(self) -> np.ndarray:
        """(N,) bool: the worlds that ran out of contacts or constraint rows since the last call."""
        flags = self._d.overflow.numpy()
        self._d.overflow.zero_()
        return flags != 0

    @property
    def warmstart(self) -> np.ndarray:
        return self._host("qacc_warmstart")

    def frames(self) -> tuple[np.ndarray, np.ndarray]:
        """Every world's overhead frame of the state it holds, drawn at once by MuJoCo Warp's
        renderer (``render="warp"``): RGB (N, H, W, 3) uint8 and the depth along the camera's
        axis (N, H, W) float32 m, row 0 at the top, as the workcell's renderer gives them."""
        if self._rc is None:
            raise ValueError('frames needs BatchedWorkcells(..., render="warp")')
        wp, mjw = self._wp, self._mjw
        with wp.ScopedDevice(self.device):
            mjw.kinematics(self._m, self._d)  # the geoms where each world's state puts them
            mjw.camlight(self._m, self._d)  # and the camera and lights (a frame may come before any step)
            mjw.refit_bvh(self._m, self._d, self._rc)  # else the rays look for them where they were
            mjw.render(self._m, self._d, self._rc)
            mjw.get_rgb(self._rc, 0, self._rgb)
            mjw.get_depth(self._rc, 0, DEPTH_RANGE, self._depth)
        rgb = np.clip(np.rint(self._rgb.numpy() * 255.0), 0, 255).astype(np.uint8)
        return rgb, (self._depth.numpy() * DEPTH_RANGE).astype(np.float32)

    def run(self, jobs: Iterable[tuple[int, Callable[[Workcell], object]]],
            cells: WorkcellCache) -> Iterator[tuple[int, object, int]]:
        """Run each job ``(k, fn)``, ``fn(cell)`` on a workcell of ``objects[k]``, in the worlds:
        yields ``(job number, what fn returned or raised, physics steps it took)`` as each job ends.
        ``cells`` must hold every object's workcell without closing one (its views share the
        renderer): a ``WorkcellCache`` at least as large as ``objects``.

        ``fn`` is the code that runs on one workcell (an episode of ``episodes.tasks``), unchanged:
        each world's job runs as a greenlet on a workcell of its own state (``world_cell``),
        and every ``cell.step(n)`` hands over to this loop, which steps all worlds at once to
        the nearest end of a world's request, writes each finished world's state back into
        its workcell, and resumes it. A world whose job ends takes the next job. Worlds whose
        state turned non-finite get ``PhysicsError`` raised at their step, as a diverged
        C simulation would. The order of results depends on the jobs and nworld alone.
        """
        import greenlet

        if cells.size < len(self.objects):
            raise ValueError(f"run needs a workcell cache of at least {len(self.objects)} objects, got {cells.size}")
        driver = greenlet.getcurrent()
        queue = iter(enumerate(jobs))
        active: dict[int, list] = {}  # world -> [greenlet, cell, job number, steps asked, steps left]
        fresh: set[int] = set()
        framing: set[int] = set()  # worlds waiting for their frame (render="warp")
        done: list[tuple[int, object, int]] = []

        def resume(w: int, error: Exception | None = None, value=None) -> None:
            job = active[w]
            try:
                if error is not None:
                    asked = job[0].throw(error)
                else:  # a frame goes back as what the job's ask returns; a job starts with no value
                    asked = job[0].switch() if value is None else job[0].switch(value)
            except Exception as err:  # the job raised: that is its outcome
                done.append((active.pop(w)[2], err, job[1].n_steps))
                return
            if job[0].dead:
                done.append((active.pop(w)[2], asked, job[1].n_steps))
                return
            if asked is _FRAME:
                framing.add(w)
            else:
                job[3] = job[4] = asked
            fresh.add(w)

        def ask_frame():
            return driver.switch(_FRAME)

        def start(w: int) -> None:
            while w not in active:
                nxt = next(queue, None)
                if nxt is None:
                    return
                i, (k, fn) = nxt
                self.place_one(w, k)
                cell = world_cell(cells.get(self.objects[k]), ask_frame if self.render == "warp" else None)
                cell.step = driver.switch  # cell.step(n) hands n to this loop and waits
                active[w] = [greenlet.greenlet(functools.partial(fn, cell)), cell, i, 0, 0]
                resume(w)

        # the state as this loop last read or wrote it; the controls change only by its uploads
        qpos, qvel, ctrl, warm = self.qpos, self.qvel, self.ctrl, self.warmstart
        for w in range(self.nworld):
            start(w)
        dt = self.model.opt.timestep

        def upload() -> None:
            for w in fresh:
                d = active[w][1].data
                qpos[w], qvel[w], ctrl[w], warm[w] = d.qpos, d.qvel, d.ctrl, d.qacc_warmstart
            self.set_state(qpos, qvel, ctrl, warm)
            fresh.clear()

        while active:
            while framing:  # drawn together, each from the state its workcell holds now
                upload()
                rgb, depth = self.frames()
                waiting = sorted(framing)
                framing.clear()
                for w in waiting:
                    camera = active[w][1].camera
                    resume(w, value=(rgb[w], (camera.t[2] - depth[w]).astype(np.float32)))
                    start(w)
            if not active:
                break
            if fresh:
                upload()
            n = min(job[4] for job in active.values())
            self.step(n)
            qpos, qvel, warm = self.qpos, self.qvel, self.warmstart
            overflowed = self.overflowed()
            for w in sorted(active):
                job = active[w]
                job[4] -= n
                if job[4] > 0:
                    continue
                cell, d = job[1], job[1].data
                cell.n_steps += job[3]
                d.time += job[3] * dt
                if overflowed[w]:  # the reason names no world: the data must not depend on which ran it
                    resume(w, PhysicsError(f"out of contacts or constraint rows at t={d.time:.3f} s"))
                elif not (np.isfinite(qpos[w]).all() and np.isfinite(qvel[w]).all()):
                    resume(w, PhysicsError(f"state not finite at t={d.time:.3f} s"))
                else:
                    d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = qpos[w], qvel[w], warm[w]
                    mujoco.mj_forward(cell.model, d)
                    resume(w)
                start(w)
            yield from done
            done.clear()
        yield from done


_FRAME = object()  # what a world's job hands the batch to ask for its frame (render="warp")


def world_cell(cell: Workcell, frame: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None) -> Workcell:
    """A workcell of ``cell``'s object with a state of its own; the model, the renderer and the
    IK scratch are shared (a world's job uses them only between its steps). Its look
    (``set_appearance``) is its own too: kept, and put on the shared model just before each
    of its frames is drawn. With ``frame``, its frames (RGB, height) come from that instead
    of the CPU renderer, in the scene's fixed look."""
    if frame is None:
        _ = cell.renderer  # made once on the object's workcell, so that every world's view shares it
    view = copy.copy(cell)
    view.data = mujoco.MjData(cell.model)
    mujoco.mj_forward(cell.model, view.data)
    view._frame = None
    view.n_steps, view.step_seconds = 0, 0.0
    look = [None]

    def set_appearance(appearance) -> None:
        if frame is not None and appearance is not FIXED:
            raise ValueError("the batched renderer draws the scene's fixed look; --appearance random needs "
                             "the CPU renderer")
        look[0] = appearance
        view._frame = None

    def render_rgb_height():
        if frame is not None:
            return frame()
        if look[0] is not None:
            Workcell.set_appearance(view, look[0])
        return Workcell.render_rgb_height(view)

    view.set_appearance, view.render_rgb_height = set_appearance, render_rgb_height
    return view
