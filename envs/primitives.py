"""The three primitives, defined once: ``grasp``, ``push``, ``poke``.

    >>> cell = Workcell(obj); cell.reset(rng)
    >>> grasp(cell, 0.02, -0.01, np.deg2rad(40)).success
    >>> push(cell, -0.1, 0.0, 0.05, 0.0, 0.015).displacement
    >>> poke(cell, 0.0, 0.0).response                # (slope N/mm, intercept N)

``collect`` and ``evaluate-in-sim`` both call these; neither has its own version.

The approach from the arm's home pose is not simulated: each primitive starts with the arm
placed kinematically at its pre-contact pose above the workspace (``APPROACH_Z``, clear of
the tallest object), and ends by placing it back at home, out of the camera's view, so
the next image shows the table alone. Everything in between (descent, contact, closing,
lifting, pushing, pressing) is simulated physics under the joint servos.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from envs.workcell import FINGER_CLOSED, FINGER_OPEN, HOME_Q, TCP_TO_TIP, Workcell

APPROACH_Z = 0.17  # m, tcp height before descending; fingertips then clear a 0.12 m object
GRASP_TIP_Z = 0.0005  # m, height of the probe (the fingers' lowest point) when they close;
# the finger boxes then end 3.5 mm above the table and reach the sides of a flat object
LIFT_Z = 0.15  # m, tcp height after lifting
LIFT_SUCCESS = 0.05  # m, the object's rise that counts as lifted
CLOSED_FULLY = 0.004  # m, a pad gap below this means the fingers met: nothing held
PUSH_SPEED = 0.25  # m/s, tcp speed along a push
SETTLE = 0.3  # s, time for the object to come to rest after a push
POKE_START = 0.002  # m, the probe starts its press this far above the seen surface
POKE_TRAVEL = 0.008  # m, commanded travel of the probe over the press
POKE_SPEED = 0.016  # m/s, constant press speed
POKE_TICK_STEPS = 5  # physics steps per force sample: 10 ms, so T = 50 samples
POKE_FORCE_LIMIT = 15.0  # N, the press stops descending at this force
POKE_CONTACT = 0.1  # N, force above which a sample counts as in contact
POKE_SAMPLES = int(round(POKE_TRAVEL / POKE_SPEED / (POKE_TICK_STEPS * 0.002)))


@dataclasses.dataclass(frozen=True)
class GraspOutcome:
    success: bool
    reason: str  # 'held', 'closed on nothing', 'not lifted', 'dropped'
    lift: float  # m, the object's rise at the end
    opening: float  # m, gap between the pads at the end
    pad_force: tuple[float, float]  # N, left and right pad normal force at the end


@dataclasses.dataclass(frozen=True)
class PushOutcome:
    pose_before: np.ndarray  # (7,) object position m, quaternion (w, x, y, z)
    pose_after: np.ndarray  # (7,)
    displacement: float  # m, planar distance the object's origin moved
    rotation: float  # rad, change of the object's yaw, wrapped to [-pi, pi]
    contact: bool  # whether the object moved more than 5 mm or turned more than 3 deg


@dataclasses.dataclass(frozen=True)
class PokeOutcome:
    force: np.ndarray  # (T,) N, probe force at each sample (every 10 ms)
    depth: np.ndarray  # (T,) mm, commanded probe travel below the seen surface
    response: tuple[float, float]  # (slope N/mm, intercept N) of force against depth in contact
    contact: bool  # whether at least 3 samples were in contact
    surface_z: float  # m, the surface height the camera saw under the poke point


def yaw_of(quat: np.ndarray) -> float:
    w, x, y, z = quat
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def _descend_to(cell: Workcell, x: float, y: float, z: float, yaw: float, duration: float,
                site: str = "tcp") -> np.ndarray:
    """Place the arm above (x, y) at APPROACH_Z and move ``site`` straight down to z."""
    top = np.array([x, y, APPROACH_Z + (0 if site == "tcp" else -TCP_TO_TIP)])
    flip = site == "tcp"  # the tcp is symmetric between the fingers; the probe is not
    q_top = cell.solve_ik(top, yaw, site=site, flip=flip)
    cell.set_arm(q_top)
    path = np.array([q_top, cell.solve_ik([x, y, z], yaw, seed=q_top, site=site, flip=flip)])
    cell.follow(path, duration)
    cell.run(0.06)  # let the servos catch up with the last target (~1 mm)
    return path[-1]


def grasp(cell: Workcell, x: float, y: float, theta: float) -> GraspOutcome:
    """Grasp at table point (x, y) m with the fingers closing along angle ``theta`` rad.

    Descend with the gripper open, close with the gripper's force limit, lift to LIFT_Z.
    Success: the object rose at least LIFT_SUCCESS and sits between the pads (they did not
    meet). The arm goes home afterwards and the object falls back.
    """
    z0 = cell.object_pose()[2]
    cell.gripper(FINGER_OPEN, duration=0.0)
    q = _descend_to(cell, x, y, GRASP_TIP_Z + TCP_TO_TIP, theta, duration=0.35)
    cell.gripper(FINGER_CLOSED, duration=0.25)
    path = np.array([q, cell.solve_ik([x, y, LIFT_Z], theta, seed=q)])
    cell.follow(path, 0.3)
    cell.run(0.1)
    lift = float(cell.object_pose()[2] - z0)
    opening = cell.finger_opening()
    touch = cell.touch()
    if opening < CLOSED_FULLY:
        reason = "closed on nothing" if lift < LIFT_SUCCESS / 2 else "dropped"
    elif lift >= LIFT_SUCCESS:
        reason = "held"
    else:
        reason = "not lifted"
    outcome = GraspOutcome(success=reason == "held", reason=reason, lift=lift, opening=opening,
                           pad_force=(touch["pad_l"], touch["pad_r"]))
    cell.set_arm(HOME_Q, open_gripper=True)
    return outcome


def push(cell: Workcell, x_start: float, y_start: float, x_final: float, y_final: float,
         z: float) -> PushOutcome:
    """Push from (x_start, y_start) to (x_final, y_final) m with the closed fingers' lowest
    point at height z m above the table, the palm's long side across the push.

    The arm then goes home and the object is left SETTLE s to come to rest.
    """
    before = cell.object_pose()
    direction = np.array([x_final - x_start, y_final - y_start])
    length = float(np.linalg.norm(direction))
    yaw = float(np.arctan2(direction[1], direction[0]) + np.pi / 2)
    cell.gripper(FINGER_CLOSED, duration=0.0)
    cell.set_arm(cell.data.qpos[cell.arm_qpos], open_gripper=False)
    tcp_z = z + TCP_TO_TIP
    q = _descend_to(cell, x_start, y_start, tcp_z, yaw, duration=0.3)
    path = cell.line_waypoints(np.array([x_start, y_start, tcp_z]), np.array([x_final, y_final, tcp_z]), yaw, q)
    cell.follow(path, max(0.2, length / PUSH_SPEED) * 1.5)  # min-jerk peaks at 1.9x mean speed
    up = np.array([path[-1], cell.solve_ik([x_final, y_final, APPROACH_Z], yaw, seed=path[-1])])
    cell.follow(up, 0.2)
    cell.set_arm(HOME_Q, open_gripper=True)
    cell.run(SETTLE)
    after = cell.object_pose()
    disp = float(np.linalg.norm(after[:2] - before[:2]))
    rot = float((yaw_of(after[3:]) - yaw_of(before[3:]) + np.pi) % (2 * np.pi) - np.pi)
    return PushOutcome(pose_before=before, pose_after=after, displacement=disp, rotation=rot,
                       contact=disp > 0.005 or abs(rot) > np.deg2rad(3))


def fit_response(force: np.ndarray, depth: np.ndarray) -> tuple[tuple[float, float], bool]:
    """Least-squares line force = slope * depth + intercept over the in-contact samples that
    precede the force limit. Returns ((slope N/mm, intercept N), contact)."""
    inside = force > POKE_CONTACT
    if inside.any():
        stop = np.argmax(force >= POKE_FORCE_LIMIT) if (force >= POKE_FORCE_LIMIT).any() else len(force) - 1
        inside[stop + 1:] = False
    if inside.sum() < 3:
        return (0.0, 0.0), False
    slope, intercept = np.polyfit(depth[inside], force[inside], 1)
    return (float(slope), float(intercept)), True


def _free_yaw(cell: Workcell, height: np.ndarray, x: float, y: float) -> float:
    """A yaw that puts the other (right) finger over bare table while the left fingertip
    pokes (x, y): of 16 directions, the one whose finger footprint is lowest."""
    span = 2 * FINGER_OPEN + 0.008  # m, from the left fingertip to the right one, open
    best, best_h = 0.0, np.inf
    for yaw in np.arange(16) * (np.pi / 8):
        axis = np.array([np.cos(yaw), np.sin(yaw)])
        spots = np.array([x, y]) - axis * span + np.outer([-0.012, 0, 0.012], [-axis[1], axis[0]])
        uv = np.clip(cell.camera.table_to_pixel(spots).astype(int), 0, cell.image_size - 1)
        h = float(height[uv[:, 1], uv[:, 0]].max())
        if h < best_h - 1e-4:
            best, best_h = float(yaw), h
    return best


def poke(cell: Workcell, x: float, y: float) -> PokeOutcome:
    """Press the left fingertip (the probe) down into the object at (x, y) m at constant speed.

    The gripper is open and turned so the right finger is over bare table. The press starts
    POKE_START above the surface the overhead depth sees at (x, y), is commanded
    POKE_TRAVEL down at POKE_SPEED, and stops descending once the probe reads
    POKE_FORCE_LIMIT, holding while the trace completes.
    """
    height = cell.render_height()
    uv = np.clip(cell.camera.table_to_pixel([[x, y]])[0].astype(int), 0, cell.image_size - 1)
    surface_z = float(height[uv[1], uv[0]])
    yaw = _free_yaw(cell, height, x, y)
    cell.gripper(FINGER_OPEN, duration=0.0)
    start = surface_z + POKE_START
    q = _descend_to(cell, x, y, start, yaw, duration=0.3, site="probe_tip")
    bottom = cell.solve_ik([x, y, start - POKE_TRAVEL], yaw, seed=q, site="probe_tip", flip=False)
    force: list[float] = []
    depth: list[float] = []
    dz = POKE_SPEED * POKE_TICK_STEPS * cell.model.opt.timestep

    def sample() -> bool:
        force.append(cell.touch()["probe"])
        depth.append((len(force) * dz - POKE_START) * 1000.0)
        return force[-1] >= POKE_FORCE_LIMIT

    stopped = cell.follow(np.array([q, bottom]), POKE_SAMPLES * POKE_TICK_STEPS * cell.model.opt.timestep,
                          on_tick=sample, linear=True, tick_steps=POKE_TICK_STEPS)
    if stopped:  # hold the reached target; the commanded depth stays where it stopped
        held = depth[-1]
        while len(force) < POKE_SAMPLES:
            cell.step(POKE_TICK_STEPS)
            force.append(cell.touch()["probe"])
            depth.append(held)
    force_a, depth_a = np.array(force, dtype=np.float32), np.array(depth, dtype=np.float32)
    response, contact = fit_response(force_a, depth_a)
    cell.set_arm(HOME_Q, open_gripper=True)
    return PokeOutcome(force=force_a, depth=depth_a, response=response, contact=contact, surface_z=surface_z)
