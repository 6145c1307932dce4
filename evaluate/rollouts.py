"""Closed-loop episodes of every policy on the same seeded scenes, one loop per task.

    >>> eps = EvalEpisodes(objects, seed=0, task="grasp")
    >>> results, rows = eval_grasp(eps, 100, {"model": chooser, "random": ...}, images=4)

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

    def todo(self, episodes: int, rows: list, bar, redo_below: int = 0):
        """The episodes of ``range(episodes)`` still to run; a finished one from ``redo_below`` on
        is not run again: its rows go into ``rows``. (Episodes drawn as images are redone.)"""
        for i in range(episodes):
            if i in self.done and i >= redo_below:
                rows += self.done[i]
                bar.update(1)
                continue
            yield i

    def add(self, i: int, rows: list[dict]) -> None:
        if self.path is not None:
            with open(self.path, "a") as f:
                f.write(json.dumps({"key": self.key, "episode": i, "rows": rows}) + "\n")
                f.flush()
                os.fsync(f.fileno())


class EvalEpisodes:
    """Seeded episodes on a list of objects: episode i -> (workcell, scene generator)."""

    def __init__(self, objects: list, seed: int, task: str):
        if not objects:
            raise ValueError("no objects to evaluate on")
        from pushgrasp.envs.workcell import WorkcellCache

        self.objects, self.seed, self.task_id = objects, seed, S.TASK_IDS[task]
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


def eval_grasp(eps: EvalEpisodes, episodes: int, policies: dict, images: int, bar,
               progress: Progress | None = None) -> tuple[dict, list, list]:
    """Every grasp policy on each episode; returns (results by policy, rows, rollout images).
    Episodes in ``progress`` are not run again (but those drawn as images)."""
    progress = progress or Progress(None, "")
    rows, drawn = [], []
    for i in progress.todo(episodes, rows, bar, redo_below=images):
        first = len(rows)
        for name, policy in policies.items():
            cell, rng = eps.get(i)
            try:
                obs = observe(cell, rng)
            except Discard as err:
                log.info("grasp episode %d discarded for every policy: %s", i, err)
                break
            row = _grasp_row(i, name, cell, obs, policy, stream(eps.seed_of(i), "grasp", name))
            rows.append({"task": "grasp", "episode": i, "policy": name, "object_id": cell.obj.object_id, **row})
            if i < images:
                xy = np.array([row["x"], row["y"]])
                drawn.append((f"grasp ep{i} {name}: {row['reason']}",
                              report.draw_grasp(cell, obs.rgb, xy, row["angle_index"])))
        progress.add(i, rows[first:])
        bar.update(1)
    return summarise_grasp(rows, list(policies)), rows, drawn


def summarise_grasp(rows: list[dict], names: list[str]) -> dict:
    """Success rate of each policy with its Wilson interval, and each baseline paired with the model."""
    episodes = {r["episode"] for r in rows if r["policy"] == names[0]}
    rows = [r for r in rows if r["episode"] in episodes]
    model = [r["success"] for r in rows if r["policy"] == "model"]
    objects = [r["object_id"] for r in rows if r["policy"] == "model"]
    result = {}
    for name in names:
        s = [r["success"] for r in rows if r["policy"] == name]
        result[name] = {"success_rate": sum(s) / len(s) if s else float("nan"), "trials": len(s),
                        "successes": sum(s), "ci95": list(wilson(sum(s), len(s)))}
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


def eval_push(eps: EvalEpisodes, episodes: int, policies: dict, images: int, bar,
              progress: Progress | None = None) -> tuple[dict, list, list]:
    """Every push policy from each episode's start toward its goal; ``policies`` maps names to
    policies, with "true action" built per episode from the goal's push. Episodes in
    ``progress`` are not run again (but those that may be drawn as images)."""
    progress = progress or Progress(None, "")
    rows, drawn = [], []
    for i in progress.todo(episodes, rows, bar, redo_below=images):
        first = len(rows)
        found = push_goal(eps, i)
        if found is None:
            log.info("push episode %d has no contact goal in %d tries; skipped", i, GOAL_TRIES)
            progress.add(i, [])
            bar.update(1)
            continue
        obs, goal_pose, true = found
        for name in PUSH_POLICIES:
            policy = make("push", name, action=true) if name == "true action" else policies[name]
            cell, rng = eps.get(i)
            guarded(cell.reset, rng)  # the same scene, set up without error a moment ago
            row, action = _push_row(cell, obs, goal_pose, policy, stream(eps.seed_of(i), "push", name))
            rows.append({"task": "push", "episode": i, "policy": name, "object_id": cell.obj.object_id, **row})
            if len(drawn) < images * len(PUSH_POLICIES):
                drawn.append((f"push ep{i} {name}: {row['position_error_cm']:.1f} cm",
                              report.draw_push(cell, obs.goal_rgb, action)))
        progress.add(i, rows[first:])
        bar.update(1)
    result = {}
    for name in PUSH_POLICIES:
        r = [x for x in rows if x["policy"] == name]
        if r:
            result[name] = {"position_error_cm": mean_ci([x["position_error_cm"] for x in r]),
                            "orientation_error_deg": mean_ci([x["orientation_error_deg"] for x in r]),
                            "trials": len(r)}
    return result, rows, drawn


# ------------------------------------------------------------------ poke
def eval_poke(eps: EvalEpisodes, episodes: int, net, norm: dict, device, bar,
              progress: Progress | None = None) -> tuple[dict, list]:
    """Pokes drawn as collection draws them; the poke head's predicted response against the measured."""
    import torch

    from pushgrasp.learn.model import to_tensor

    progress = progress or Progress(None, "")
    mean, std = np.array(norm["poke"]["mean"]), np.array(norm["poke"]["std"])
    rows = []
    for i in progress.todo(episodes, rows, bar):
        first = len(rows)
        cell, rng = eps.get(i)
        try:
            row = poke_episode(cell, rng)
        except Discard:
            progress.add(i, [])
            bar.update(1)
            continue
        if row[S.CONTACT]:  # no response is measured without contact; training leaves these out too
            with torch.no_grad():
                pred = net.poke(to_tensor(row[S.IMAGE][None], device)).cpu().numpy()[0] * std + mean
            rows.append({"task": "poke", "episode": i, "policy": "model", "object_id": cell.obj.object_id,
                         "slope": float(row[S.RESPONSE][0]), "intercept": float(row[S.RESPONSE][1]),
                         "pred_slope": float(pred[0]), "pred_intercept": float(pred[1])})
        progress.add(i, rows[first:])
        bar.update(1)
    return summarise_poke(rows, mean, std), rows


def summarise_poke(rows: list[dict], mean: np.ndarray, std: np.ndarray) -> dict:
    y = np.array([[r["slope"], r["intercept"]] for r in rows]).reshape(-1, 2)
    p = np.array([[r["pred_slope"], r["pred_intercept"]] for r in rows]).reshape(-1, 2)
    mean_pred = np.broadcast_to(mean, y.shape)
    corr = [float(np.corrcoef(y[:, k], p[:, k])[0, 1]) if len(y) > 2 and y[:, k].std() > 0 and p[:, k].std() > 0
            else float("nan") for k in range(2)]
    return {"model": {"mse_normalised": float((((p - y) / std) ** 2).mean()), "trials": len(rows),
                      "correlation_slope": corr[0], "correlation_intercept": corr[1]},
            "training mean": {"mse_normalised": float((((mean_pred - y) / std) ** 2).mean()), "trials": len(rows)}}
