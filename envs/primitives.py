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

from pushgrasp.envs.workcell import HOME_Q, TCP_TO_TIP, Workcell, min_jerk

APPROACH_Z = 0.17  # m, tcp height before descending; fingertips then clear a 0.12 m object
GRASP_TIP_Z = 0.0005  # m, height of the probe (the fingers' lowest point) when they close;
# the finger boxes then end 3.5 mm above the table and reach the sides of a flat object
STRAIGHT_SPACING = 0.06  # m, between the IK waypoints of a straight descent
LIFT_Z = 0.15  # m, tcp height after lifting
LIFT_SUCCESS = 0.05  # m, the object's rise that counts as lifted
CLOSED_FULLY = 0.004  # m, a pad gap below this means the fingers met: nothing held
PUSH_SPEED = 0.25  # m/s, tcp speed along a push
SETTLE = 0.3  # s, time for the object to come to rest after a push
POKE_START = 0.0015  # m, the probe starts its press this far above the surface below it
POKE_DEPTH = 0.002  # m, commanded travel past that surface: less than the 3 mm by which the
# probe's tip leads the finger box, so the box never touches what the probe presses
POKE_TRAVEL = POKE_START + POKE_DEPTH  # m, commanded travel of the probe over the press
POKE_SAMPLES = 50  # force samples of a press, at constant speed
POKE_TICK = 0.01  # s, between force samples
POKE_FORCE_LIMIT = 15.0  # N, the press stops descending at this force
POKE_CONTACT = 0.05  # N, force above which a sample counts as in contact
POKE_FLAT = 0.0015  # m, largest height difference under the probe's disk: a spot flatter than this
POKE_MARGIN = 0.0005  # m, least gap between any other part of the gripper and the surface below
# it at the bottom of the press
POKE_YAWS = 16  # hand orientations tried for a poke
POKE_DILATE = 2  # px, how far the height map is widened before the gripper's footprint is checked
POKE_LEVEL_STEP = 0.005  # m, heights at which the columns above the gripper's footprint are looked at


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
    surface_z: float  # m, the contact surface's height under the probe where the press began


def yaw_of(quat: np.ndarray) -> float:
    w, x, y, z = quat
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def _descend_to(cell: Workcell, x: float, y: float, z: float, yaw: float, duration: float,
                site: str = "tcp", straight: bool = False, catch_up: float = 0.06,
                top_z: float = APPROACH_Z, profile: np.ndarray | None = None) -> np.ndarray:
    """Place the arm above (x, y) with the tcp at ``top_z`` and move ``site`` down to z:
    between the two end postures in joint space, or on a vertical line in the table frame
    when ``straight`` (the gripper then sweeps only the column above its footprint)."""
    top = np.array([x, y, top_z + (0 if site == "tcp" else -TCP_TO_TIP)])
    flip = site == "tcp"  # the tcp is symmetric between the fingers; the probe is not
    q_top = cell.solve_ik(top, yaw, site=site, flip=flip)
    cell.set_arm(q_top)
    if straight:
        path = cell.line_waypoints(top, np.array([x, y, z]), yaw, q_top, spacing=STRAIGHT_SPACING, site=site,
                                   flip=flip)
    else:
        path = np.array([q_top, cell.solve_ik([x, y, z], yaw, seed=q_top, site=site, flip=flip)])
    cell.follow(path, duration, profile=profile)
    cell.run(catch_up)  # let the servos catch up with the last target (~1 mm)
    return path[-1]


@dataclasses.dataclass(frozen=True)
class GraspSchedule:
    """How long each phase of a grasp runs, s, and whether it may end early."""

    settle: float = 0.2
    """The object dropped at reset comes to rest (at most this long when ``early``)."""
    descend: float = 0.35
    """From above the object down to the grasp height."""
    catch_up: float = 0.06
    """The servos catch up with the last target (~1 mm)."""
    close: float = 0.25
    """The fingers close (at most this long when ``early``)."""
    lift: float = 0.3
    """Up to LIFT_Z."""
    hold: float = 0.1
    """Held at LIFT_Z before the object's rise is read."""
    early: bool = False
    """End each phase when it has done its work: the settle when the object is at rest, the
    close when the fingers stop, and the grasp itself when the fingers met on closing
    (nothing lies between them, so nothing can be lifted: "closed on nothing")."""
    clearance: float | None = None
    """Start the descent with the fingertips this far (m) above the object's top, not at
    APPROACH_Z, and shorten it to keep its speed (None: always from APPROACH_Z)."""
    handover: float | None = None
    """Keep the descent's own timing only from where the fingertips are this far (m) above the
    object's top, and reach that point in ``rush`` times fewer control ticks, arriving with
    the same speed and acceleration (None: the whole descent as timed)."""
    rush: float = 2.0
    """How many times fewer ticks the descent takes above the handover."""
    drop: bool = False
    """End the lift and the hold at the control tick the fingers meet: nothing lies between
    them then, so the grasp has failed whatever follows (its reason is read then: "dropped"
    while the object is still up, where the whole lift and hold would read "closed on
    nothing" once it has fallen back)."""

    lifted: float | None = None
    """End the lift, and skip the hold, at the control tick the object has risen this far (m)
    with the pads apart (None: the whole lift and hold). At LIFT_SUCCESS or more the grasp is
    then read "held" there, not after the rest of the lift and the hold."""

    def descent(self, cell: Workcell, bottom: float) -> tuple[float, float]:
        """(tcp height the descent starts at, its duration s) for a descent to ``bottom``."""
        if self.clearance is None:
            return APPROACH_Z, self.descend
        top = min(APPROACH_Z, max(bottom, cell.object_height() + self.clearance + TCP_TO_TIP))
        return top, self.descend * (top - bottom) / (APPROACH_Z - bottom)

    def descent_profile(self, cell: Workcell, top: float, bottom: float, duration: float) -> np.ndarray | None:
        """Path fraction of each control tick's target for a descent of the tcp from ``top``
        to ``bottom`` (None: ``follow``'s min-jerk timing over ``duration``). With a
        handover, the ticks whose fingertips stay ``handover`` above the object are replaced
        by fewer, on a quintic that starts at rest and meets the min-jerk profile at the last
        of them in position, speed and acceleration; the rest are the min-jerk ticks as they were."""
        if self.handover is None:
            return None
        ticks = cell.control_ticks(duration)
        tau = np.arange(1, ticks + 1) / ticks
        s = min_jerk(tau)
        tips = top - TCP_TO_TIP - s * (top - bottom)  # the tcp's height is nearly linear along the path
        free = int(np.sum(tips >= cell.object_height() + self.handover))
        m = max(1, int(np.ceil(free / self.rush)))
        if free < 2 or m >= free:
            return s
        t1 = free / ticks
        end = np.array([s[free - 1], (30 * t1**2 - 60 * t1**3 + 30 * t1**4) / ticks,
                        (60 * t1 - 180 * t1**2 + 120 * t1**3) / ticks**2])  # per tick, per tick squared
        while True:  # p(t) = c3 t^3 + c4 t^4 + c5 t^5 on [0, m]; more ticks if it would go back
            a = np.array([[m**3, m**4, m**5], [3 * m**2, 4 * m**3, 5 * m**4], [6 * m, 12 * m**2, 20 * m**3]], float)
            c = np.linalg.solve(a, end)
            t = np.linspace(0, m, 64)
            if np.all(3 * c[0] * t**2 + 4 * c[1] * t**3 + 5 * c[2] * t**4 >= 0) or m + 1 >= free:
                break
            m += 1
        j = np.arange(1, m + 1, dtype=float)
        return np.concatenate([c[0] * j**3 + c[1] * j**4 + c[2] * j**5, s[free:]])

    def settle_phases(self) -> tuple[float, float]:
        """(s the object is left after the drop, s more at most until it is at rest)."""
        return (2 * EARLY_CHUNK, self.settle - 2 * EARLY_CHUNK) if self.early else (self.settle, 0.0)


SCHEDULES = {
    # every grasp dataset so far: each grasp the whole lift and hold
    "long": GraspSchedule(),
    # the object's settle cut to what it needs, the close ended when the fingers stop, and a
    # grasp ended at the tick its fingers met, before the lift or during it; the descent, lift
    # and hold kept: shorter ones changed more labels (docs/benchmarks.md, "Grasp schedule";
    # chosen on seed 100; the drop ending flipped none on seeds 200 and 300)
    "short": GraspSchedule(settle=0.06, early=True, drop=True),
}
EARLY_CHUNK = 0.01  # s, how often an early-ending phase checks whether it is done
FINGERS_STILL = 0.01  # m/s, finger speed below which the close is done


def _close(cell: Workcell, schedule: GraspSchedule) -> None:
    """Close the fingers with the gripper's force limit: the whole ``close`` time, or (early)
    until both fingers have stopped, on the object or on each other."""
    if not schedule.early:
        cell.gripper(cell.finger_closed, duration=schedule.close)
        return
    cell.gripper(cell.finger_closed, duration=0.0)
    dofs = cell.model.jnt_dofadr[cell.model.actuator_trnid[cell.finger_act, 0]]
    waited = 0.0
    while waited < schedule.close - 1e-9:
        cell.run(EARLY_CHUNK)
        waited += EARLY_CHUNK
        if waited >= 2 * EARLY_CHUNK and np.abs(cell.data.qvel[dofs]).max() < FINGERS_STILL:
            return


def grasp(cell: Workcell, x: float, y: float, theta: float,
          schedule: GraspSchedule = SCHEDULES["long"]) -> GraspOutcome:
    """Grasp at table point (x, y) m with the fingers closing along angle ``theta`` rad.

    Descend with the gripper open, close with the gripper's force limit, lift to LIFT_Z.
    Success: the object rose at least LIFT_SUCCESS and sits between the pads (they did not
    meet). The arm goes home afterwards and the object falls back. ``schedule``: how long
    each phase runs (``SCHEDULES``).
    """
    z0 = cell.object_pose()[2]
    cell.gripper(cell.finger_open, duration=0.0)
    bottom = GRASP_TIP_Z + TCP_TO_TIP
    top, descend = schedule.descent(cell, bottom)
    q = _descend_to(cell, x, y, bottom, theta, duration=descend, catch_up=schedule.catch_up, top_z=top,
                    profile=schedule.descent_profile(cell, top, bottom, descend))
    _close(cell, schedule)

    def met() -> bool:  # nothing between the pads
        return cell.finger_opening() < CLOSED_FULLY

    def ended() -> bool:  # the label is settled: the pads met (a drop ending) or the object is up
        if schedule.drop and met():
            return True
        return schedule.lifted is not None and cell.object_pose()[2] - z0 >= schedule.lifted and not met()

    if schedule.early and met():
        outcome = _grasp_outcome(cell, z0)
    else:
        until = ended if schedule.drop or schedule.lifted is not None else None
        path = np.array([q, cell.solve_ik([x, y, LIFT_Z], theta, seed=q)])
        if not cell.follow(path, schedule.lift, on_tick=until):
            cell.run(schedule.hold, until=until)
        outcome = _grasp_outcome(cell, z0)
    cell.set_arm(HOME_Q, open_gripper=True)
    return outcome


def _grasp_outcome(cell: Workcell, z0: float) -> GraspOutcome:
    lift = float(cell.object_pose()[2] - z0)
    opening = cell.finger_opening()
    touch = cell.touch()
    if opening < CLOSED_FULLY:
        reason = "closed on nothing" if lift < LIFT_SUCCESS / 2 else "dropped"
    elif lift >= LIFT_SUCCESS:
        reason = "held"
    else:
        reason = "not lifted"
    return GraspOutcome(success=reason == "held", reason=reason, lift=lift, opening=opening,
                        pad_force=(touch["pad_l"], touch["pad_r"]))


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
    cell.gripper(cell.finger_closed, duration=0.0)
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


@dataclasses.dataclass(frozen=True)
class PokePose:
    yaw: float  # rad, hand orientation (as for top_down_rotation)
    surface_z: float  # m, the highest contact surface under the probe's disk
    clearance: float  # m, the least gap between the rest of the gripper and what lies below it


def _footprints(cell: Workcell) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The gripper's parts as seen from below with the probe's centre at the origin, in the hand
    frame (x along the fingers' width, y along the closing axis): (centre (2,) m, half sizes
    (2,) m, height of the part's lowest face above the probe tip m), read from the model:
    the left finger box, the right finger box (fingers open), the palm."""
    m = cell.model
    probe = m.geom("probe").id
    tip = m.geom_pos[probe][2] + m.geom_size[probe][0]  # probe tip below the finger body's origin
    out = []
    for name, side in (("finger_l", 1.0), ("finger_r", -1.0)):
        g = m.geom(name).id
        centre_y = side * (cell.finger_open + abs(m.geom_pos[g][1])) - (cell.finger_open + m.geom_pos[probe][1])
        out.append((np.array([0.0, centre_y]), m.geom_size[g][:2].copy(),
                    float(tip - (m.geom_pos[g][2] + m.geom_size[g][2]))))
    palm = m.geom("palm").id
    finger_origin = m.body_pos[m.body("finger_l").id][2]  # the finger bodies hang this far below the hand
    out.append((np.array([0.0, -(cell.finger_open + m.geom_pos[probe][1])]), m.geom_size[palm][:2].copy(),
                float(finger_origin + tip - (m.geom_pos[palm][2] + m.geom_size[palm][2]))))
    return out


def _grid(half: np.ndarray, spacing: float) -> np.ndarray:
    """(N, 2) points covering the rectangle of half sizes ``half`` (m), ``spacing`` m apart or less."""
    n = np.maximum(2, np.ceil(2 * half / spacing).astype(int) + 1)
    gx, gy = np.meshgrid(np.linspace(-half[0], half[0], n[0]), np.linspace(-half[1], half[1], n[1]))
    return np.c_[gx.ravel(), gy.ravel()]


def _highest_below(cell: Workcell, high: np.ndarray, pts: np.ndarray, z: float, top: float) -> float:
    """The highest surface (m) the camera's height map ``high`` shows in the columns above the
    table points ``pts`` (N, 2) at or above height z, or the height at z if none is higher.

    The camera looks down from a point, so what stands at height h above a point appears
    at that point's pixel for height h, not for the table: each height from z up to
    ``top`` is looked up where it would appear, POKE_LEVEL_STEP m apart.
    """
    levels = np.arange(z, max(z, top) + POKE_LEVEL_STEP, POKE_LEVEL_STEP)
    points = np.c_[np.tile(pts, (len(levels), 1)), np.repeat(levels, len(pts))]
    uv = np.clip(cell.camera.project(points).astype(int), 0, high.shape[0] - 1)
    seen = high[uv[:, 1], uv[:, 0]].reshape(len(levels), len(pts))
    counts = seen >= levels[:, None]
    counts[0] = True  # at z itself, whatever is seen there
    return float(seen[counts].max())


def _hand_axes(yaw: float) -> np.ndarray:
    """(2, 2) rows: the hand's x and y (closing) axes in the table frame, as top_down_rotation."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[-s, c], [c, s]])


def _yaw_order(cell: Workcell, high: np.ndarray, xy: np.ndarray, right) -> np.ndarray:
    """The POKE_YAWS hand orientations, those that put the right finger over the lowest
    ground (seen at the finger's own height, a quick first look) first."""
    centre, _, lowest = right
    yaws = np.arange(POKE_YAWS) * (2 * np.pi / POKE_YAWS)
    seen = []
    for yaw in yaws:
        pts = xy + centre @ _hand_axes(yaw)
        uv = np.clip(cell.camera.table_to_pixel(pts[None], z=lowest)[0].astype(int), 0, high.shape[0] - 1)
        seen.append(high[uv[1], uv[0]])
    return yaws[np.argsort(seen, kind="stable")]


def poke_pose(cell: Workcell, x: float, y: float, height: np.ndarray | None = None) -> PokePose | None:
    """Where and how a press at (x, y) m can start, or None if it cannot measure the surface there.

    The contact surface (``surface_heights``: the convex parts that touch, not the visual
    mesh) must be level within POKE_FLAT, and one of the object's convex parts, wherever
    the press can reach under the probe's disk. And some of POKE_YAWS hand
    orientations must keep every other part of the gripper POKE_MARGIN above what the
    overhead camera's ``height`` map (rendered if not given) shows under it, down to the
    bottom of the press: the right finger over lower ground, the finger box clear of a
    rim, the palm clear of a tall object. The map is dilated by POKE_DILATE px so that a
    thin wall between two samples, or a convex part a little outside the visual mesh,
    still counts.
    """
    import cv2

    r = cell.model.geom_size[cell.model.geom("probe").id][0]
    ring = np.r_[[[0.0, 0.0]], r * np.c_[np.cos(np.arange(6) * np.pi / 3), np.sin(np.arange(6) * np.pi / 3)]]
    under, geoms = cell.surface_heights(np.array([x, y]) + ring)
    surface = float(under.max())
    # What lies deeper than the press reaches is never touched (the edge of a bottle's cap);
    # what it reaches must be level, include the point itself, and be one convex part: where
    # two overlap, the probe would meet both and read twice the material's stiffness.
    reached = under >= surface - POKE_DEPTH - POKE_MARGIN
    touched = geoms[reached]
    if not reached[0] or under[reached].min() < surface - POKE_FLAT or len(set(touched)) > 1 \
            or touched[0] not in cell.object_geoms:
        return None
    bottom = surface - POKE_DEPTH  # the probe tip's height at the end of the press
    if height is None:
        height = cell.render_height()
    k = 2 * POKE_DILATE + 1
    high = cv2.dilate(height, np.ones((k, k), np.uint8))
    top = float(high.max())
    spacing = POKE_DILATE * cell.camera.metres_per_pixel  # the dilation fills the pixels between samples
    parts = [(centre, _grid(half, spacing), bottom + above) for centre, half, above in _footprints(cell)]
    centre_xy = np.array([x, y])
    for yaw in _yaw_order(cell, high, centre_xy, parts[1]):
        hand = _hand_axes(yaw)
        gap = np.inf
        for centre, grid, lowest in parts:  # the finger boxes first: they fail most often
            if lowest - top >= POKE_MARGIN:  # nothing in the scene reaches up to this part
                gap = min(gap, lowest - top)
                continue
            gap = min(gap, lowest - _highest_below(cell, high, centre_xy + (centre + grid) @ hand, lowest, top))
            if gap < POKE_MARGIN:
                break
        else:
            return PokePose(yaw=float(yaw), surface_z=surface, clearance=gap)
    return None


def poke(cell: Workcell, x: float, y: float, pose: PokePose | None = None) -> PokeOutcome:
    """Press the left fingertip (the probe) down into the object at (x, y) m at constant speed.

    ``pose`` is ``poke_pose(cell, x, y)`` (found here when not given; ValueError if the spot
    cannot be poked). The gripper is open and turned as the pose says. The press starts
    POKE_START above the contact surface under the probe, is commanded POKE_TRAVEL down over
    POKE_SAMPLES force samples, and stops descending once the probe reads
    POKE_FORCE_LIMIT, holding while the trace completes.
    """
    if pose is None:
        pose = poke_pose(cell, x, y)
        if pose is None:
            raise ValueError(f"({x:.3f}, {y:.3f}) m is no spot to poke: not flat under the probe, "
                             "or no hand orientation keeps the rest of the gripper clear")
    dt = cell.model.opt.timestep
    cell.gripper(cell.finger_open, duration=0.0)
    start = pose.surface_z + POKE_START
    q = _descend_to(cell, x, y, start, pose.yaw, duration=0.3, site="probe_tip", straight=True)
    bottom = cell.solve_ik([x, y, start - POKE_TRAVEL], pose.yaw, seed=q, site="probe_tip", flip=False)
    force: list[float] = []
    depth: list[float] = []
    dz = POKE_TRAVEL / POKE_SAMPLES

    def sample() -> bool:
        force.append(cell.touch()["probe"])
        depth.append((len(force) * dz - POKE_START) * 1000.0)
        return force[-1] >= POKE_FORCE_LIMIT

    stopped = cell.follow(np.array([q, bottom]), POKE_SAMPLES * cell.ticks(POKE_TICK) * dt,
                          on_tick=sample, linear=True, tick_steps=cell.ticks(POKE_TICK))
    if stopped:  # hold the reached target; the commanded depth stays where it stopped
        held = depth[-1]
        while len(force) < POKE_SAMPLES:
            cell.step(cell.ticks(POKE_TICK))
            force.append(cell.touch()["probe"])
            depth.append(held)
    force_a, depth_a = np.array(force, dtype=np.float32), np.array(depth, dtype=np.float32)
    response, contact = fit_response(force_a, depth_a)
    cell.set_arm(HOME_Q, open_gripper=True)
    return PokeOutcome(force=force_a, depth=depth_a, response=response, contact=contact,
                       surface_z=pose.surface_z)
