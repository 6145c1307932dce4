"""Policies by name: what collection, evaluation and the environments choose actions with.

    >>> policy = make("grasp", "heuristic")
    >>> action = policy(obs, rng)                       # a GraspAction
    >>> names("grasp")
    ['model', 'random', 'heuristic', 'near-heuristic']

A policy is a callable ``(Observation, Generator) -> action``. Each registered name has a
fixed random stream: in an evaluation, where every policy meets the same episode, policy
``name`` draws from ``stream(episode_seed, task, name)``, so adding, removing or reordering
baselines changes no policy's draws. (The built-in names keep the stream numbers they had
when the order of ``--baselines`` decided them, so earlier figures stand.) Collection runs one
policy per episode, on the episode's own generator after the scene has been drawn, which keeps
every shard what it was.

A factory may be given as ``"module:attribute"``, imported only when the policy is made: the
model policies live in ``pushgrasp.learn`` (torch), above this layer.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from collections.abc import Callable, Iterator

import numpy as np

from pushgrasp.dataset import schema as S
from pushgrasp.envs.primitives import POKE_FLAT
from pushgrasp.episodes.scene import (
    Observation,
    iter_on_mask,
    poke_region,
    principal_axes,
    sample_on_mask,
    sample_push,
)


@dataclasses.dataclass(frozen=True)
class GraspAction:
    xy: np.ndarray
    """(2,) m, table frame: where the fingers close."""
    angle_index: int
    """0..17: the fingers close along 10 deg x index from +x."""
    probability: float | None = None
    """The model's predicted success, for a model's choice."""
    pixel: np.ndarray | None = None
    """(2,) px, the point in the overhead frame when the policy drew it there."""


@dataclasses.dataclass(frozen=True)
class PushAction:
    start: np.ndarray
    """(2,) m, table frame."""
    final: np.ndarray
    """(2,) m, table frame."""
    z: float
    """m, the fingers' lowest point above the table."""

    def vector(self) -> np.ndarray:
        """(5,) float32: (x_start, y_start, x_final, y_final, z), the dataset's ``action``."""
        return np.array([*self.start, *self.final, self.z], dtype=np.float32)


@dataclasses.dataclass(frozen=True)
class Spec:
    factory: Callable | str
    stream: int
    """Number of the policy's random stream in an evaluation (see the module's docstring)."""
    doc: str


_REGISTRY: dict[str, dict[str, Spec]] = {t: {} for t in S.TASKS}


def register(task: str, name: str, factory: Callable | str, stream: int, doc: str = "") -> None:
    """Make ``factory(**kwargs) -> policy`` available as ``make(task, name, **kwargs)``."""
    taken = {s.stream: n for n, s in _REGISTRY[task].items()}
    if name in _REGISTRY[task] or stream in taken:
        raise ValueError(f"{task} policy {name!r} or stream {stream} is already registered")
    _REGISTRY[task][name] = Spec(factory, stream, doc)


def names(task: str) -> list[str]:
    return list(_REGISTRY[task])


def make(task: str, name: str, **kwargs):
    """The policy ``name`` of ``task``, built with ``kwargs`` (a model's ``net``, ...)."""
    if name not in _REGISTRY.get(task, {}):
        raise ValueError(f"unknown {task} policy {name!r}; choose from {', '.join(names(task))}")
    factory = _REGISTRY[task][name].factory
    if isinstance(factory, str):
        module, attr = factory.split(":")
        factory = getattr(importlib.import_module(module), attr)
    return factory(**kwargs)


def stream(episode_seed: int, task: str, name: str) -> np.random.Generator:
    """The generator policy ``name`` draws from in the evaluation episode of ``episode_seed``."""
    return np.random.default_rng([episode_seed, _REGISTRY[task][name].stream])


# ---------------------------------------------------------------- grasp
def random_grasp() -> Callable[[Observation, np.random.Generator], GraspAction]:
    """A uniformly drawn point of the object's image region and one of the 18 angles."""
    def policy(obs: Observation, rng: np.random.Generator) -> GraspAction:
        xy, uv = sample_on_mask(obs, rng)
        return GraspAction(xy, int(rng.integers(S.N_ANGLES)), pixel=uv)
    return policy


def centroid_grasp(obs: Observation) -> GraspAction:
    """The heuristic's grasp of ``obs``: at the silhouette's centroid, across its short axis."""
    centre, _, axes = principal_axes(obs)
    minor = axes[:, 0]
    angle = math.degrees(math.atan2(minor[1], minor[0])) % 180.0
    return GraspAction(centre, int(round(angle / S.ANGLE_STEP_DEG)) % S.N_ANGLES)


def heuristic_grasp() -> Callable[[Observation, np.random.Generator], GraspAction]:
    """At the silhouette's centroid, the fingers closing across its short axis."""
    def policy(obs: Observation, rng: np.random.Generator) -> GraspAction:
        return centroid_grasp(obs)
    return policy


NEAR_SPREAD = 0.01  # m: standard deviation of a near-heuristic grasp's point about the centroid
NEAR_TURN = 2  # angle steps: a near-heuristic grasp turns at most this far from the short axis
NEAR_TRIES = 16  # points drawn before a near-heuristic grasp falls back to the centroid itself


def near_heuristic_grasp(spread: float = NEAR_SPREAD, turn: int = NEAR_TURN
                         ) -> Callable[[Observation, np.random.Generator], GraspAction]:
    """The heuristic's grasp moved a little: its point by a Gaussian offset of ``spread`` m (redrawn
    until it lies on the object's image region, up to NEAR_TRIES, else the centroid), its angle by
    a uniform whole number of steps in [-turn, turn]. Data where the centroid grasp holds or fails."""
    def policy(obs: Observation, rng: np.random.Generator) -> GraspAction:
        centre = centroid_grasp(obs)
        mask = obs.mask
        xy, uv = centre.xy, None
        for _ in range(NEAR_TRIES):
            p = centre.xy + rng.normal(0.0, spread, 2)
            u, v = obs.camera.table_to_pixel(p[None])[0]
            if 0 <= v < mask.shape[0] and 0 <= u < mask.shape[1] and mask[int(v), int(u)]:
                xy, uv = p, np.array([u, v])
                break
        step = int(rng.integers(-turn, turn + 1))
        return GraspAction(xy, (centre.angle_index + step) % S.N_ANGLES, pixel=uv)
    return policy


register("grasp", "model", "pushgrasp.learn.policy:grasp_model", 0,
         "a trained grasp head's best of its candidate points x 18 angles (also the staged chooser of collect --model)")
register("grasp", "random", random_grasp, 1, random_grasp.__doc__)
register("grasp", "heuristic", heuristic_grasp, 2, heuristic_grasp.__doc__)
register("grasp", "near-heuristic", near_heuristic_grasp, 3, near_heuristic_grasp.__doc__)


# ---------------------------------------------------------------- push
def random_push() -> Callable[[Observation, np.random.Generator], PushAction]:
    """A push toward the seen object, drawn as collection draws them (``scene.sample_push``)."""
    def policy(obs: Observation, rng: np.random.Generator) -> PushAction:
        start, final, z = sample_push(obs, rng)
        return PushAction(start, final, z)
    return policy


def no_push() -> Callable[[Observation, np.random.Generator], None]:
    """Leaves the object where it is: the error a push has to beat."""
    return lambda obs, rng: None


def given_push(action: PushAction) -> Callable[[Observation, np.random.Generator], PushAction]:
    """The push that made the goal: the error the simulator's own noise leaves."""
    return lambda obs, rng: action


register("push", "model", "pushgrasp.learn.policy:PushModel", 0,
         "a trained push head's action for the goal image")
register("push", "no push", no_push, 1, no_push.__doc__)
register("push", "random", random_push, 2, random_push.__doc__)
register("push", "true action", given_push, 3, given_push.__doc__)


# ---------------------------------------------------------------- poke
POKE_TRIES = 16  # points drawn on the object before a poke episode is given up


def random_poke(flat: float = POKE_FLAT) -> Callable[[Observation, np.random.Generator], Iterator[np.ndarray]]:
    """Points drawn one at a time where the seen surface is level to ``flat`` m (``scene.poke_region``),
    up to POKE_TRIES; the episode pokes the first that the probe can press."""
    def policy(obs: Observation, rng: np.random.Generator) -> Iterator[np.ndarray]:
        return (xy for xy, _ in iter_on_mask(obs.camera, poke_region(obs, flat), rng, POKE_TRIES))
    return policy


register("poke", "random", random_poke, 0, random_poke.__doc__)
