"""One self-supervised episode of each task: what the robot sees, tries, and records.

    >>> cell = Workcell(obj)
    >>> row = grasp_episode(cell, np.random.default_rng(seed))   # dict of dataset fields

Each function resets the workcell from the generator, senses the scene through the
overhead camera only (the object's pose is recorded, never used to choose the action),
runs one primitive from ``envs.primitives`` and returns the row to store. An episode that
cannot count raises ``Discard`` with the reason.
"""

from __future__ import annotations

import cv2
import numpy as np
from pushgrasp.dataset import schema as S
from pushgrasp.envs.primitives import POKE_FLAT, grasp, poke, poke_pose, push
from pushgrasp.envs.workcell import IKError, PhysicsError, Workcell

MASK_HEIGHT = 0.003  # m: a pixel seen higher than this above the table is the object
TABLE_HALF = 0.45  # m, half the table's side
PUSH_GAP = 0.02  # m, free space between the fingers and the object's silhouette at the start
PUSH_LENGTH = (0.03, 0.10)  # m, how far past the silhouette's edge a push continues
PUSH_HEIGHT = (0.003, 0.03)  # m, z_push_height: the fingers' lowest point above the table
PUSH_TOP = 0.6  # z_push_height stays below this fraction of the object's seen height, so the
# fingers meet the object instead of passing over a flat one
PUSH_REACH = 0.22  # m, start and end of a push stay inside [-0.22, 0.22]^2
PUSH_MISS = 1.3  # lateral offsets up to 1.3 x the half-width: some pushes miss, as in the real data
POKE_TRIES = 16  # points drawn on the object before a poke episode is given up
POKE_STILL = 1.0  # s, the longest wait for the object to come to rest before a poke
POKE_LEVEL = 5  # px, side of the window over which the height map must be level for a poke point


class Discard(Exception):
    """An episode that must not be written; str(err) is the reason counted in the summary."""


def object_mask(height: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels where the camera sees something above the table."""
    return height > MASK_HEIGHT


def _mask_pixels(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        raise Discard("object not visible")
    return rows, cols


def iter_on_mask(cell: Workcell, mask: np.ndarray, rng: np.random.Generator, n: int):
    """Yield up to ``n`` uniformly drawn points of the object's image region, each (table xy m,
    pixel uv), drawing each only when it is asked for."""
    rows, cols = _mask_pixels(mask)
    for _ in range(n):
        k = int(rng.integers(len(rows)))
        uv = np.array([cols[k], rows[k]], dtype=float) + rng.uniform(0, 1, 2)
        yield cell.camera.pixel_to_table(uv[None])[0], uv


def samples_on_mask(cell: Workcell, mask: np.ndarray, rng: np.random.Generator,
                    n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` uniformly drawn points of the object's image region, each (table xy m, pixel uv)."""
    return list(iter_on_mask(cell, mask, rng, n))


def sample_on_mask(cell: Workcell, mask: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A uniformly drawn point of the object's image region: (table xy m, pixel uv)."""
    return samples_on_mask(cell, mask, rng, 1)[0]


def mask_points(cell: Workcell, mask: np.ndarray) -> np.ndarray:
    """(M, 2) table xy (m) of the mask's pixel centres."""
    rows, cols = _mask_pixels(mask)
    return cell.camera.pixel_to_table(np.c_[cols + 0.5, rows + 0.5])


def _check_on_table(cell: Workcell) -> None:
    p = cell.object_pose()
    if abs(p[0]) > TABLE_HALF or abs(p[1]) > TABLE_HALF or p[2] < -0.05:
        raise Discard("object left the table")


def _guarded(fn, *args):
    try:
        return fn(*args)
    except PhysicsError as err:
        raise Discard(f"diverged: {str(err).split(' at ')[0]}") from None
    except IKError:
        raise Discard("target unreachable") from None


def _scene(cell: Workcell, rng: np.random.Generator, still: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Reset from ``rng`` (and wait up to ``still`` s for the object to come to rest); the
    overhead RGB and the object's mask."""
    _guarded(cell.reset, rng)
    if still:
        _guarded(cell.settle, still)
    _check_on_table(cell)
    rgb, height = cell.render_rgb_height()
    return rgb, object_mask(height)


def _common(cell: Workcell, pose: np.ndarray) -> dict:
    return {S.OBJECT_ID: cell.obj.object_id, S.OBJECT_POSE: pose.astype(np.float32),
            S.MATERIAL: cell.obj.material["name"], S.OBJECT_EXTENT: np.float32(cell.obj.extent)}


def grasp_episode(cell: Workcell, rng: np.random.Generator, save_images: bool = False, choose=None) -> dict:
    """Drop the object, sample a point on its image region and one of 18 angles, grasp.

    ``choose(cell, rgb, mask, rng) -> (xy, angle_index, probability)``, when given, picks the
    grasp instead (``learn.policy.GraspChooser``: a trained model's best of its candidates).
    """
    rgb, mask = _scene(cell, rng)
    pose = cell.object_pose()
    if choose is None:
        xy, uv = sample_on_mask(cell, mask, rng)
        angle_index = int(rng.integers(S.N_ANGLES))
    else:
        xy, angle_index, _ = choose(cell, rgb, mask, rng)
        uv = cell.camera.table_to_pixel(np.asarray(xy)[None])[0]
    outcome = _guarded(grasp, cell, float(xy[0]), float(xy[1]), np.deg2rad(S.ANGLE_STEP_DEG * angle_index))
    _check_on_table(cell)
    row = _common(cell, pose) | {
        S.PATCH: cell.camera.crop(rgb, xy, S.PATCH_SIZE, S.IMAGE_SIZE),
        S.ANGLE_INDEX: np.int64(angle_index),
        S.SUCCESS: np.uint8(outcome.success),
        S.GRASP_XY: xy.astype(np.float32),
        S.GRASP_PIXEL: uv.astype(np.float32),
        S.GRASP_REASON: np.uint8(S.GRASP_REASONS.index(outcome.reason)),
    }
    if save_images:
        row[S.FULL_IMAGE] = rgb
    return row


def sample_push(cell: Workcell, height: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
    """A push toward the object seen in the overhead ``height`` map: (start xy, final xy, height z), m.

    The direction is uniform; the start lies PUSH_GAP behind the silhouette's back edge,
    offset sideways by up to PUSH_MISS half-widths (so some pushes miss); the push goes on
    PUSH_LENGTH past the silhouette's near edge, with the fingers' lowest point between
    PUSH_HEIGHT[0] and PUSH_TOP of the object's seen height (at most PUSH_HEIGHT[1]).
    Directions that would leave the reach are redrawn.
    """
    mask = object_mask(height)
    pts = mask_points(cell, mask)
    z_top = max(PUSH_HEIGHT[0], min(PUSH_HEIGHT[1], PUSH_TOP * float(height[mask].max())))
    centre = pts.mean(axis=0)
    for _ in range(20):
        phi = rng.uniform(0, 2 * np.pi)
        u = np.array([np.cos(phi), np.sin(phi)])
        n = np.array([-u[1], u[0]])
        rel = pts - centre
        back = float(-(rel @ u).min())  # extent behind the centre along -u
        half_width = float(np.abs(rel @ n).max())
        offset = rng.uniform(-PUSH_MISS, PUSH_MISS) * half_width
        start = centre - u * (back + PUSH_GAP) + n * offset
        final = start + u * (PUSH_GAP + rng.uniform(*PUSH_LENGTH))
        if np.all(np.abs(start) <= PUSH_REACH) and np.all(np.abs(final) <= PUSH_REACH):
            return start, final, float(rng.uniform(PUSH_HEIGHT[0], z_top))
    raise Discard("no push within reach")


def push_window_center(cell: Workcell, height_begin: np.ndarray, height_end: np.ndarray) -> np.ndarray:
    """Table xy (m) of the push window's centre: halfway between the object's silhouette
    centroids before and after, so that both images show the object wherever the push
    leaves it (the silhouette before alone when the object is not seen after)."""
    centre = mask_points(cell, object_mask(height_begin)).mean(axis=0)
    end = object_mask(height_end)
    return centre if not end.any() else 0.5 * (centre + mask_points(cell, end).mean(axis=0))


def push_episode(cell: Workcell, rng: np.random.Generator, save_images: bool = False) -> dict:
    """Object at rest, image, a sampled push, image again once the object settled.

    Whether the push moved the object is stored (``contact``); a push that missed keeps its
    row, and ``train-mtl`` leaves it out of the push loss unless asked to keep it.
    """
    rgb, _ = _scene(cell, rng)
    height = cell.render_height()  # the frame _scene drew
    before = cell.object_pose()
    start, final, z = sample_push(cell, height, rng)
    outcome = _guarded(push, cell, float(start[0]), float(start[1]), float(final[0]), float(final[1]), z)
    _check_on_table(cell)
    rgb_end, height_end = cell.render_rgb_height()
    centre = push_window_center(cell, height, height_end)
    row = _common(cell, before) | {
        S.IMAGE_BEGIN: cell.camera.crop(rgb, centre, S.PUSH_WINDOW, S.IMAGE_SIZE),
        S.IMAGE_END: cell.camera.crop(rgb_end, centre, S.PUSH_WINDOW, S.IMAGE_SIZE),
        S.ACTION: np.array([*start, *final, z], dtype=np.float32),
        S.WINDOW_CENTER: centre.astype(np.float32),
        S.CONTACT: np.uint8(outcome.contact),
        S.POSE_AFTER: outcome.pose_after.astype(np.float32),
    }
    if save_images:
        row[S.FULL_IMAGE], row[S.FULL_IMAGE_END] = rgb, rgb_end
    return row


def poke_episode(cell: Workcell, rng: np.random.Generator, save_images: bool = False) -> dict:
    """Object at rest, image, a press with the fingertip probe at a point on the object.

    Points are drawn on the object's image region until one can be poked (``poke_pose``:
    flat under the probe, the rest of the gripper clear); POKE_TRIES without one discard
    the episode.
    """
    rgb, mask = _scene(cell, rng, still=POKE_STILL)  # a rolling object would slip from under the probe
    height = cell.render_height()  # the frame _scene drew, kept: no second draw
    pose = cell.object_pose()
    # Draw where the seen surface is level (a bottle's cap, not its shoulder), away from the
    # silhouette's rim; poke_pose then checks the contact surface itself.
    kernel = np.ones((POKE_LEVEL, POKE_LEVEL), np.uint8)
    level = mask & (cv2.dilate(height, kernel) - cv2.erode(height, kernel) <= POKE_FLAT)
    inner = mask & np.roll(mask, 2, 0) & np.roll(mask, -2, 0) & np.roll(mask, 2, 1) & np.roll(mask, -2, 1)
    region = next(r for r in (level & inner, inner, mask) if r.any())
    for xy, _ in iter_on_mask(cell, region, rng, POKE_TRIES):
        spot = poke_pose(cell, float(xy[0]), float(xy[1]), height)
        if spot is not None:
            break
    else:
        raise Discard("no spot to poke")
    outcome = _guarded(poke, cell, float(xy[0]), float(xy[1]), spot)
    _check_on_table(cell)
    row = _common(cell, pose) | {
        S.IMAGE: cell.camera.crop(rgb, xy, S.POKE_WINDOW, S.IMAGE_SIZE),
        S.RESPONSE: np.array(outcome.response, dtype=np.float32),
        S.FORCE: outcome.force,
        S.DEPTH: outcome.depth,
        S.CONTACT: np.uint8(outcome.contact),
        S.POKE_XY: xy.astype(np.float32),
        S.SURFACE_Z: np.float32(outcome.surface_z),
    }
    if save_images:
        row[S.FULL_IMAGE] = rgb
    return row


EPISODES = {"grasp": grasp_episode, "push": push_episode, "poke": poke_episode}


def episode_seed(base_seed: int, task: str, index: int) -> int:
    """The 63-bit seed of episode ``index`` of ``task``: a function of the three alone."""
    state = np.random.SeedSequence([base_seed, S.TASK_IDS[task], index]).generate_state(2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1])) & ((1 << 63) - 1)
