"""One episode of each task: scene -> observation -> policy -> primitive -> outcome -> row.

    >>> row = grasp_episode(cell, np.random.default_rng(seed), make("grasp", "random"))

Each ``*_episode`` resets the workcell from the generator, senses the scene through the
overhead camera only, lets the policy choose from what it sees, runs the primitive of
``pushgrasp.envs.primitives`` (``execute_*``, shared with evaluation and the environments)
and returns the row of dataset fields. An episode that cannot count raises ``Discard``.
"""

from __future__ import annotations

import numpy as np

from pushgrasp.dataset import schema as S
from pushgrasp.envs.primitives import SCHEDULES, GraspSchedule, grasp, poke, poke_pose, push
from pushgrasp.envs.workcell import Workcell
from pushgrasp.episodes.policies import GraspAction, PushAction
from pushgrasp.episodes.scene import (
    Discard,
    Observation,
    check_on_table,
    crop_height,
    guarded,
    look,
    observe,
    push_window_center,
)

POKE_STILL = 1.0  # s, the longest wait for the object to come to rest before a poke


def _at_frame(cell: Workcell) -> dict:
    """The object's pose and velocity as the frame was drawn (read before the policy acts)."""
    return {S.OBJECT_POSE: cell.object_pose().astype(np.float32),
            S.OBJECT_VELOCITY: cell.object_velocity().astype(np.float32)}


def _common(cell: Workcell, at_frame: dict) -> dict:
    return {S.OBJECT_ID: cell.obj.object_id, **at_frame,
            S.MATERIAL: cell.obj.material["name"], S.OBJECT_EXTENT: np.float32(cell.obj.extent)}


def grasp_angle(angle_index: int) -> float:
    """rad, the closing direction of angle index ``angle_index``."""
    return float(np.deg2rad(S.ANGLE_STEP_DEG * angle_index))


def execute_grasp(cell: Workcell, action: GraspAction, schedule: GraspSchedule = SCHEDULES["long"]):
    """Run the grasp; a diverged simulation or an unreachable grasp raises Discard."""
    return guarded(grasp, cell, float(action.xy[0]), float(action.xy[1]), grasp_angle(action.angle_index), schedule)


def execute_push(cell: Workcell, action: PushAction):
    """Run the push; a diverged simulation or an unreachable push raises Discard."""
    return guarded(push, cell, float(action.start[0]), float(action.start[1]), float(action.final[0]),
                   float(action.final[1]), float(action.z))


def grasp_episode(cell: Workcell, rng: np.random.Generator, policy, save_images: bool = False,
                  heights: bool = False, schedule: GraspSchedule = SCHEDULES["long"], still: float = 0.0) -> dict:
    """Drop the object, let ``policy`` choose a grasp from the overhead frame, grasp, each
    phase as long as ``schedule`` says. With ``heights`` (as with every task) the row also holds
    the height seen in each image's window (``--modality rgbd``); ``still`` (as with pushes):
    after the schedule's settle, wait up to this many s more until the object is at rest
    before the frame is drawn."""
    settle, until_rest = schedule.settle_phases()
    obs = observe(cell, rng, still=until_rest + still, settle=settle)
    at_frame = _at_frame(cell)
    action = policy(obs, rng)
    uv = action.pixel if action.pixel is not None else obs.camera.table_to_pixel(np.asarray(action.xy)[None])[0]
    outcome = execute_grasp(cell, action, schedule)
    check_on_table(cell)
    row = _common(cell, at_frame) | {
        S.PATCH: obs.camera.crop(obs.rgb, action.xy, S.PATCH_SIZE, S.IMAGE_SIZE),
        S.ANGLE_INDEX: np.int64(action.angle_index),
        S.SUCCESS: np.uint8(outcome.success),
        S.GRASP_XY: np.asarray(action.xy).astype(np.float32),
        S.GRASP_PIXEL: np.asarray(uv).astype(np.float32),
        S.GRASP_REASON: np.uint8(S.GRASP_REASONS.index(outcome.reason)),
    }
    if heights:
        row[S.height_of(S.PATCH)] = crop_height(obs.camera, obs.height, action.xy, S.PATCH_SIZE)
    if save_images:
        row[S.FULL_IMAGE] = obs.rgb
    return row


def push_episode(cell: Workcell, rng: np.random.Generator, policy, save_images: bool = False,
                 heights: bool = False, still: float = 0.0) -> dict:
    """Object dropped (with ``still``, left until at rest), image, the policy's push, image
    again once the object settled.

    Whether the push moved the object is stored (``contact``); a push that missed keeps its
    row, and ``train-mtl`` leaves it out of the push loss unless asked to keep it.
    """
    obs = observe(cell, rng, still=still)
    before = _at_frame(cell)
    action = policy(obs, rng)
    outcome = execute_push(cell, action)
    check_on_table(cell)
    end = look(cell)
    centre = push_window_center(obs.camera, obs.height, end.height)
    row = _common(cell, before) | {
        S.IMAGE_BEGIN: obs.camera.crop(obs.rgb, centre, S.PUSH_WINDOW, S.IMAGE_SIZE),
        S.IMAGE_END: obs.camera.crop(end.rgb, centre, S.PUSH_WINDOW, S.IMAGE_SIZE),
        S.ACTION: action.vector(),
        S.WINDOW_CENTER: centre.astype(np.float32),
        S.CONTACT: np.uint8(outcome.contact),
        S.POSE_AFTER: outcome.pose_after.astype(np.float32),
    }
    if heights:
        row[S.height_of(S.IMAGE_BEGIN)] = crop_height(obs.camera, obs.height, centre, S.PUSH_WINDOW)
        row[S.height_of(S.IMAGE_END)] = crop_height(obs.camera, end.height, centre, S.PUSH_WINDOW)
    if save_images:
        row[S.FULL_IMAGE], row[S.FULL_IMAGE_END] = obs.rgb, end.rgb
    return row


def poke_episode(cell: Workcell, rng: np.random.Generator, policy=None, save_images: bool = False,
                 heights: bool = False) -> dict:
    """Object at rest, image, a press with the fingertip probe at a point on the object.

    ``policy`` (default: the registry's random poke) offers points one at a time; the first
    that can be poked (``poke_pose``: flat under the probe, the rest of the gripper clear) is
    pressed. None that can discards the episode.
    """
    if policy is None:
        from pushgrasp.episodes.policies import make

        policy = make("poke", "random")
    obs = observe(cell, rng, still=POKE_STILL)  # a rolling object would slip from under the probe
    at_frame = _at_frame(cell)
    xy, spot = first_spot(cell, obs, rng, policy)
    outcome = guarded(poke, cell, float(xy[0]), float(xy[1]), spot)
    check_on_table(cell)
    row = _common(cell, at_frame) | {
        S.IMAGE: obs.camera.crop(obs.rgb, xy, S.POKE_WINDOW, S.IMAGE_SIZE),
        S.RESPONSE: np.array(outcome.response, dtype=np.float32),
        S.FORCE: outcome.force,
        S.DEPTH: outcome.depth,
        S.CONTACT: np.uint8(outcome.contact),
        S.POKE_XY: xy.astype(np.float32),
        S.SURFACE_Z: np.float32(outcome.surface_z),
    }
    if heights:
        row[S.height_of(S.IMAGE)] = crop_height(obs.camera, obs.height, xy, S.POKE_WINDOW)
    if save_images:
        row[S.FULL_IMAGE] = obs.rgb
    return row


def first_spot(cell: Workcell, obs: Observation, rng: np.random.Generator, policy):
    """(xy, probe pose) of the first point ``policy`` offers that can be poked (``poke_pose``);
    Discard when none can."""
    for xy in policy(obs, rng):
        spot = poke_pose(cell, float(xy[0]), float(xy[1]), obs.height)
        if spot is not None:
            return xy, spot
    raise Discard("no spot to poke")


EPISODES = {"grasp": grasp_episode, "push": push_episode, "poke": poke_episode}


def episode_seed(base_seed: int, task: str, index: int) -> int:
    """The 63-bit seed of episode ``index`` of ``task``: a function of the three alone."""
    state = np.random.SeedSequence([base_seed, S.TASK_IDS[task], index]).generate_state(2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1])) & ((1 << 63) - 1)


def draw_episode(base_seed: int, task: str, index: int, n_objects: int) -> tuple[int, np.random.Generator, int]:
    """Episode ``index``'s seed, its generator, and which of ``n_objects`` it runs on (drawn
    first from that generator): what decides a collected episode before any workcell exists."""
    seed = episode_seed(base_seed, task, index)
    rng = np.random.default_rng(seed)
    return seed, rng, int(rng.integers(n_objects))


__all__ = ["EPISODES", "Discard", "Observation", "draw_episode", "episode_seed", "execute_grasp", "execute_push",
           "first_spot", "grasp_episode", "poke_episode", "push_episode"]
