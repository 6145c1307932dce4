"""Gymnasium environments of the three tasks, and a dm_env face of each.

    >>> import gymnasium, pushgrasp                    # importing pushgrasp registers them
    >>> env = gymnasium.make("pushgrasp/Grasp-v0")     # also Push-v0, Poke-v0
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

An episode is one primitive, as in the paper's data: ``reset`` drops an object from the set
(the shipped set's training objects by default) and returns what the overhead camera sees;
``step`` runs the primitive with the action's parameters and ends the episode. Observations
hold the overhead RGB frame (and for a push the goal frame); actions are the primitive's
parameters in the table frame (m, rad); the reward and ``info`` come from the outcome:

- Grasp-v0: action (x, y, theta); reward 1 if the object is held after the lift, else 0.
- Push-v0: the goal is the scene after a random push that moved the object (drawn as
  collection draws pushes); action (x_start, y_start, x_final, y_final, z); reward minus the
  object's distance from its goal position, m.
- Poke-v0: action (x, y); reward 1 if the probe pressed the object and measured a response.
  ``info`` holds the response (slope N/mm, intercept N) and the force samples.

An action the arm cannot reach, or a poke where the probe cannot press, gets reward 0 (push:
judged where the object is) with the reason in ``info["reason"]``. ``reset(seed=s)`` gives the
same scene and observation, bit for bit, for the same ``s`` (an outcome repeats to within
1e-12 m). ``DmEnv(task)`` is the same environment behind the
``dm_env.Environment`` interface, for dm_control users.

Rendering needs a GL backend: without a display, set ``MUJOCO_GL=egl`` before mujoco is first
imported.
"""

from __future__ import annotations

import math

import dm_env
import gymnasium
import numpy as np
from dm_env import specs
from gymnasium import spaces

from pushgrasp.dataset import schema as S
from pushgrasp.episodes.policies import GraspAction, PushAction, make
from pushgrasp.episodes.scene import PUSH_HEIGHT, PUSH_REACH, PUSH_Z_MAX, Discard, Observation, guarded, look
from pushgrasp.episodes.tasks import POKE_STILL, execute_push

RESET_TRIES = 10  # scenes drawn before reset gives up (an object that rolls off the table, ...)
GOAL_TRIES = 10  # random pushes tried to find one that moves the object


class PushgraspEnv(gymnasium.Env):
    """One task's episodes on an object set; see the module's docstring."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1}
    task = ""
    still = 0.0  # s, the longest wait for the object to come to rest before the observation

    def __init__(self, objects: str | None = None, split: str = "train", render_mode: str | None = None):
        from pushgrasp.assets.index import load_objects
        from pushgrasp.envs.workcell import IMAGE_SIZE

        self.objects = load_objects(objects).split(split)
        if not self.objects:
            raise ValueError(f"the object set has no {split!r} objects")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        image = spaces.Box(0, 255, (IMAGE_SIZE, IMAGE_SIZE, 3), np.uint8)
        self.observation_space = spaces.Dict(self._observation_spaces(image))
        self.cell = None
        self.obs: Observation | None = None  # None: no episode under way (reset first)

    def _observation_spaces(self, image: spaces.Box) -> dict:
        return {"image": image}

    def _workcell(self, obj):
        from pushgrasp.envs.workcell import Workcell

        if self.cell is None or self.cell.obj.object_id != obj.object_id:
            if self.cell is not None:
                self.cell.close()
            self.cell = Workcell(obj)  # one at a time: memory does not grow with the set
        return self.cell

    def _scene(self) -> tuple[int, Observation]:
        """Draw a scene from the environment's generator: (its seed, what is seen)."""
        from pushgrasp.episodes.scene import observe

        for _ in range(RESET_TRIES):
            obj = self.objects[int(self.np_random.integers(len(self.objects)))]
            scene_seed = int(self.np_random.integers(2**63))
            try:
                return scene_seed, observe(self._workcell(obj), np.random.default_rng(scene_seed), still=self.still)
            except Discard:
                continue
        raise RuntimeError(f"no scene could be set up in {RESET_TRIES} draws")

    def _observation(self) -> dict:
        return {"image": self.obs.rgb.copy()}  # the user keeps what is returned

    def _info(self) -> dict:
        return {"object_id": self.cell.obj.object_id}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.scene_seed, self.obs = self._scene()
        return self._observation(), self._info()

    def step(self, action):
        if self.obs is None:
            raise RuntimeError("the episode is over (one primitive each): call reset() before step()")
        reward, info = self._act(np.asarray(action, dtype=np.float64))
        self.obs = look(self.cell)
        result = self._observation(), float(reward), True, False, self._info() | info
        self.obs = None
        return result

    def _act(self, action: np.ndarray) -> tuple[float, dict]:
        raise NotImplementedError

    def policy_action(self, name: str, seed: int = 0, **kwargs) -> np.ndarray:
        """The action the registered policy ``name`` (``pushgrasp.episodes.policies``: random,
        heuristic, model with ``net=...``) takes on the current observation, in this
        environment's action space: the baselines of collection and evaluation, for an agent
        to be compared with."""
        if self.obs is None:
            raise RuntimeError("no episode under way: call reset() first")
        return self._to_action(make(self.task, name, **kwargs)(self.obs, np.random.default_rng(seed)))

    def _to_action(self, chosen) -> np.ndarray:
        raise NotImplementedError

    def render(self):
        return None if self.cell is None else self.cell.render_rgb()

    def close(self):
        if self.cell is not None:
            self.cell.close()
            self.cell = None


class GraspEnv(PushgraspEnv):
    task = "grasp"

    def __init__(self, **kw):
        super().__init__(**kw)
        self.action_space = spaces.Box(np.array([-PUSH_REACH, -PUSH_REACH, 0.0], np.float32),
                                       np.array([PUSH_REACH, PUSH_REACH, math.pi], np.float32))

    def _to_action(self, chosen: GraspAction) -> np.ndarray:
        return np.array([*chosen.xy, np.deg2rad(S.ANGLE_STEP_DEG * chosen.angle_index)], np.float32)

    def _act(self, action):
        from pushgrasp.envs.primitives import grasp

        try:
            outcome = guarded(grasp, self.cell, float(action[0]), float(action[1]), float(action[2]))
        except Discard as err:
            return 0.0, {"reason": str(err)}
        return float(outcome.success), {"reason": outcome.reason}


class PushEnv(PushgraspEnv):
    task = "push"

    def __init__(self, **kw):
        super().__init__(**kw)
        lo, hi = [-PUSH_REACH] * 4 + [PUSH_HEIGHT[0]], [PUSH_REACH] * 4 + [PUSH_Z_MAX]
        self.action_space = spaces.Box(np.array(lo, np.float32), np.array(hi, np.float32))

    def _observation_spaces(self, image):
        return {"image": image, "goal": image}

    def _observation(self):
        return {"image": self.obs.rgb.copy(), "goal": self.goal.rgb.copy()}  # the user keeps what is returned

    def _to_action(self, chosen: PushAction | None) -> np.ndarray:
        if chosen is None:  # "no push": a push of length zero at the reach's corner, clear of the object
            return np.array([PUSH_REACH, PUSH_REACH, PUSH_REACH, PUSH_REACH, PUSH_Z_MAX], np.float32)
        return chosen.vector()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        gymnasium.Env.reset(self, seed=seed)
        random_push = make("push", "random")
        for _ in range(RESET_TRIES):  # a scene and a goal: the scene after a push that moved the object
            self.scene_seed, start = self._scene()
            for _ in range(GOAL_TRIES):
                try:
                    moved = execute_push(self.cell, random_push(start, self.np_random)).contact
                except Discard:
                    moved = False
                if moved:
                    self.goal, self.goal_pose = look(self.cell), self.cell.object_pose()
                    guarded(self.cell.reset, np.random.default_rng(self.scene_seed))  # back to the start
                    self.obs = start
                    return self._observation(), self._info()
                guarded(self.cell.reset, np.random.default_rng(self.scene_seed))
        raise RuntimeError(f"no push that moves the object was found in {RESET_TRIES} scenes")

    def _act(self, action):
        from pushgrasp.envs.primitives import yaw_of

        reason = ""
        try:
            execute_push(self.cell, PushAction(action[:2], action[2:4], float(action[4])))
        except Discard as err:
            reason = str(err)
        pose = self.cell.object_pose()
        error = float(np.linalg.norm(pose[:2] - self.goal_pose[:2]))
        turn = (yaw_of(pose[3:]) - yaw_of(self.goal_pose[3:]) + math.pi) % (2 * math.pi) - math.pi
        return -error, {"reason": reason, "position_error_cm": 100 * error,
                        "orientation_error_deg": abs(math.degrees(turn))}


class PokeEnv(PushgraspEnv):
    task = "poke"
    still = POKE_STILL  # as collection waits: a rolling object would slip from under the probe

    def __init__(self, **kw):
        super().__init__(**kw)
        self.action_space = spaces.Box(np.full(2, -PUSH_REACH, np.float32), np.full(2, PUSH_REACH, np.float32))

    def _to_action(self, chosen) -> np.ndarray:  # the first point a poke policy offers
        return np.asarray(next(iter(chosen)), np.float32)

    def _act(self, action):
        from pushgrasp.envs.primitives import poke, poke_pose

        x, y = float(action[0]), float(action[1])
        spot = poke_pose(self.cell, x, y, self.obs.height)
        if spot is None:
            return 0.0, {"reason": "no spot to poke"}
        try:
            out = guarded(poke, self.cell, x, y, spot)
        except Discard as err:
            return 0.0, {"reason": str(err)}
        return float(out.contact), {"reason": "", "response": np.array(out.response, np.float32),
                                    "force": out.force, "depth_mm": out.depth}


ENVIRONMENTS = {"grasp": GraspEnv, "push": PushEnv, "poke": PokeEnv}
IDS = {"grasp": "pushgrasp/Grasp-v0", "push": "pushgrasp/Push-v0", "poke": "pushgrasp/Poke-v0"}  # see pushgrasp/__init__


class DmEnv(dm_env.Environment):
    """The ``dm_env.Environment`` face of one task's environment: restart, then one LAST step.

    ``seed`` seeds the first episode; later ones continue its stream, as Gymnasium's do.
    """

    def __init__(self, task: str, seed: int | None = None, **kw):
        self.env, self.seed, self._done = ENVIRONMENTS[task](**kw), seed, True

    def reset(self):
        obs, _ = self.env.reset(seed=self.seed)
        self.seed, self._done = None, False  # seeded once: later episodes continue the stream
        return dm_env.restart(obs)

    def step(self, action):
        if self._done:
            return self.reset()
        obs, reward, *_ = self.env.step(action)
        self._done = True
        return dm_env.termination(reward=np.float32(reward), observation=obs)

    def observation_spec(self) -> dict:
        return {k: specs.BoundedArray(s.shape, s.dtype, s.low, s.high, name=k)
                for k, s in self.env.observation_space.spaces.items()}

    def action_spec(self):
        s = self.env.action_space
        return specs.BoundedArray(s.shape, s.dtype, s.low, s.high, name="action")

    def reward_spec(self):
        return specs.Array((), np.float32, name="reward")

    def discount_spec(self):
        return specs.BoundedArray((), np.float64, 0.0, 1.0, name="discount")

    def close(self):
        self.env.close()
