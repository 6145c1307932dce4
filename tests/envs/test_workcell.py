import dataclasses

import mujoco
import numpy as np
import pytest

from pushgrasp.envs.primitives import APPROACH_Z, GRASP_TIP_Z, SCHEDULES, grasp, push
from pushgrasp.envs.workcell import TCP_TO_TIP, IKError, Workcell, min_jerk

CORNERS = [(-0.2, -0.2), (-0.2, 0.2), (0.2, -0.2), (0.2, 0.2), (0.0, 0.0)]


@pytest.fixture(scope="module")
def empty():
    return Workcell(None)


def test_model_steps_two_seconds_without_warning(box):
    cell = Workcell(box)
    cell.reset(np.random.default_rng(0), pose=(0.0, 0.0, 0.3))
    cell.run(2.0)
    assert all(w.number == 0 for w in cell.data.warning)
    assert cell.data.time == pytest.approx(2.0 + 0.2, abs=0.01)


@pytest.mark.parametrize("xy", CORNERS)
@pytest.mark.parametrize("deg", [0, 90, 170])
def test_ik_reaches_workspace(empty, xy, deg):
    target = np.array([*xy, GRASP_TIP_Z + TCP_TO_TIP])
    q = empty.solve_ik(target, np.deg2rad(deg))
    empty.set_arm(q)
    pos, rot = empty.tcp_pose()
    assert np.linalg.norm(pos - target) < 0.005
    assert rot[:, 2] @ np.array([0, 0, -1.0]) > 0.999  # pointing down


def test_ik_unreachable_is_an_error(empty):
    with pytest.raises(IKError, match="cannot reach"):
        empty.solve_ik(np.array([1.5, 0.0, 0.1]), 0.0)


def test_servo_tracks_ik_target(empty):
    target = np.array([0.1, -0.1, 0.05])
    q = empty.solve_ik(target, 0.3)
    empty.reset(np.random.default_rng(0))
    empty.set_arm(q)
    empty.run(0.5)
    assert np.linalg.norm(empty.tcp_pose()[0] - target) < 0.005


@pytest.mark.parametrize("deg", [0, 90])
def test_grasp_lifts_box(box, deg):
    cell = Workcell(box)
    cell.reset(np.random.default_rng(0), pose=(0.05, 0.05, 0.0))
    out = grasp(cell, 0.05, 0.05, np.deg2rad(deg))
    assert out.success, out
    assert out.reason == "held"
    # The pads stop at the box's side across the closing direction (0.04 or 0.06 m).
    assert out.opening == pytest.approx(0.04 if deg == 0 else 0.06, abs=0.004)


def test_grasp_on_empty_space_fails(box):
    cell = Workcell(box)
    cell.reset(np.random.default_rng(0), pose=(0.15, -0.15, 0.0))
    out = grasp(cell, -0.05, 0.05, 0.3)
    assert not out.success
    assert out.reason == "closed on nothing"


@pytest.mark.parametrize("deg", [0, 90])
def test_the_short_schedule_lifts_the_box_and_ends_an_empty_grasp_before_the_lift(box, deg):
    cell = Workcell(box)
    steps = {}
    for name in ("long", "short"):
        cell.reset(np.random.default_rng(0), pose=(0.05, 0.05, 0.0))
        n0 = cell.n_steps
        held = grasp(cell, 0.05, 0.05, np.deg2rad(deg), SCHEDULES[name])
        assert held.reason == "held" and held.opening == pytest.approx(0.04 if deg == 0 else 0.06, abs=0.004)
        cell.reset(np.random.default_rng(0), pose=(0.15, -0.15, 0.0))
        n1 = cell.n_steps
        empty = grasp(cell, -0.05, 0.05, 0.3, SCHEDULES[name])
        assert empty.reason == "closed on nothing"
        steps[name] = (n1 - n0, cell.n_steps - n1)
    long = SCHEDULES["long"]
    lift_and_hold = cell.ticks(long.lift) + cell.ticks(long.hold)
    assert steps["short"][0] <= steps["long"][0]  # the close may end sooner; the lift and hold are as long
    assert steps["short"][1] <= steps["long"][1] - lift_and_hold  # no lift when the fingers met


def _held_and_empty(cell: Workcell, schedule):
    """(a grasp that holds the box, one that closes on nothing, their physics steps) under ``schedule``."""
    cell.reset(np.random.default_rng(0), pose=(0.05, 0.05, 0.0))
    n0 = cell.n_steps
    held = grasp(cell, 0.05, 0.05, 0.0, schedule)
    cell.reset(np.random.default_rng(0), pose=(0.15, -0.15, 0.0))
    n1 = cell.n_steps
    empty = grasp(cell, -0.05, 0.05, 0.3, schedule)  # the long close: the fingers meet before the lift
    return held, empty, n1 - n0, cell.n_steps - n1


def test_a_drop_ending_stops_the_lift_at_the_tick_the_fingers_meet_and_keeps_a_held_grasp(box):
    cell = Workcell(box)
    long = SCHEDULES["long"]
    held_l, empty_l, n_held_l, n_empty_l = _held_and_empty(cell, long)
    held_d, empty_d, n_held_d, n_empty_d = _held_and_empty(cell, dataclasses.replace(long, drop=True))
    assert held_l.reason == held_d.reason == "held" and held_d.lift == held_l.lift  # never met: the same grasp
    assert n_held_d == n_held_l
    assert empty_l.reason == empty_d.reason == "closed on nothing" and not empty_d.success
    # the lift's first tick saw the fingers met: the rest of the lift and the whole hold not run
    assert n_empty_d == n_empty_l - (cell.ticks(long.lift) + cell.ticks(long.hold)) + cell.control_steps


def test_a_lift_ending_stops_a_held_grasp_once_the_object_is_up_and_leaves_a_failed_one_alone(box):
    cell = Workcell(box)
    long = SCHEDULES["long"]
    held_l, empty_l, n_held_l, n_empty_l = _held_and_empty(cell, long)
    held_u, empty_u, n_held_u, n_empty_u = _held_and_empty(cell, dataclasses.replace(long, lifted=0.05))
    assert held_l.reason == held_u.reason == "held"
    assert 0.05 <= held_u.lift < held_l.lift  # read at the tick it passed 5 cm, not at the top
    assert n_held_u <= n_held_l - cell.ticks(long.hold)  # the hold skipped, the lift cut short
    assert empty_l.reason == empty_u.reason == "closed on nothing" and n_empty_u == n_empty_l  # nothing rose


def test_a_hold_until_stops_at_the_first_tick_it_holds(empty):
    calls = []
    n0 = empty.n_steps
    assert not empty.run(0.05, until=lambda: calls.append(1) and False)  # never stops: 25 steps in ticks of 10
    assert empty.n_steps - n0 == 25 and len(calls) == 3
    n0 = empty.n_steps
    assert empty.run(0.1, until=lambda: empty.n_steps - n0 >= 2 * empty.control_steps)
    assert empty.n_steps - n0 == 2 * empty.control_steps


def test_a_descent_with_clearance_starts_above_the_object_at_the_same_speed(box):
    """The clearance schedule's descent starts that far above the object's top and is
    shortened in proportion; the grasp still lifts the box, in fewer steps."""
    cell = Workcell(box)
    cell.reset(np.random.default_rng(0), pose=(0.05, 0.05, 0.0))
    bottom = GRASP_TIP_Z + TCP_TO_TIP
    long = SCHEDULES["long"]
    near = dataclasses.replace(long, clearance=0.01)
    assert long.descent(cell, bottom) == (APPROACH_Z, long.descend)
    top, duration = near.descent(cell, bottom)
    assert top == pytest.approx(cell.object_height() + 0.01 + TCP_TO_TIP) and top < APPROACH_Z
    assert duration / (top - bottom) == pytest.approx(long.descend / (APPROACH_Z - bottom))
    steps = []
    for schedule in (long, near):
        cell.reset(np.random.default_rng(0), pose=(0.05, 0.05, 0.0))
        n0 = cell.n_steps
        assert grasp(cell, 0.05, 0.05, 0.0, schedule).reason == "held"
        steps.append(cell.n_steps - n0)
    assert steps[0] - steps[1] == pytest.approx(cell.ticks(long.descend) - cell.ticks(duration), abs=2 * cell.control_steps)


def test_a_handover_descent_rushes_only_the_ticks_above_the_object(box):
    """With a handover the descent's ticks above the object (plus the margin) are replaced by
    fewer, on a monotonic curve that meets the min-jerk profile where it hands over; the
    ticks below are the min-jerk ticks unchanged, and the grasp still lifts the box."""
    cell = Workcell(box)
    cell.reset(np.random.default_rng(0), pose=(0.05, 0.05, 0.0))
    bottom = GRASP_TIP_Z + TCP_TO_TIP
    long = SCHEDULES["long"]
    assert long.descent_profile(cell, APPROACH_Z, bottom, long.descend) is None
    ticks = cell.control_ticks(long.descend)
    timed = min_jerk(np.arange(1, ticks + 1) / ticks)
    tips = APPROACH_Z - TCP_TO_TIP - timed * (APPROACH_Z - bottom)
    free = int(np.sum(tips >= cell.object_height() + 0.02))
    assert free >= 4  # the box is low: most of the descent is in free air
    steps = []
    for rush in (2.0, 3.0):
        fast = dataclasses.replace(long, handover=0.02, rush=rush)
        s = fast.descent_profile(cell, APPROACH_Z, bottom, long.descend)
        m = len(s) - (ticks - free)
        assert m == int(np.ceil(free / rush)) and len(s) < ticks
        assert s[m - 1] == pytest.approx(timed[free - 1])  # where it hands over
        np.testing.assert_array_equal(s[m:], timed[free:])  # the rest as timed
        assert np.all(np.diff(np.concatenate([[0.0], s])) > 0)
    for schedule in (long, dataclasses.replace(long, handover=0.02)):
        cell.reset(np.random.default_rng(0), pose=(0.05, 0.05, 0.0))
        n0 = cell.n_steps
        assert grasp(cell, 0.05, 0.05, 0.0, schedule).reason == "held"
        steps.append(cell.n_steps - n0)
    saved = free - int(np.ceil(free / 2.0))
    assert steps[0] - steps[1] == saved * cell.control_steps


def test_touch_reads_squeeze_force(box):
    cell = Workcell(box)
    cell.reset(np.random.default_rng(0), pose=(0.0, 0.0, 0.0))
    open_touch = cell.touch()
    assert open_touch["pad_l"] == 0 and open_touch["pad_r"] == 0
    from pushgrasp.envs import primitives as P

    P._descend_to(cell, 0.0, 0.0, P.GRASP_TIP_Z + TCP_TO_TIP, 0.0, 0.35)
    cell.gripper(0.0, 0.4)
    squeeze = -cell.data.actuator_force[cell.finger_act]  # N, the servo's push on each finger
    touch = cell.touch()
    for side, f in zip(("pad_l", "pad_r"), squeeze, strict=True):
        assert f > 5
        assert touch[side] == pytest.approx(f, rel=0.5)


def test_push_moves_box_along_push(box):
    cell = Workcell(box)
    cell.reset(np.random.default_rng(0), pose=(0.0, 0.0, 0.0))
    out = push(cell, -0.08, 0.0, 0.06, 0.0, 0.015)
    d = out.pose_after[:2] - out.pose_before[:2]
    assert out.contact
    assert d[0] > 0.03 and abs(d[1]) < 0.5 * d[0]


def test_camera_round_trip(empty):
    pts = np.array([[0.0, 0.0], [0.12, -0.2], [-0.25, 0.18]])
    uv = empty.camera.table_to_pixel(pts)
    back = empty.camera.pixel_to_table(uv)
    assert np.abs(back - pts).max() < 0.002
    assert np.abs(empty.camera.table_to_pixel(back) - uv).max() < 1.0


def test_camera_sees_object_where_it_is(box):
    cell = Workcell(box)
    cell.reset(np.random.default_rng(0), pose=(0.1, -0.08, 0.0))
    mask = cell.render_height() > 0.003
    rows, cols = np.nonzero(mask)
    centre = cell.camera.pixel_to_table(np.array([[cols.mean() + 0.5, rows.mean() + 0.5]]))[0]
    assert np.linalg.norm(centre - [0.1, -0.08]) < 0.005


def test_workcells_that_share_the_process_mjrcontext_draw_as_with_contexts_of_their_own(monkeypatch):
    """Every workcell draws through one MjrContext, which uploads the meshes a renderer draws
    when the model changes (and is made again for a model with more meshes): the same images
    as an MjrContext of each model's own, bit for bit, object after object and back."""
    from pushgrasp.assets.index import load_objects
    from pushgrasp.envs import render

    monkeypatch.setattr(render, "_SHARED", render._SharedContext())  # not the one earlier tests made
    objects = load_objects(None).split("train")[:8]
    cells = [Workcell(obj) for obj in objects]
    assert len({c.model.nmesh for c in cells}) > 2  # the shared context is made again, and uploads into
    for c in cells:
        c.reset(np.random.default_rng(0))

    def draw(cell):
        cell._frame = None  # draw again, not the kept frame
        return cell.render_rgb_height()

    def parts(cell, on):  # whether the renderer also shows the convex parts (a hidden group)
        cell.renderer.option.geomgroup[3] = int(on)

    def sequence():
        frames = [draw(cells[k]) for k in [*range(len(cells)), 0, 5, 2, 1]]
        parts(cells[1], True)  # the model the context holds, now drawing meshes it has not uploaded
        frames += [draw(cells[1]), draw(cells[3]), draw(cells[1])]
        parts(cells[1], False)
        return frames

    shared = sequence()
    assert all(c.renderer._own is None for c in cells) and render._SHARED.meshes == max(c.model.nmesh for c in cells)
    for c in cells:
        c.renderer._own = mujoco.MjrContext(c.model, mujoco.mjtFontScale.mjFONTSCALE_50)
    own = sequence()
    assert not np.array_equal(shared[-3][0], shared[-4][0])  # the parts show
    for (rgb, height), (rgb_own, height_own) in zip(shared, own, strict=True):
        assert np.array_equal(rgb, rgb_own) and np.array_equal(height, height_own)
    assert not np.array_equal(shared[0][0], shared[1][0])  # the objects are in view
    for c in cells:
        c.close()


def test_divergence_is_reported(box):
    from pushgrasp.envs.workcell import PhysicsError

    cell = Workcell(box)
    cell.reset(np.random.default_rng(0))
    cell.data.qvel[-6:] = 1e30  # the object flung at a speed MuJoCo cannot integrate
    with pytest.raises(PhysicsError, match="mjWARN_BADQVEL"):  # the counter that grew, named by MuJoCo's enum
        cell.run(0.1)


def test_flat_light_foam_object_is_lifted(tmp_path):
    """An 8 mm high foam plate at the 20 g mass floor, grasped across its short side, is held:
    the fingers reach low enough to touch its sides and do not squeeze through it."""
    from tests.helpers import box_object

    plate = box_object(tmp_path, size=(0.06, 0.04, 0.008), material="foam")
    assert plate.mass == pytest.approx(0.02)
    cell = Workcell(plate)
    cell.reset(np.random.default_rng(0), pose=(0.05, -0.03, 0.0))
    x, y = cell.object_pose()[:2]
    outcome = grasp(cell, float(x), float(y), np.pi / 2)  # fingers close along y, the 4 cm side
    assert outcome.success, outcome
    assert outcome.opening == pytest.approx(0.04, abs=0.006)  # held by its sides, not crushed


def test_the_default_workcell_bound_covers_the_set_within_a_quarter_of_the_memory(monkeypatch):
    import os

    from pushgrasp.envs import workcell as W

    pages = {"SC_PAGE_SIZE": 4096, "SC_PHYS_PAGES": 24 * 2**30 // 4096}  # a 24 GiB machine
    monkeypatch.setattr(os, "sysconf", lambda name: pages[name])
    fits = int(0.25 * 24 * 2**30 / 2 / W.WORKCELL_BYTES)  # two processes' share of a quarter
    assert W.CACHED_WORKCELLS < 400 < fits
    assert W.workcell_bound(80, 2) == W.CACHED_WORKCELLS  # a small set: the fixed bound, never reached
    assert W.workcell_bound(400, 2) == 400  # every object's workcell kept: none built twice
    assert W.workcell_bound(10_000, 2) == fits < 10_000  # a larger set: as many as the memory share holds
    assert W.workcell_bound(10_000, 16) == W.CACHED_WORKCELLS  # many processes: never below the fixed bound

    def missing(name):
        raise ValueError(name)

    monkeypatch.setattr(os, "sysconf", missing)
    assert W.workcell_bound(400, 2) == W.CACHED_WORKCELLS


def test_sleeping_object_rests_until_the_fingers_wake_it(box):
    cell = Workcell(box, sleep=True)
    awake = Workcell(box)
    tree = cell.model.body_treeid[cell.object_body]
    asleep = []
    for c in (cell, awake):
        c.reset(np.random.default_rng(0), pose=(0.05, 0.05, 0.0))
    for _ in range(20):  # 0.4 s on the table, the arm holding still
        cell.run(0.02)
        asleep.append(cell.data.tree_asleep[tree] >= 0)
    assert asleep[-1], "the box at rest never fell asleep"
    assert cell.data.tree_asleep[cell.model.body_treeid[cell.model.body("hand").id]] < 0  # the arm never sleeps
    awake.run(0.4)
    out = grasp(cell, 0.05, 0.05, 0.0)  # the IK works with sleeping on, and the pads wake the box
    assert out.success and out.reason == "held", out
    assert cell.data.tree_asleep[tree] < 0
    assert out.opening == pytest.approx(grasp(awake, 0.05, 0.05, 0.0).opening, abs=1e-4)
    assert "sleep_tolerance" in cell.identity() and "sleep_tolerance" not in awake.identity()
