"""The dataset contract (format_version 2): task names and field names, defined once.

Field by field, with dtype, shape, unit and frame: docs/dataset-format.md (which also says
what changed from version 1).
"""

from __future__ import annotations

FORMAT_VERSION = 2
# Versions each task's reader accepts. Version 2 changed how pushes are aimed and framed
# and how a poke presses; grasp shards of version 1 hold the same fields and meanings.
READABLE_VERSIONS = {"grasp": (1, 2), "push": (2,), "poke": (2,)}
TASKS = ("grasp", "push", "poke")
TASK_IDS = {"grasp": 0, "push": 1, "poke": 2}  # part of every episode's seed
IMAGE_SIZE = 64  # px, every image and patch in a shard

# root attributes
ATTR_TASK = "task"
ATTR_FORMAT_VERSION = "format_version"
ATTR_SPLIT = "split"
ATTR_COMPLETE = "complete"
ATTR_CONFIG = "config"
ATTR_STATS = "stats"
ATTR_FIRST_EPISODE = "first_episode"

# every task
OBJECT_ID = "object_id"
EPISODE_SEED = "episode_seed"
EPISODE_INDEX = "episode_index"
OBJECT_POSE = "object_pose"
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

N_ANGLES = 18  # grasp angles 0, 10, ..., 170 deg
ANGLE_STEP_DEG = 10.0
PATCH_SIZE = 0.135  # m, grasp patch and poke image: 1.5 x the gripper's 0.09 m stroke
PUSH_WINDOW = 0.30  # m, push images: a window centred on the object's starting position
POKE_WINDOW = PATCH_SIZE
GRASP_REASONS = ("held", "closed on nothing", "not lifted", "dropped")

# Required fields of the contract: name -> (dtype kind, shape after N, where None = any length)
REQUIRED = {
    "grasp": {PATCH: ("u1", (64, 64, 3)), ANGLE_INDEX: ("i", ()), SUCCESS: ("u1", ())},
    "push": {IMAGE_BEGIN: ("u1", (64, 64, 3)), IMAGE_END: ("u1", (64, 64, 3)), ACTION: ("f4", (5,)),
             WINDOW_CENTER: ("f4", (2,)), CONTACT: ("u1", ())},
    "poke": {IMAGE: ("u1", (64, 64, 3)), RESPONSE: ("f4", (2,)), FORCE: ("f4", (None,)), CONTACT: ("u1", ())},
}
COMMON = {OBJECT_ID: ("S", ()), EPISODE_SEED: ("i8", ()), MATERIAL: ("S", ()), OBJECT_EXTENT: ("f4", ())}
REQUIRED_V1 = (PATCH, ANGLE_INDEX, SUCCESS, OBJECT_ID, EPISODE_SEED)  # what a grasp shard of version 1 must hold
