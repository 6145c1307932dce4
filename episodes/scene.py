"""The scene of an episode and what the robot sees of it: reset, guard, observe, sample.

    >>> obs = observe(cell, rng)                      # reset from rng, render the overhead frame
    >>> xy, uv = sample_on_mask(obs, rng)             # a point of the object's image region

An ``Observation`` holds only what the overhead camera gives (RGB, the height it sees, the
object's image region) and the camera that maps pixels to the table; the object's pose is
simulator truth, recorded in the dataset but never handed to a policy. An episode that cannot
count raises ``Discard`` with the reason; ``guarded`` turns the simulator's and the arm's
failures into one.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pushgrasp.dataset import schema as S
from pushgrasp.envs.camera import Camera
from pushgrasp.envs.workcell import IKError, PhysicsError, Workcell

MASK_HEIGHT = 0.003  # m: a pixel seen higher than this above the table is the object
OFF_TABLE_Z = -0.05  # m: an object below this has fallen off the table


class Discard(Exception):
    """An episode that must not be written; str(err) is the reason counted in the summary."""


@dataclasses.dataclass(frozen=True)
class Observation:
    """What a policy may see: the overhead frame and the camera's geometry."""

    rgb: np.ndarray
    """(H, W, 3) uint8, the overhead frame."""
    height: np.ndarray
    """(H, W) float, m: the height above the table seen at each pixel."""
    camera: Camera
    goal_rgb: np.ndarray | None = None
    """(H, W, 3) uint8, push only: the frame the push should produce."""
    goal_height: np.ndarray | None = None

    @property
    def mask(self) -> np.ndarray:
        """(H, W) bool: pixels where the camera sees the object."""
        return object_mask(self.height)


def object_mask(height: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels where the camera sees something above the table."""
    return height > MASK_HEIGHT


def guarded(fn, *args, **kwargs):
    """``fn(*args, **kwargs)``, with a diverged simulation or an unreachable target raised as Discard."""
    try:
        return fn(*args, **kwargs)
    except PhysicsError as err:
        raise Discard(f"diverged: {str(err).split(' at ')[0]}") from None
    except IKError:
        raise Discard("target unreachable") from None


def check_on_table(cell: Workcell) -> None:
    """Discard the episode if the object is off the table top (read from the model)."""
    p = cell.object_pose()
    half = cell.table_half_size()
    if abs(p[0]) > half[0] or abs(p[1]) > half[1] or p[2] < OFF_TABLE_Z:
        raise Discard("object left the table")


def observe(cell: Workcell, rng: np.random.Generator, still: float = 0.0, settle: float = 0.2) -> Observation:
    """Reset the scene from ``rng``, the object left ``settle`` s after the drop (and up to
    ``still`` s more until it is at rest), then look: the overhead frame."""
    guarded(cell.reset, rng, settle=settle)
    if still:
        guarded(cell.settle, still)
    check_on_table(cell)
    return look(cell)


def moving_frames(moved: int, counted: int, aside: str = "") -> str:
    """How many of ``counted`` frames were drawn while the object still moved, in words (the
    count ``collect`` and ``evaluate-in-sim`` print); ``aside`` ends the parenthesis that
    gives the speeds."""
    from pushgrasp.envs.workcell import REST_SPEED, REST_SPIN

    return (f"{moved} of {counted} frames ({moved / counted:.1%}) were drawn while the object still moved "
            f"(at {REST_SPEED * 1000:g} mm/s or {REST_SPIN:g} rad/s or more{aside})")


def look(cell: Workcell) -> Observation:
    """The overhead frame of the scene as it is now."""
    rgb, height = cell.render_rgb_height()
    return Observation(rgb=rgb, height=height, camera=cell.camera)


def crop_height(camera: Camera, height: np.ndarray, xy: np.ndarray, size: float) -> np.ndarray:
    """(64, 64) uint8: the height above the table (whole mm, clipped at S.HEIGHT_MM_MAX) seen in
    the window of ``size`` m centred on ``xy``, as ``Camera.crop`` frames the RGB image."""
    h = camera.crop(np.asarray(height, dtype=np.float32), xy, size, S.IMAGE_SIZE)
    return np.clip(np.rint(1000.0 * h), 0, S.HEIGHT_MM_MAX).astype(np.uint8)


def _mask_pixels(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        raise Discard("object not visible")
    return rows, cols


def iter_on_mask(camera: Camera, mask: np.ndarray, rng: np.random.Generator, n: int):
    """Yield up to ``n`` uniformly drawn points of the image region ``mask``, each (table xy m,
    pixel uv), drawing each only when it is asked for."""
    rows, cols = _mask_pixels(mask)
    for _ in range(n):
        k = int(rng.integers(len(rows)))
        uv = np.array([cols[k], rows[k]], dtype=float) + rng.uniform(0, 1, 2)
        yield camera.pixel_to_table(uv[None])[0], uv


def samples_on_mask(obs: Observation, rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` uniformly drawn points of the object's image region, each (table xy m, pixel uv)."""
    return list(iter_on_mask(obs.camera, obs.mask, rng, n))


def sample_on_mask(obs: Observation, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A uniformly drawn point of the object's image region: (table xy m, pixel uv)."""
    return samples_on_mask(obs, rng, 1)[0]


def mask_points(camera: Camera, mask: np.ndarray) -> np.ndarray:
    """(M, 2) table xy (m) of the mask's pixel centres."""
    rows, cols = _mask_pixels(mask)
    return camera.pixel_to_table(np.c_[cols + 0.5, rows + 0.5])


def principal_axes(obs: Observation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The silhouette on the table: (centroid xy m, variances along its axes m^2 ascending,
    (2, 2) unit axes as columns, the minor axis first)."""
    pts = mask_points(obs.camera, obs.mask)
    centre = pts.mean(axis=0)
    var, vecs = np.linalg.eigh(np.cov((pts - centre).T))
    return centre, var, vecs


# ---------------------------------------------------------------- pushes
PUSH_GAP = 0.02  # m, free space between the fingers and the object's silhouette at the start
PUSH_LENGTH = (0.03, 0.10)  # m, how far past the silhouette's edge a push continues
PUSH_HEIGHT = (0.003, 0.03)  # m, z_push_height: the fingers' lowest point above the table
PUSH_Z_MAX = 0.05  # m, the highest push a model or an agent may ask for
PUSH_TOP = 0.6  # z_push_height stays below this fraction of the object's seen height, so the
# fingers meet the object instead of passing over a flat one
PUSH_REACH = 0.22  # m, start and end of a push stay inside [-0.22, 0.22]^2
PUSH_MISS = 1.3  # lateral offsets up to 1.3 x the half-width: some pushes miss, as in the real data
PUSH_DRAWS = 20  # directions drawn before a push within reach is given up


def sample_push(obs: Observation, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
    """A push toward the object seen in ``obs``: (start xy, final xy, height z), m.

    The direction is uniform; the start lies PUSH_GAP behind the silhouette's back edge,
    offset sideways by up to PUSH_MISS half-widths (so some pushes miss); the push goes on
    PUSH_LENGTH past the silhouette's near edge, with the fingers' lowest point between
    PUSH_HEIGHT[0] and PUSH_TOP of the object's seen height (at most PUSH_HEIGHT[1]).
    Directions that would leave the reach are redrawn.
    """
    mask = obs.mask
    pts = mask_points(obs.camera, mask)
    z_top = max(PUSH_HEIGHT[0], min(PUSH_HEIGHT[1], PUSH_TOP * float(obs.height[mask].max())))
    centre = pts.mean(axis=0)
    for _ in range(PUSH_DRAWS):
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


def push_window_center(camera: Camera, height_begin: np.ndarray, height_end: np.ndarray) -> np.ndarray:
    """Table xy (m) of the push window's centre: halfway between the object's silhouette
    centroids before and after, so that both images show the object wherever the push
    leaves it (the silhouette before alone when the object is not seen after)."""
    centre = mask_points(camera, object_mask(height_begin)).mean(axis=0)
    end = object_mask(height_end)
    return centre if not end.any() else 0.5 * (centre + mask_points(camera, end).mean(axis=0))


# ---------------------------------------------------------------- pokes
POKE_LEVEL = 5  # px, side of the window over which the height map must be level for a poke point


def poke_region(obs: Observation, flat: float) -> np.ndarray:
    """(H, W) bool: where a poke point is drawn. Where the seen surface is level to ``flat`` m
    (a bottle's cap, not its shoulder) and away from the silhouette's rim, if any such pixel
    exists; else away from the rim; else the whole silhouette."""
    import cv2

    mask, height = obs.mask, obs.height
    kernel = np.ones((POKE_LEVEL, POKE_LEVEL), np.uint8)
    level = mask & (cv2.dilate(height, kernel) - cv2.erode(height, kernel) <= flat)
    inner = mask & np.roll(mask, 2, 0) & np.roll(mask, -2, 0) & np.roll(mask, 2, 1) & np.roll(mask, -2, 1)
    return next(r for r in (level & inner, inner, mask) if r.any())
