"""The dataset contract (format_version 2): every field of every task, declared once.

    >>> from pushgrasp.dataset import schema as S
    >>> S.FIELDS["grasp"][S.PATCH].shape, S.FIELDS["grasp"][S.PATCH].unit
    ((64, 64, 3), 'RGB')

Each ``Field`` carries its dtype, per-row shape, unit and meaning; the writer checks every
row against these declarations, the reader checks every shard, and docs/dataset-format.md
says the same in prose (a test keeps the two in step).
"""

from __future__ import annotations

import dataclasses

FORMAT_VERSION = 2
# Versions each task's reader accepts. Version 2 changed how pushes are aimed and framed
# and how a poke presses; grasp shards of version 1 hold the same fields and meanings.
READABLE_VERSIONS = {"grasp": (1, 2), "push": (2,), "poke": (2,)}
TASKS = ("grasp", "push", "poke")
TASK_IDS = {"grasp": 0, "push": 1, "poke": 2}  # part of every episode's seed
IMAGE_SIZE = 64  # px, every image and patch in a shard
FULL_SIZE = 256  # px, the overhead frame (stored only with --save-images)

# root attributes
ATTR_TASK = "task"
ATTR_FORMAT_VERSION = "format_version"
ATTR_SPLIT = "split"
ATTR_COMPLETE = "complete"
ATTR_CONFIG = "config"
ATTR_STATS = "stats"
ATTR_FIRST_EPISODE = "first_episode"
ATTR_INPUTS = "inputs"  # JSON: what made the shard (object index hash, scene hash, timestep, camera)

# every task
OBJECT_ID = "object_id"
EPISODE_SEED = "episode_seed"
EPISODE_INDEX = "episode_index"
OBJECT_POSE = "object_pose"
OBJECT_VELOCITY = "object_velocity"  # not required: shards of version 2 made before it lack it
MATERIAL = "material"  # version 2: the object's material class (simulator truth, for ceilings)
OBJECT_EXTENT = "object_extent"  # version 2: the object's largest dimension, m
# grasp
PATCH = "patch"
ANGLE_INDEX = "angle_index"
SUCCESS = "success"
GRASP_XY = "grasp_xy"
GRASP_PIXEL = "grasp_pixel"
GRASP_REASON = "grasp_reason"
# push
IMAGE_BEGIN = "image_begin"
IMAGE_END = "image_end"
ACTION = "action"
WINDOW_CENTER = "window_center"
CONTACT = "contact"
POSE_AFTER = "pose_after"
# poke
IMAGE = "image"
RESPONSE = "response"
FORCE = "force"
DEPTH = "depth_mm"
POKE_XY = "poke_xy"
SURFACE_Z = "surface_z"
# optional, behind --save-images
FULL_IMAGE = "full_image"
FULL_IMAGE_END = "full_image_end"
# optional, behind --modality rgbd: the height the camera sees in each image's window
HEIGHT_SUFFIX = "_height"
MODALITIES = {"rgb": 3, "rgbd": 4}  # the network's input channels: RGB, and RGB with the height
HEIGHT_MM_MAX = 255  # heights are stored in whole mm and clipped here


def height_of(image_field: str) -> str:
    """The optional field that holds the height seen in ``image_field``'s window."""
    return image_field + HEIGHT_SUFFIX

N_ANGLES = 18  # grasp angles 0, 10, ..., 170 deg
ANGLE_STEP_DEG = 10.0
PATCH_SIZE = 0.135  # m, grasp patch and poke image: 1.5 x the gripper's 0.09 m stroke
PUSH_WINDOW = 0.30  # m, push images: a window centred on the object's starting position
POKE_WINDOW = PATCH_SIZE
GRASP_REASONS = ("held", "closed on nothing", "not lifted", "dropped")
POKE_SAMPLES = 50  # force samples of a press (envs.primitives presses at this many)


@dataclasses.dataclass(frozen=True)
class Field:
    """One field of a shard: an (N, *shape) dataset."""

    dtype: str
    """numpy dtype of the stored array; "S" is a byte string of any length."""
    shape: tuple
    """Shape of one row; None in it is any length."""
    unit: str
    meaning: str
    optional: bool = False
    """The reader never requires it: written only when asked (--save-images, --modality rgbd),
    or added to the format after shards of its version were made (object_velocity)."""
    read_v1: bool = False
    """Required also of a version-1 grasp shard."""


_RGB = (IMAGE_SIZE, IMAGE_SIZE, 3)
_FULL = (FULL_SIZE, FULL_SIZE, 3)
IMAGE_FIELDS = {"grasp": (PATCH,), "push": (IMAGE_BEGIN, IMAGE_END), "poke": (IMAGE,)}  # the network's inputs


def _heights(task: str) -> dict:
    return {height_of(k): Field("u1", (IMAGE_SIZE, IMAGE_SIZE), "mm",
                                f"height above the table seen in {k}'s window, clipped at {HEIGHT_MM_MAX}",
                                optional=True) for k in IMAGE_FIELDS[task]}


COMMON = {
    OBJECT_ID: Field("S", (), "", "the object's id in the object set's objects.json", read_v1=True),
    EPISODE_SEED: Field("i8", (), "", "seed of the episode's generator, from (seed, task, episode index)",
                        read_v1=True),
    EPISODE_INDEX: Field("i8", (), "", "the episode's index in the run"),
    OBJECT_POSE: Field("f4", (7,), "m, quaternion (w, x, y, z)", "object pose when the image was taken"),
    OBJECT_VELOCITY: Field("f4", (6,), "m/s, rad/s", "the object's linear and angular velocity when the image "
                           "was taken; simulator truth (an image of an object still moving may not show the "
                           "scene the action met)", optional=True),
    MATERIAL: Field("S", (), "", "the object's material class; simulator truth, read only by the ceilings"),
    OBJECT_EXTENT: Field("f4", (), "m", "the object's largest dimension; simulator truth, read only by the ceilings"),
}

FIELDS = {
    "grasp": COMMON | {
        PATCH: Field("u1", _RGB, "RGB", "0.135 m window centred on the grasp point", read_v1=True),
        ANGLE_INDEX: Field("i8", (), "", "0..17; the fingers close along 10 deg x index from +x", read_v1=True),
        SUCCESS: Field("u1", (), "", "1 if the object rose >= 5 cm and the pads did not meet", read_v1=True),
        GRASP_XY: Field("f4", (2,), "m", "grasp point, table frame"),
        GRASP_PIXEL: Field("f4", (2,), "px", "grasp point in the overhead frame, (u, v)"),
        GRASP_REASON: Field("u1", (), "", f"index into {GRASP_REASONS}"),
        FULL_IMAGE: Field("u1", _FULL, "RGB", "the overhead frame", optional=True),
    } | _heights("grasp"),
    "push": COMMON | {
        IMAGE_BEGIN: Field("u1", _RGB, "RGB", "0.30 m window centred on window_center, before the push"),
        IMAGE_END: Field("u1", _RGB, "RGB", "the same window after the push, the object settled"),
        ACTION: Field("f4", (5,), "m", "(x_start, y_start, x_final, y_final, z_push_height), table frame"),
        WINDOW_CENTER: Field("f4", (2,), "m", "halfway between the silhouette centroids before and after"),
        CONTACT: Field("u1", (), "", "0 for pushes that missed (moved < 5 mm and turned < 3 deg)"),
        POSE_AFTER: Field("f4", (7,), "m, quaternion (w, x, y, z)", "object pose after the push"),
        FULL_IMAGE: Field("u1", _FULL, "RGB", "the overhead frame before the push", optional=True),
        FULL_IMAGE_END: Field("u1", _FULL, "RGB", "the overhead frame after the push", optional=True),
    } | _heights("push"),
    "poke": COMMON | {
        IMAGE: Field("u1", _RGB, "RGB", "0.135 m window centred on the poke point"),
        RESPONSE: Field("f4", (2,), "N/mm, N", "(slope, intercept) of force against depth while in contact"),
        FORCE: Field("f4", (None,), "N", "probe normal force, every 10 ms of the press"),
        DEPTH: Field("f4", (None,), "mm", "the probe's travel below the contact surface"),
        CONTACT: Field("u1", (), "", "whether the probe touched"),
        POKE_XY: Field("f4", (2,), "m", "poke point, table frame"),
        SURFACE_Z: Field("f4", (), "m", "height of the contact surface under the probe"),
        FULL_IMAGE: Field("u1", _FULL, "RGB", "the overhead frame", optional=True),
    } | _heights("poke"),
}


def required(task: str, version: int = FORMAT_VERSION) -> dict[str, Field]:
    """The fields a readable shard of ``task`` and ``version`` must hold."""
    return {k: f for k, f in FIELDS[task].items() if not f.optional and (version > 1 or f.read_v1)}
