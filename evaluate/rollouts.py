"""Closed-loop episodes of every policy on the same seeded scenes, one loop per task.

    >>> eps = EvalEpisodes(objects, seed=0, task="grasp")
    >>> rows, images = grasp_episode(eps, 7, {"model": chooser, "random": ...}, draw=False)
    >>> summarise_grasp(rows, ["model", "random"])

Each episode is a function of its index alone, so episodes run in any order and on any
worker (``evaluate.cli`` spreads them with ``pushgrasp.backends``).

Every policy meets episode i's scene (same object, same pose) and draws from its own stream
(``episodes.policies.stream``). An episode whose scene cannot be set up (the simulator or the
arm fails before any policy acts) is discarded for every policy; a policy whose choice or
primitive fails (nothing visible, unreachable, diverged) fails that episode, with the reason
in its row.
"""

from __future__ import annotations

import json
import logging
import math
import os
from pathlib import Path

import numpy as np

from pushgrasp.dataset import schema as S
from pushgrasp.episodes.policies import PushAction, make, stream
from pushgrasp.episodes.scene import Discard, Observation, guarded, look, observe, sample_push
from pushgrasp.episodes.tasks import execute_grasp, execute_push, poke_episode
from pushgrasp.evaluate import report
from pushgrasp.evaluate.stats import difference_by_object, mcnemar, mean_ci, wilson

log = logging.getLogger(__name__)

EVAL_SALT = 104729  # evaluation episodes draw from their own seed stream
GOAL_SALT = 17  # push goals draw their pushes from their own stream
GOAL_TRIES = 10  # pushes tried per episode to find one that moves the object (the goal)
PUSH_POLICIES = ("model", "no push", "random", "true action")


class Progress:
    """Rows of finished episodes, a JSON line per episode appended as each ends: a killed
    evaluation resumes from them (``RUN/eval/.progress-TASK.jsonl``, removed once the results are
    written). ``key`` identifies the evaluation's configuration; lines of another are ignored."""

    def __init__(self, path: Path | None, key: str):
        self.path, self.key, self.done = path, key, {}
        if path is not None and path.is_file():
            for line in path.read_text().splitlines():
                try:
                    entry = json.loads(line)
                except json.JSONDecodeError:  # the line a kill cut short
                    continue
                if entry.get("key") == key:
                    self.done[entry["episode"]] = entry["rows"]

    def todo(self, episodes: int, bar, redo_below: int = 0) -> tuple[list[int], dict[int, list]]:
        """(the episodes of ``range(episodes)`` still to run, the rows of those finished). A
        finished one from ``redo_below`` on is not run again (episodes drawn as images are)."""
        left, finished = [], {}
        for i in range(episodes):
            if i in self.done and i >= redo_below:
                finished[i] = self.done[i]
                bar.update(1)
            else:
                left.append(i)
        return left, finished

    def add(self, i: int, rows: list[dict]) -> None:
        if self.path is not None:
            with open(self.path, "a") as f:
                f.write(json.dumps({"key": self.key, "episode": i, "rows": rows}) + "\n")
                f.flush()
                os.fsync(f.fileno())


class EvalEpisodes:
    """Seeded episodes on a list of objects: episode i -> (workcell, scene generator).
    ``still``: a grasp episode's frame waits up to this many s more after the drop's 0.2 s
    settle, until the object is at rest (0: drawn at 0.2 s, as in every evaluation of record)."""

    def __init__(self, objects: list, seed: int, task: str, still: float = 0.0):
        if not objects:
            raise ValueError("no objects to evaluate on")
        from pushgrasp.envs.workcell import WorkcellCache

        self.objects, self.seed, self.task_id, self.still = objects, seed, S.TASK_IDS[task], still
        self.cells = WorkcellCache()

    def seed_of(self, i: int) -> int:
        return int(np.random.SeedSequence([EVAL_SALT, self.seed, self.task_id, i]).generate_state(1)[0])

    def get(self, i: int):
        rng = np.random.default_rng(self.seed_of(i))
        obj = self.objects[int(rng.integers(len(self.objects)))]
        return self.cells.get(obj), rng


# ------------------------------------------------------------------ grasp
def _grasp_row(i: int, name: str, cell, obs: Observation, policy, prng) -> dict:
    try:
        action = policy(obs, prng)
    except Discard as err:  # nothing to grasp at
        return {"success": 0, "reason": str(err), "x": 0.0, "y": 0.0, "angle_index": 0, "model_probability": None}
    try:
        outcome = execute_grasp(cell, action)
        success, reason = outcome.success, outcome.reason
    except Discard as err:  # unreachable or diverged: the policy's failure
        success, reason = False, str(err)
    return {"success": int(success), "reason": reason, "x": float(action.xy[0]), "y": float(action.xy[1]),
            "angle_index": action.angle_index, "model_probability": action.probability}


def grasp_episode(eps: EvalEpisodes, i: int, policies: dict, draw: bool) -> tuple[list, list]:
    """Every grasp policy on episode i; returns (rows, rollout images, drawn if ``draw``). A
    scene that cannot be set up discards the episode for every policy (no rows)."""
    rows, drawn = [], []
    for name, policy in policies.items():
        cell, rng = eps.get(i)
        try:
            obs = observe(cell, rng, still=eps.still)
        except Discard as err:
            log.info("grasp episode %d discarded for every policy: %s", i, err)
            return [], []
        moving = int(not cell.at_rest())  # as the frame was drawn, before the policy acts
        row = _grasp_row(i, name, cell, obs, policy, stream(eps.seed_of(i), "grasp", name))
        rows.append({"task": "grasp", "episode": i, "policy": name, "object_id": cell.obj.object_id,
                     "moving": moving, **row})
        if draw:
            xy = np.array([row["x"], row["y"]])
            drawn.append((f"grasp ep{i} {name}: {row['reason']}", report.draw_grasp(cell, obs.rgb, xy, row["angle_index"])))
    return rows, drawn


def summarise_grasp(rows: list[dict], names: list[str]) -> dict:
    """Success rate of each policy with its Wilson interval, and each baseline paired with the
    model (when one ran); and how many of its episodes' frames were drawn while the object
    still moved (``frames_moving`` of ``frames_counted``: rows resumed from older versions do
    not say)."""
    episodes = {r["episode"] for r in rows if r["policy"] == names[0]}
    rows = [r for r in rows if r["episode"] in episodes]
    model = [r["success"] for r in rows if r["policy"] == "model"]
    objects = [r["object_id"] for r in rows if r["policy"] == "model"]
    result = {}
    for name in names:
        s = [r["success"] for r in rows if r["policy"] == name]
        seen = [r["moving"] for r in rows if r["policy"] == name and r.get("moving") is not None]
        result[name] = {"success_rate": sum(s) / len(s) if s else float("nan"), "trials": len(s),
                        "successes": sum(s), "ci95": list(wilson(sum(s), len(s))),
                        "frames_moving": sum(seen), "frames_counted": len(seen)}
        if name != "model" and model:
            result[name]["paired_with_model"] = {**mcnemar(model, s), **difference_by_object(model, s, objects)}
    return result


# ------------------------------------------------------------------ push
def push_goal(eps: EvalEpisodes, i: int):
    """Episode i's start (observation) and goal: the first of GOAL_TRIES random pushes that
    moves the object. Returns (observation with its goal frame, goal pose, the push) or None."""
    goal_rng = np.random.default_rng([eps.seed_of(i), GOAL_SALT])
    for _ in range(GOAL_TRIES):
        cell, rng = eps.get(i)
        try:
            start = observe(cell, rng)
            action = PushAction(*sample_push(start, goal_rng))
            if execute_push(cell, action).contact:
                goal = look(cell)
                obs = Observation(start.rgb, start.height, start.camera, goal.rgb, goal.height)
                return obs, cell.object_pose(), action
        except Discard as err:
            log.info("push episode %d: goal push failed (%s)", i, err)
    return None


def _push_row(cell, obs: Observation, goal_pose: np.ndarray, policy, prng) -> tuple[dict, PushAction | None]:
    from pushgrasp.envs.primitives import yaw_of

    note, action = "", None
    try:
        action = policy(obs, prng)
        if action is not None:
            execute_push(cell, action)
    except Discard as err:  # no push within reach, unreachable or diverged: judged where the object is
        note = str(err)
    final = cell.object_pose()
    pos_err = float(np.linalg.norm(final[:2] - goal_pose[:2])) * 100
    rot_err = abs(math.degrees((yaw_of(final[3:]) - yaw_of(goal_pose[3:]) + math.pi) % (2 * math.pi) - math.pi))
    return {"position_error_cm": pos_err, "orientation_error_deg": rot_err, "note": note,
            "action": None if action is None else [round(float(v), 4) for v in action.vector()]}, action


def push_episode(eps: EvalEpisodes, i: int, policies: dict, draw: bool) -> tuple[list, list]:
    """Every push policy from episode i's start toward its goal (``policies`` maps names to
    policies, the model's when there is one; "true action" is built from the goal's push);
    returns (rows, rollout images, drawn if ``draw``). An episode without a goal has no rows."""
    found = push_goal(eps, i)
    if found is None:
        log.info("push episode %d has no contact goal in %d tries; skipped", i, GOAL_TRIES)
        return [], []
    obs, goal_pose, true = found
    rows, drawn = [], []
    for name in (n for n in PUSH_POLICIES if n in policies or n == "true action"):
        policy = make("push", name, action=true) if name == "true action" else policies[name]
        cell, rng = eps.get(i)
        guarded(cell.reset, rng)  # the same scene, set up without error a moment ago
        row, action = _push_row(cell, obs, goal_pose, policy, stream(eps.seed_of(i), "push", name))
        rows.append({"task": "push", "episode": i, "policy": name, "object_id": cell.obj.object_id, **row})
        if draw:
            drawn.append((f"push ep{i} {name}: {row['position_error_cm']:.1f} cm",
                          report.draw_push(cell, obs.goal_rgb, action)))
    return rows, drawn


def summarise_push(rows: list[dict]) -> dict:
    """Each push policy's position and orientation error, mean with its 95% interval."""
    result = {}
    for name in PUSH_POLICIES:
        r = [x for x in rows if x["policy"] == name]
        if r:
            result[name] = {"position_error_cm": mean_ci([x["position_error_cm"] for x in r]),
                            "orientation_error_deg": mean_ci([x["orientation_error_deg"] for x in r]),
                            "trials": len(r)}
    return result


# ------------------------------------------------------------------ poke
def poke_episode_rows(eps: EvalEpisodes, i: int, net, norm: dict, device) -> list[dict]:
    """Episode i's poke, drawn as collection draws it, and the poke head's predicted response
    against the measured one; no rows without contact (no response is measured; training
    leaves these out too) or when the scene fails."""
    import torch

    from pushgrasp.learn.model import to_tensor, with_height

    cell, rng = eps.get(i)
    rgbd = net.modality == "rgbd"
    try:
        row = poke_episode(cell, rng, heights=rgbd)
    except Discard:
        return []
    if not row[S.CONTACT]:
        return []
    mean, std = np.array(norm["poke"]["mean"]), np.array(norm["poke"]["std"])
    with torch.no_grad():
        image = with_height(row[S.IMAGE][None], row[S.height_of(S.IMAGE)][None]) if rgbd else row[S.IMAGE][None]
        pred = net.poke(to_tensor(image, device)).cpu().numpy()[0] * std + mean
    return [{"task": "poke", "episode": i, "policy": "model", "object_id": cell.obj.object_id,
             "slope": float(row[S.RESPONSE][0]), "intercept": float(row[S.RESPONSE][1]),
             "pred_slope": float(pred[0]), "pred_intercept": float(pred[1])}]


def summarise_poke(rows: list[dict], mean: np.ndarray, std: np.ndarray) -> dict:
    y = np.array([[r["slope"], r["intercept"]] for r in rows]).reshape(-1, 2)
    p = np.array([[r["pred_slope"], r["pred_intercept"]] for r in rows]).reshape(-1, 2)
    mean_pred = np.broadcast_to(mean, y.shape)
    corr = [float(np.corrcoef(y[:, k], p[:, k])[0, 1]) if len(y) > 2 and y[:, k].std() > 0 and p[:, k].std() > 0
            else float("nan") for k in range(2)]
    return {"model": {"mse_normalised": float((((p - y) / std) ** 2).mean()), "trials": len(rows),
                      "correlation_slope": corr[0], "correlation_intercept": corr[1]},
            "training mean": {"mse_normalised": float((((mean_pred - y) / std) ** 2).mean()), "trials": len(rows)}}
