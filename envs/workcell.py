"""The Baxter-like workcell: arm, gripper, fingertip force, table, overhead camera, one object.

    >>> import numpy as np
    >>> from pushgrasp.assets.index import load_objects
    >>> from pushgrasp.envs.workcell import Workcell
    >>> cell = Workcell(load_objects().objects[0])
    >>> cell.reset(np.random.default_rng(0))
    >>> rgb = cell.render_rgb()                      # (256, 256, 3) uint8, arm out of view

The table frame is the world frame: origin at the centre of the table top, z up, metres.
Everything here is driven through ``follow`` (joint waypoints played back at the control
rate), so the primitives in ``envs.primitives`` are the only place that says what a grasp,
a push or a poke is.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import time
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from pushgrasp.assets.index import ObjectEntry
from pushgrasp.assets.materials import probe_stiffness
from pushgrasp.envs.appearance import Appearance
from pushgrasp.envs.camera import Camera
from pushgrasp.envs.render import OffscreenRenderer

log = logging.getLogger(__name__)

ASSETS = Path(__file__).resolve().parent.parent / "assets" / "baxter"
ARM_JOINTS = ("s0", "s1", "e0", "e1", "w0", "w1", "w2")
FINGER_JOINTS = ("finger_l", "finger_r")
CONTROL_TICK = 0.02  # s, between changes of the servo targets (50 Hz)
IMAGE_SIZE = 256  # px, full overhead frame
TCP_TO_TIP = 0.018  # m, from the tcp site down to the lowest point of the fingers (probe)
# A posture with the hand above the table centre pointing down; IK starts here and its
# null space is pulled towards it, so solutions stay on one elbow-up branch.
NOMINAL_Q = np.array([0.397, -1.117, -0.538, 1.805, 0.278, 0.958, 1.313])
REST_SPEED, REST_SPIN = 0.005, 0.05  # m/s and rad/s below which the object counts as at rest (Workcell.settle)
_DAMPING = 1e-4 * np.eye(6)  # IK's damped least squares
_EYE7 = np.eye(7)
# The arm folded back over its pedestal, outside the camera's view of the table.
HOME_Q = np.array([-1.5, -0.8, 0.0, 1.8, 0.0, 0.6, 0.0])
OBJECT_REGION = 0.15  # m: objects are dropped with their centre in [-0.15, 0.15]^2
RAY_TOP = 0.5  # m, height from which surface_heights casts its rays
RAY_GROUPS = np.array([1, 0, 0, 1, 0, 0], np.uint8)  # the table (group 0) and object parts (3)
PROBE_IMPEDANCE = 0.95  # MuJoCo impedance of the probe-object contact, the same at every depth,
# so the force grows linearly with the probe's depth into the object

_GL_LOGGED = False


def moving(velocity: np.ndarray, speed: float = REST_SPEED, spin: float = REST_SPIN) -> np.ndarray:
    """Whether an object of ``velocity`` ((..., 6): linear m/s, angular rad/s, as
    ``Workcell.object_velocity``, or a dataset's rows of them) moves at ``speed`` or faster, or
    turns at ``spin`` or faster: ``Workcell.at_rest``'s test, negated."""
    v = np.asarray(velocity, dtype=np.float64)
    return (np.linalg.norm(v[..., :3], axis=-1) >= speed) | (np.linalg.norm(v[..., 3:], axis=-1) >= spin)


class PhysicsError(RuntimeError):
    """The simulation diverged; the message names MuJoCo's warning. Discard the episode."""


class IKError(ValueError):
    """An end-effector target the arm cannot reach; the message gives target and residual."""


def _log_gl_renderer() -> None:
    global _GL_LOGGED
    if _GL_LOGGED:
        return
    _GL_LOGGED = True
    try:
        from OpenGL import GL

        log.info("GL_RENDERER: %s (MUJOCO_GL=%s)", GL.glGetString(GL.GL_RENDERER).decode(),
                 os.environ.get("MUJOCO_GL"))
    except Exception as err:  # logging only; rendering itself reports real failures
        log.info("GL_RENDERER unknown (%s)", err)


def rotation_degrees(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Angle (degrees) of the rotation between quaternions (w, x, y, z) ``q0`` and ``q1``, over
    their last axis (two poses, or rows of them)."""
    dot = np.clip(np.abs((np.asarray(q0) * np.asarray(q1)).sum(axis=-1)), 0.0, 1.0)
    return np.degrees(2 * np.arccos(dot))


def top_down_rotation(yaw: float) -> np.ndarray:
    """(3, 3) hand orientation pointing down, fingers closing along (cos yaw, sin yaw, 0)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.column_stack([[-s, c, 0.0], [c, s, 0.0], [0.0, 0.0, -1.0]])


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Path fraction at time fractions ``s`` in [0, 1] of a min-jerk motion (rest to rest)."""
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def path_points(waypoints: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points (len(s), D) at arc-length fractions ``s`` in [0, 1] along the polyline ``waypoints`` (K, D)."""
    seg = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    total = seg.sum()
    if len(seg) == 0 or total == 0:
        return np.repeat(waypoints[-1:], len(s), axis=0)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    dist = np.asarray(s) * total
    i = np.clip(np.searchsorted(cum, dist, side="right") - 1, 0, len(seg) - 1)
    frac = np.where(seg[i] > 0, (dist - cum[i]) / np.where(seg[i] > 0, seg[i], 1.0), 1.0)
    return waypoints[i] + frac[:, None] * (waypoints[i + 1] - waypoints[i])


def build_model(obj: ObjectEntry | None) -> mujoco.MjModel:
    """Compile the workcell, with ``obj`` as a free body named 'object' (or no object)."""
    spec = mujoco.MjSpec.from_file(str(ASSETS / "scene.xml"))
    if obj is not None:
        body = spec.worldbody.add_body(name="object", pos=[0, 0, 0])
        body.add_freejoint(name="object")
        body.mass = obj.mass
        body.ipos = list(obj.com)
        body.fullinertia = list(obj.fullinertia)
        body.explicitinertial = True
        mat = obj.material
        spec.add_mesh(name="object_visual", file=str(obj.visual))
        body.add_geom(name="object_visual", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="object_visual",
                      contype=0, conaffinity=0, group=2, rgba=mat["rgba"], density=0)
        for i, part in enumerate(obj.parts):
            spec.add_mesh(name=f"object_part{i}", file=str(part))
            # Group 3 is not drawn; an opaque rgba lets mj_ray see the part (rays skip alpha 0).
            body.add_geom(name=f"object_part{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"object_part{i}",
                          group=3, rgba=[0.5, 0.5, 0.5, 1], density=0, condim=6,
                          # rolling friction: without it near-round objects never come to rest
                          friction=[mat["friction"], 0.01, 0.002], solref=mat["solref"],
                          solimp=list(mat["solimp"]) + [0.5, 2.0])
            spec.add_pair(name=f"probe_part{i}", geomname1="probe", geomname2=f"object_part{i}", condim=3)
    try:
        model = spec.compile()
    except ValueError as err:  # mujoco's compile errors
        if obj is None:
            raise
        raise ValueError(f"object {obj.object_id} (from {obj.source}) does not compile in the workcell: "
                         f"{str(err).strip().splitlines()[0]}") from None
    if obj is not None:
        _set_probe_pairs(model, probe_stiffness(obj.material))
    return model


def _set_probe_pairs(m: mujoco.MjModel, stiffness: float) -> None:
    """Give every probe-object pair the contact stiffness ``stiffness`` N/mm, whatever the object's mass.

    MuJoCo's soft contact is defined in acceleration: at a constant impedance d, a timeconst
    tc gives a normal force of depth / ((1 - d) tc^2 A) where A, the contact's inverse
    effective mass, is approximated by the two bodies' ``body_invweight0``. Solving for tc
    makes the probe's spring the material's, not the object's mass. Friction is what MuJoCo's
    own mixing would give the pair (element-wise maximum); the pair's condim is 3 (set in
    build_model), for which that approximation of A holds without torsional or rolling terms.
    """
    probe = m.geom("probe").id
    inv_mass = m.body_invweight0[m.geom_bodyid[probe], 0] + m.body_invweight0[m.body("object").id, 0]
    timeconst = float(np.sqrt(1.0 / ((1 - PROBE_IMPEDANCE) * stiffness * 1000.0 * inv_mass)))
    if timeconst < 2 * m.opt.timestep:  # MuJoCo would clamp it and the contact would read softer
        raise ValueError(f"probe stiffness {stiffness} N/mm needs a contact timeconst of {timeconst * 1000:.2f} ms "
                         f"for this object, below twice the {m.opt.timestep * 1000:.0f} ms timestep")
    for p in range(m.npair):
        part = m.pair_geom2[p]
        fr = np.maximum(m.geom_friction[probe], m.geom_friction[part])
        m.pair_friction[p] = [fr[0], fr[0], fr[1], fr[2], fr[2]]
        m.pair_solref[p] = [timeconst, 1.0]
        m.pair_solimp[p] = [PROBE_IMPEDANCE, PROBE_IMPEDANCE, 0.001, 0.5, 2.0]


class Workcell:
    """One simulated workcell holding one object.

    Args:
        obj: the object on the table (None for an empty table).
        image_size: side of the square overhead frame, px.
        sleep: MuJoCo's sleeping on: the object, once at rest on the table, is not simulated
            (its contacts with the table neither found nor solved) until something awake
            touches it. The arm never sleeps (MuJoCo keeps actuated trees awake).
    """

    def __init__(self, obj: ObjectEntry | None, image_size: int = IMAGE_SIZE, sleep: bool = False):
        self.obj = obj
        self.sleep = sleep
        self.model = build_model(obj)
        if sleep:  # before any MjData: one made earlier would keep the static bodies' frames unset
            self.model.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        self.data = mujoco.MjData(self.model)
        self._ik = mujoco.MjData(self.model)
        m = self.model
        self.arm_qpos = np.array([m.jnt_qposadr[m.joint(j).id] for j in ARM_JOINTS])
        self.arm_dof = np.array([m.jnt_dofadr[m.joint(j).id] for j in ARM_JOINTS])
        self.arm_act = np.array([m.actuator(j).id for j in ARM_JOINTS])
        self.finger_qpos = np.array([m.jnt_qposadr[m.joint(j).id] for j in FINGER_JOINTS])
        self.finger_act = np.array([m.actuator(j).id for j in FINGER_JOINTS])
        self.arm_range = m.jnt_range[[m.joint(j).id for j in ARM_JOINTS]].copy()
        self.tcp = m.site("tcp").id
        self.probe_tip = m.site("probe_tip").id
        self.sensor = {name: m.sensor_adr[m.sensor(name).id] for name in ("pad_l", "pad_r", "probe")}
        self.object_body = m.body("object").id if obj is not None else -1
        self.object_qpos = m.jnt_qposadr[m.joint("object").id] if obj is not None else -1
        self.object_geoms = {g for g in range(m.ngeom) if m.geom_bodyid[g] == self.object_body}
        self.table_geom = m.geom("table").id
        self.object_visual = m.geom("object_visual").id if obj is not None else -1
        self._light = m.light("top").id
        self._fixed_look = (m.geom_rgba.copy(), m.light_diffuse.copy(), m.light_dir.copy(),
                            m.vis.headlight.ambient.copy(), m.vis.headlight.diffuse.copy())
        finger = m.jnt_range[m.joint(FINGER_JOINTS[0]).id]
        self.finger_closed, self.finger_open = float(finger[0]), float(finger[1])  # m, from the centre line
        self.image_size = image_size
        self._renderer: OffscreenRenderer | None = None
        self._frame: tuple | None = None  # geom poses drawn, rgb, height
        mujoco.mj_forward(m, self.data)
        self.camera = Camera.from_model(m, self.data, "overhead", image_size, image_size)
        self.n_steps = 0  # physics steps taken, for the physics-floor benchmark
        self.step_seconds = 0.0

    # ------------------------------------------------------------------ state
    def reset(self, rng: np.random.Generator, pose: tuple[float, float, float] | None = None,
              settle: float = 0.2) -> tuple[float, float, float]:
        """Arm home, gripper open, object dropped at ``pose`` = (x m, y m, yaw rad) or a random one.

        Returns the pose used. The object is set on the table in its resting orientation
        (as built) and left to settle for ``settle`` s.
        """
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.set_arm(HOME_Q, open_gripper=True)
        if pose is None:
            x, y = rng.uniform(-OBJECT_REGION, OBJECT_REGION, 2)
            pose = (float(x), float(y), float(rng.uniform(0, 2 * np.pi)))
        if self.obj is not None:
            a = self.object_qpos
            d.qpos[a:a + 3] = [pose[0], pose[1], 0.002]
            d.qpos[a + 3:a + 7] = [np.cos(pose[2] / 2), 0, 0, np.sin(pose[2] / 2)]
        mujoco.mj_forward(m, d)
        self.run(settle)
        return pose

    def object_velocity(self) -> np.ndarray:
        """(6,) the object's linear (m/s) and angular (rad/s) velocity, from its free joint."""
        dof = self.model.jnt_dofadr[self.model.joint("object").id]
        return self.data.qvel[dof:dof + 6].copy()

    def at_rest(self, speed: float = REST_SPEED, spin: float = REST_SPIN) -> bool:
        """Whether the object moves slower than ``speed`` m/s and turns slower than ``spin`` rad/s
        (``moving``'s test, on this object now)."""
        return not moving(self.object_velocity(), speed, spin)

    def settle(self, limit: float, speed: float = REST_SPEED, spin: float = REST_SPIN, chunk: float = 0.02) -> float:
        """Let the object come to rest: run ``chunk`` s at a time, at most ``limit`` s, until
        it is ``at_rest(speed, spin)``. Returns the time run, s."""
        if self.obj is None:
            return 0.0
        waited = 0.0
        while waited < limit - 1e-9:
            if self.at_rest(speed, spin):
                break
            self.run(chunk)
            waited += chunk
        return waited

    def set_arm(self, q: np.ndarray, open_gripper: bool | None = None) -> None:
        """Place the arm at joint angles ``q`` (rad) at rest, with the servos holding it there."""
        d = self.data
        d.qpos[self.arm_qpos] = q
        d.qvel[self.arm_dof] = 0
        d.ctrl[self.arm_act] = q
        if open_gripper is not None:
            w = self.finger_open if open_gripper else self.finger_closed
            d.qpos[self.finger_qpos] = w
            d.ctrl[self.finger_act] = w
        mujoco.mj_forward(self.model, d)

    @property
    def control_steps(self) -> int:
        """Physics steps between changes of the servo targets (CONTROL_TICK at the model's timestep)."""
        return self.ticks(CONTROL_TICK)

    def ticks(self, seconds: float) -> int:
        """Physics steps in ``seconds`` at the model's timestep (at least one)."""
        return max(1, int(round(seconds / self.model.opt.timestep)))

    def identity(self) -> dict:
        """What identifies the scene, for a shard's ``inputs``: the hash of the robot's and the
        scene's MJCF files, the timestep, the overhead camera, and sleeping when it is on."""
        h = hashlib.sha256()
        for name in sorted(p.name for p in ASSETS.glob("*.xml")):
            h.update(name.encode() + b"\0" + (ASSETS / name).read_bytes())
        out = {"scene_hash": h.hexdigest()[:24], "timestep": float(self.model.opt.timestep),
               "camera": {"name": "overhead", "position": [round(float(v), 6) for v in self.camera.t],
                          "fovy_deg": float(self.model.cam_fovy[self.model.camera("overhead").id]),
                          "image_size": self.image_size}}
        if self.sleep:  # only then, so that every earlier shard's identity reads as it did
            out["sleep_tolerance"] = float(self.model.opt.sleep_tolerance)
        return out

    def table_half_size(self) -> np.ndarray:
        """(2,) m, half the table top's sides, from the table geom."""
        return self.model.geom_size[self.table_geom][:2].copy()

    def object_pose(self) -> np.ndarray:
        """(7,) object position (m) and quaternion (w, x, y, z) in the table frame."""
        a = self.object_qpos
        return self.data.qpos[a:a + 7].copy()

    def object_height(self) -> float:
        """Current top of the object above the table, m, from its contact geoms' AABBs."""
        d = self.data
        return float(max(d.geom_xpos[g][2] + self.model.geom_rbound[g] for g in self.object_geoms))

    def surface_heights(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Height (N,) m of the first contact surface (object parts or table) straight below
        each table point of ``xy`` (N, 2), and the geom (N,) int it belongs to (-1: none):
        what a range sensor on the wrist would measure. The camera's depth sees the visual
        mesh; this sees the convex parts that touch."""
        m, d = self.model, self.data
        heights, geoms = np.full(len(xy), -np.inf), np.full(len(xy), -1)
        gid = np.zeros(1, np.int32)
        down = np.array([0.0, 0.0, -1.0])
        for i, (x, y) in enumerate(np.asarray(xy, dtype=float)):
            dist = mujoco.mj_ray(m, d, np.array([x, y, RAY_TOP]), down, RAY_GROUPS, 1, -1, gid)
            if dist >= 0:
                heights[i], geoms[i] = RAY_TOP - dist, gid[0]
        return heights, geoms

    def finger_opening(self) -> float:
        """Distance between the finger pads, m."""
        return float(self.data.qpos[self.finger_qpos].sum())

    def touch(self) -> dict[str, float]:
        """Normal force (N) on each fingertip pad and on the poke probe."""
        return {k: float(self.data.sensordata[a]) for k, a in self.sensor.items()}

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.data.site_xpos[self.tcp].copy(), self.data.site_xmat[self.tcp].reshape(3, 3).copy()

    # ------------------------------------------------------------------ physics
    def step(self, n: int) -> None:
        """Advance ``n`` physics steps; raise PhysicsError if MuJoCo warned (e.g. diverged)."""
        m, d = self.model, self.data
        # The warning counters as bytes: one array read (iterating d.warning costs ~90 us), and
        # comparing bytes is a few times cheaper than comparing arrays, on every control tick.
        before = d.warning.number.tobytes()
        dt = m.opt.timestep
        t_expected = d.time + n * dt
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, n)
        self.step_seconds += time.perf_counter() - t0
        self.n_steps += n
        # MuJoCo resets a diverged state itself (so NaNs never show); a warning counter
        # that grew, or a clock that went back, is how the divergence is seen.
        after = d.warning.number
        if after.tobytes() != before:
            grew = np.flatnonzero(after > np.frombuffer(before, after.dtype))
            if len(grew):
                raise PhysicsError(f"MuJoCo warning {mujoco.mjtWarning(int(grew[0])).name} at t={d.time:.3f} s")
        if d.time < t_expected - 0.5 * dt:
            raise PhysicsError(f"simulation was reset at t={d.time:.3f} s (diverged)")

    def run(self, duration: float, until: Callable[[], bool] | None = None) -> bool:
        """Hold the current controls for ``duration`` s. ``until`` runs after every control
        tick's steps (the last maybe fewer); returning True stops the hold there. Returns
        whether it was stopped."""
        n = self.ticks(duration)
        chunk = n if until is None else self.control_steps
        while n > 0:
            k = min(n, chunk)
            self.step(k)
            n -= k
            if until is not None and until():
                return True
        return False

    def follow(self, waypoints: np.ndarray, duration: float,
               on_tick: Callable[[], bool | None] | None = None, linear: bool = False,
               tick_steps: int | None = None, profile: np.ndarray | None = None) -> bool:
        """Play joint waypoints (K, 7) rad back over ``duration`` s.

        Timing is min-jerk (smooth start and stop), or constant speed along the path when
        ``linear``; the targets change every ``tick_steps`` physics steps. ``profile`` gives
        the path fraction of each tick's target instead (``duration`` is then unused).

        The servos' targets move along the piecewise-linear joint path from the first to the
        last waypoint; the first should be where the targets are now. ``on_tick`` runs after
        every control tick; returning True stops the motion there (the arm holds its current
        target). Returns whether it was stopped early.
        """
        waypoints = np.atleast_2d(waypoints)
        tick_steps = tick_steps or self.control_steps
        if profile is not None:
            s = np.asarray(profile, float)
        else:
            ticks = self.control_ticks(duration, tick_steps)
            s = np.arange(1, ticks + 1) / ticks
            if not linear:
                s = min_jerk(s)
        for q in path_points(waypoints, s):
            self.data.ctrl[self.arm_act] = q
            self.step(tick_steps)
            if on_tick is not None and on_tick():
                return True
        return False

    def control_ticks(self, duration: float, tick_steps: int | None = None) -> int:
        """Control ticks ``follow`` plays a motion of ``duration`` s in."""
        return max(1, int(round(duration / ((tick_steps or self.control_steps) * self.model.opt.timestep))))

    def gripper(self, opening: float, duration: float = 0.25) -> None:
        """Command each finger to ``opening`` m from the centre line, force-limited, and wait."""
        self.data.ctrl[self.finger_act] = opening
        self.run(duration)

    # ------------------------------------------------------------------ kinematics
    def solve_ik(self, pos: np.ndarray, yaw: float, seed: np.ndarray | None = None,
                 site: str = "tcp", tol: float = 5e-4, max_iters: int = 200, flip: bool = True) -> np.ndarray:
        """Joint angles (7,) rad that put ``site`` at ``pos`` (m), pointing down at ``yaw`` rad.

        Damped least squares on the site Jacobian, joint limits clamped, null space pulled
        towards ``NOMINAL_Q``. A parallel gripper is symmetric, so ``yaw`` and ``yaw + pi``
        are both tried (unless ``flip`` is False, for a site on one finger): first the one
        nearer the ``seed``'s hand orientation, so a path seeded from its last point never
        turns the wrist half a turn.

        Raises:
            IKError: neither orientation is reachable within ``tol``.
        """
        pos = np.asarray(pos, dtype=float)
        yaws = [yaw, yaw + np.pi] if flip else [yaw]
        if flip and seed is not None and self._closing_axis(seed, site) @ [np.cos(yaw), np.sin(yaw)] < 0:
            yaws.reverse()
        best = None
        for y in yaws:
            q, err = self._dls(pos, top_down_rotation(y), seed, site, tol, max_iters)
            if err < tol:
                return q
            best = err if best is None else min(best, err)
        raise IKError(f"IK cannot reach {site} at ({pos[0]:.3f}, {pos[1]:.3f}, {pos[2]:.3f}) m, "
                      f"yaw {np.rad2deg(yaw):.0f} deg: residual {best * 1000:.1f} mm")

    def _closing_axis(self, q: np.ndarray, site: str) -> np.ndarray:
        """Planar direction (2,) along which the fingers close with the arm at ``q``."""
        m, d = self.model, self._ik
        d.qpos[self.arm_qpos] = q
        mujoco.mj_kinematics(m, d)
        return d.site_xmat[m.site(site).id].reshape(3, 3)[:2, 1]  # top_down_rotation's 2nd column

    def _dls(self, pos, rot, seed, site, tol, max_iters) -> tuple[np.ndarray, float]:
        # Each iteration is a few dozen small numpy operations around three MuJoCo calls, so
        # their count is the cost: buffers are made once, and no operation changes a result
        # (the same products, sums and solve as a plainer loop would do, bit for bit).
        m, d = self.model, self._ik
        sid = m.site(site).id
        q = (NOMINAL_Q if seed is None else np.asarray(seed)).copy()
        d.qpos[self.finger_qpos] = self.data.qpos[self.finger_qpos]  # sites on the fingers move with them
        lo, hi = self.arm_range[:, 0], self.arm_range[:, 1]
        jac = np.zeros((6, m.nv))
        jacp, jacr = jac[:3], jac[3:]  # row blocks: contiguous, as mj_jacSite wants them
        rhs = np.empty((6, 8))  # the residual, then J: one solve gives both
        site_pos, site_mat = d.site_xpos[sid], d.site_xmat[sid].reshape(3, 3)  # views, updated in place
        rot_a, rot_b = rot[[2, 0, 1]], rot[[1, 2, 0]]
        err = np.inf
        for _ in range(max_iters):
            d.qpos[self.arm_qpos] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            e_pos = pos - site_pos
            # Orientation error: half the sum of the columns' cross products (site_mat_i x rot_i).
            e_rot = 0.5 * (site_mat[[1, 2, 0]] * rot_a - site_mat[[2, 0, 1]] * rot_b).sum(axis=1)
            # The angle between the orientations (the cross products vanish at a half turn too).
            angle = np.arccos(min(max((float((site_mat * rot).sum()) - 1) / 2, -1.0), 1.0))
            err = max(math.sqrt(e_pos @ e_pos), 0.05 * angle)
            if err < tol * 0.5:
                break
            mujoco.mj_jacSite(m, d, jacp, jacr, sid)
            J = jac[:, self.arm_dof]  # column-major (6, 7), the layout the products below have always had
            rhs[:3, 0], rhs[3:, 0], rhs[:, 1:] = e_pos, e_rot, J
            # The damped pseudo-inverse step, and the null-space projector pulling towards NOMINAL_Q.
            sol = np.linalg.solve(J @ J.T + _DAMPING, rhs)
            dq = J.T @ sol[:, 0] + (_EYE7 - J.T @ sol[:, 1:]) @ (0.1 * (NOMINAL_Q - q))
            q = np.minimum(np.maximum(q + np.minimum(np.maximum(dq, -0.3), 0.3), lo), hi)
        return q, float(err)

    def line_waypoints(self, start: np.ndarray, end: np.ndarray, yaw: float, seed: np.ndarray,
                       spacing: float = 0.02, site: str = "tcp", flip: bool = True) -> np.ndarray:
        """Joint waypoints (K, 7) moving ``site`` on a straight line, ``spacing`` m apart."""
        n = max(1, int(np.ceil(np.linalg.norm(np.asarray(end) - start) / spacing)))
        qs, q = [], seed
        for s in np.linspace(0, 1, n + 1):
            q = self.solve_ik(np.asarray(start) + s * (np.asarray(end) - start), yaw, seed=q, site=site, flip=flip)
            qs.append(q)
        return np.array(qs)

    def set_appearance(self, look: Appearance) -> None:
        """Draw the scene with ``look`` from now on (``envs.appearance``; FIXED restores it)."""
        m = self.model
        rgba, diffuse, direction, ambient, head = self._fixed_look
        m.geom_rgba[:] = rgba
        m.light_diffuse[:], m.light_dir[:] = diffuse, direction
        m.vis.headlight.ambient[:], m.vis.headlight.diffuse[:] = ambient, head
        if look.table_rgb is not None:
            m.geom_rgba[self.table_geom, :3] = look.table_rgb
        if look.light_diffuse is not None:
            m.light_diffuse[self._light] = look.light_diffuse
            m.light_dir[self._light] = look.light_dir
        if look.ambient is not None:
            m.vis.headlight.ambient[:], m.vis.headlight.diffuse[:] = look.ambient, look.headlight
        if look.object_rgb is not None and self.object_visual >= 0:
            m.geom_rgba[self.object_visual, :3] = look.object_rgb
        mujoco.mj_kinematics(m, self.data)  # the light's direction in the world
        self._frame = None  # the kept frame was drawn with the old look

    # ------------------------------------------------------------------ camera
    @property
    def renderer(self) -> OffscreenRenderer:
        if self._renderer is None:
            self._renderer = OffscreenRenderer(self.model, self.image_size, self.image_size, "overhead")
            _log_gl_renderer()
        return self._renderer

    def render_rgb(self) -> np.ndarray:
        """(H, W, 3) uint8 overhead RGB."""
        return self.render_rgb_height()[0]

    def render_height(self) -> np.ndarray:
        """(H, W) float32 height above the table (m) seen by the overhead camera (from depth)."""
        return self.render_rgb_height()[1]

    def render_rgb_height(self) -> tuple[np.ndarray, np.ndarray]:
        """Both of the above from one draw. The frame is kept while the geoms' poses stay
        as they were drawn, so asking again for an unchanged scene costs nothing."""
        d = self.data
        if self._frame is not None and np.array_equal(self._frame[0], d.geom_xpos) \
                and np.array_equal(self._frame[1], d.geom_xmat):
            return self._frame[2].copy(), self._frame[3].copy()
        rgb, depth = self.renderer.rgb_depth(d)
        # The camera looks straight down, so z-depth maps to height directly.
        height = (self.camera.t[2] - depth).astype(np.float32)
        self._frame = (d.geom_xpos.copy(), d.geom_xmat.copy(), rgb, height)
        return rgb.copy(), height.copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


# Workcells a process keeps at least (about 2.6 MB each; they draw through the process's one
# MjrContext): three times the shipped set's 80 training objects, in the memory that 80
# workcells with an MjrContext each took (docs/benchmarks.md, "Peak memory").
CACHED_WORKCELLS = 256
WORKCELL_BYTES = 2.6e6  # resident memory of one such workcell, measured (docs/benchmarks.md)
WORKCELL_MEMORY_SHARE = 0.25  # of the machine's memory, the most all processes' workcells take by default


def workcell_bound(objects: int, processes: int) -> int:
    """Workcells each of ``processes`` keeps by default: one for every one of ``objects`` it may
    meet, so that none is built twice (an episode draws its object at random, and on a larger
    set than the bound about one episode in (1 - bound / objects) builds one again), as long as
    all processes' workcells fit in a quarter of the machine's memory; never fewer than
    CACHED_WORKCELLS."""
    try:
        memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):  # no sysconf here: the fixed bound
        return CACHED_WORKCELLS
    fits = int(WORKCELL_MEMORY_SHARE * memory / max(1, processes) / WORKCELL_BYTES)
    return max(CACHED_WORKCELLS, min(objects, fits))


class WorkcellCache:
    """The workcells of the objects met last, at most ``size``: ``cache.get(obj)`` builds one on a
    miss and closes the least recently used beyond the bound. A rebuilt workcell behaves as the
    one it replaces (``reset`` sets its whole state), so the bound changes no result. ``built``
    counts the workcells it has built; ``sleep`` is each workcell's (``Workcell``)."""

    def __init__(self, size: int | None = None, sleep: bool = False):
        import collections

        self.size, self.cells, self.built = size or CACHED_WORKCELLS, collections.OrderedDict(), 0
        self.sleep = sleep

    def get(self, obj: ObjectEntry) -> Workcell:
        cell = self.cells.pop(obj.object_id, None)
        if cell is None:
            cell = Workcell(obj, sleep=self.sleep)
            self.built += 1
        self.cells[obj.object_id] = cell
        while len(self.cells) > self.size:
            self.cells.popitem(last=False)[1].close()
        return cell
