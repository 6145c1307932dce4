"""`evaluate-in-sim`: the trained model against baselines, closed loop, on novel objects.

    $ evaluate-in-sim --checkpoint runs/mtl --task all --episodes 100 --out runs/mtl/eval

Every policy meets the same seeded episodes (same object, same pose), so comparisons are
paired. Grasps and pushes are executed with the primitives ``collect`` uses, and a grasp
succeeds by the same test.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import logging
import math
import os
import sys
from pathlib import Path

import numpy as np
from pushgrasp.learn.policy import CANDIDATES

from pushgrasp import headless

log = logging.getLogger(__name__)

EVAL_SALT = 104729  # evaluation episodes draw from their own seed stream
TASK_CHOICES = ("grasp", "push", "poke", "all")
BASELINES = ("random", "heuristic")
GOAL_SALT = 17  # push goals draw their pushes from their own stream
GOAL_TRIES = 10  # pushes tried per episode to find one that moves the object (the goal)


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    checkpoint: str
    """Run folder or model.safetensors written by train-mtl."""
    task: str = "all"
    episodes: int = 100
    """Episodes per task; every policy runs each of them."""
    objects: str | None = None
    split: str = "test"
    seed: int = 0
    out: str | None = None
    """Output folder (default: CHECKPOINT_RUN/eval)."""
    baselines: tuple[str, ...] = BASELINES
    rollout_images: int = 4
    """Episodes per task drawn as before/after images."""
    candidates: int = CANDIDATES
    """Grasp points on the object's image region that the model scores (each at 18 angles)."""
    symmetries: bool = False
    """Score each grasp by the mean over the 8 quarter turns and mirrors of its patch."""

    def __post_init__(self):
        if self.task not in TASK_CHOICES:
            raise ValueError(f"--task must be one of {', '.join(TASK_CHOICES)}, got {self.task!r}")
        if self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {self.episodes}")
        if self.candidates < 1:
            raise ValueError(f"--candidates must be >= 1, got {self.candidates}")
        bad = [b for b in self.baselines if b not in BASELINES]
        if bad:
            raise ValueError(f"unknown baseline(s) {bad}; choose from {', '.join(BASELINES)}")


def wilson(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a success rate."""
    if trials == 0:
        return (0.0, 1.0)
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def mcnemar(model: list[int], baseline: list[int]) -> dict:
    """Paired comparison of two policies' successes on the same episodes: the episodes only
    one of them won, and the exact two-sided McNemar p-value (a binomial test on those)."""
    b = sum(1 for m, x in zip(model, baseline, strict=True) if m and not x)
    c = sum(1 for m, x in zip(model, baseline, strict=True) if x and not m)
    tail = sum(math.comb(b + c, k) for k in range(min(b, c) + 1)) / 2 ** (b + c)
    return {"model_only": b, "baseline_only": c, "p_value": min(1.0, 2 * tail)}


BOOTSTRAP_RESAMPLES = 2000


def difference_by_object(model: list[int], baseline: list[int], objects: list[str], seed: int = 0) -> dict:
    """Model's success rate less the baseline's on the same episodes, with a 95% interval that
    resamples objects, not episodes (percentile bootstrap over objects, their episodes together).

    Episodes of one object share its shape and material, so they are not independent: with
    few objects the episode-level intervals (Wilson, McNemar) are too narrow. The population
    a claim about novel objects is about is objects, and this interval is drawn over them.
    """
    ids = sorted(set(objects))
    index = {o: k for k, o in enumerate(ids)}
    obj = np.array([index[o] for o in objects])
    diff = np.asarray(model, dtype=float) - np.asarray(baseline, dtype=float)
    sums = np.bincount(obj, weights=diff, minlength=len(ids))
    counts = np.bincount(obj, minlength=len(ids)).astype(float)
    draws = np.random.default_rng(seed).integers(len(ids), size=(BOOTSTRAP_RESAMPLES, len(ids)))
    resampled = sums[draws].sum(axis=1) / counts[draws].sum(axis=1)
    lo, hi = np.percentile(resampled, [2.5, 97.5])
    return {"difference": float(diff.mean()), "ci95_by_object": [float(lo), float(hi)], "objects": len(ids)}


def mean_ci(values: list[float]) -> dict:
    a = np.asarray(values, dtype=float)
    half = 1.96 * a.std(ddof=1) / np.sqrt(len(a)) if len(a) > 1 else float("nan")
    return {"mean": float(a.mean()), "ci95": [float(a.mean() - half), float(a.mean() + half)], "n": len(a)}


class Episodes:
    """Seeded episodes on the split's objects: episode i -> (workcell, env generator)."""

    def __init__(self, cfg: EvalConfig, task: str):
        from pushgrasp.assets.index import load_objects
        from pushgrasp.dataset.schema import TASK_IDS

        self.objects = load_objects(cfg.objects).split(cfg.split)
        if not self.objects:
            raise ValueError(f"the object set has no {cfg.split!r} objects")
        self.seed, self.task_id = cfg.seed, TASK_IDS[task]
        self.cells: dict = {}

    def seed_of(self, i: int) -> int:
        return int(np.random.SeedSequence([EVAL_SALT, self.seed, self.task_id, i]).generate_state(1)[0])

    def get(self, i: int):
        from pushgrasp.envs.workcell import Workcell

        rng = np.random.default_rng(self.seed_of(i))
        obj = self.objects[int(rng.integers(len(self.objects)))]
        if obj.object_id not in self.cells:
            self.cells[obj.object_id] = Workcell(obj)
        return self.cells[obj.object_id], rng


# ------------------------------------------------------------------ grasp
def _grasp_choice(policy, chooser, cell, rgb, mask, prng):
    from pushgrasp.collect.episodes import mask_points, sample_on_mask
    from pushgrasp.dataset import schema as S

    if policy == "random":
        xy, _ = sample_on_mask(cell, mask, prng)
        return xy, int(prng.integers(S.N_ANGLES)), None
    if policy == "heuristic":
        pts = mask_points(cell, mask)
        centre = pts.mean(axis=0)
        evals, evecs = np.linalg.eigh(np.cov((pts - centre).T))
        minor = evecs[:, 0]  # close the fingers across the silhouette's short axis
        angle = math.degrees(math.atan2(minor[1], minor[0])) % 180.0
        return centre, int(round(angle / S.ANGLE_STEP_DEG)) % S.N_ANGLES, None
    return chooser(cell, rgb, mask, prng)


def eval_grasp(cfg, net, device, out: Path, bar) -> tuple[dict, list[dict]]:
    from pushgrasp.collect.episodes import Discard, object_mask
    from pushgrasp.dataset import schema as S
    from pushgrasp.envs.primitives import grasp
    from pushgrasp.learn.policy import GraspChooser

    eps = Episodes(cfg, "grasp")
    chooser = GraspChooser(net, device, cfg.candidates, cfg.symmetries)
    policies = ["model", *cfg.baselines]
    rows, images = [], []
    for i in range(cfg.episodes):
        for policy in policies:
            cell, rng = eps.get(i)
            cell.reset(rng)
            rgb, height = cell.render_rgb_height()
            mask = object_mask(height)
            prng = np.random.default_rng([eps.seed_of(i), policies.index(policy)])
            try:
                xy, a, p = _grasp_choice(policy, chooser, cell, rgb, mask, prng)
                outcome = grasp(cell, float(xy[0]), float(xy[1]), math.radians(S.ANGLE_STEP_DEG * a))
                success, reason = outcome.success, outcome.reason
            except Discard as err:
                success, reason, xy, a, p = False, str(err), np.zeros(2), 0, None
            rows.append({"task": "grasp", "episode": i, "policy": policy, "object_id": cell.obj.object_id,
                         "success": int(success), "reason": reason, "x": float(xy[0]), "y": float(xy[1]),
                         "angle_index": a, "model_probability": p})
            if i < cfg.rollout_images:
                images.append((f"grasp ep{i} {policy}: {reason}", _draw_grasp(cell, rgb, xy, a)))
        bar.update(1)
    result = {}
    # rows hold each episode's policies in order, so the lists below pair up episode by episode
    model = [r["success"] for r in rows if r["policy"] == "model"]
    objects = [r["object_id"] for r in rows if r["policy"] == "model"]
    for policy in policies:
        s = [r["success"] for r in rows if r["policy"] == policy]
        result[policy] = {"success_rate": sum(s) / len(s), "trials": len(s), "successes": sum(s),
                          "ci95": list(wilson(sum(s), len(s)))}
        if policy != "model":
            result[policy]["paired_with_model"] = {**mcnemar(model, s),
                                                   **difference_by_object(model, s, objects)}
    _save_grid(images, out / "rollouts_grasp.png", cols=len(policies))
    return result, rows


def _draw_grasp(cell, rgb, xy, a):
    import cv2

    img = rgb.copy()
    u, v = cell.camera.table_to_pixel(np.asarray(xy)[None])[0]
    th = math.radians(10 * a)
    half = 0.045 / cell.camera.metres_per_pixel
    du, dv = half * math.cos(th), -half * math.sin(th)
    cv2.line(img, (int(u - du), int(v - dv)), (int(u + du), int(v + dv)), (0, 255, 0), 2)
    cv2.circle(img, (int(u), int(v)), 3, (255, 0, 0), -1)
    return img


# ------------------------------------------------------------------ push
def eval_push(cfg, net, norm, device, out: Path, bar) -> tuple[dict, list[dict]]:
    import torch
    from pushgrasp.collect.episodes import PUSH_REACH, Discard, push_window_center, sample_push
    from pushgrasp.dataset import schema as S
    from pushgrasp.envs.primitives import push, yaw_of
    from pushgrasp.envs.workcell import IKError, PhysicsError
    from pushgrasp.learn.model import to_tensor

    eps = Episodes(cfg, "push")
    policies = ["model", "no push", "random", "true action"]
    rows, images = [], []
    mean, std = np.array(norm["push"]["mean"]), np.array(norm["push"]["std"])
    for i in range(cfg.episodes):
        goal_rng = np.random.default_rng([eps.seed_of(i), GOAL_SALT])
        true = None
        for _ in range(GOAL_TRIES):  # the goal comes from a push that moved the object
            cell, rng = eps.get(i)
            cell.reset(rng)
            rgb0, height = cell.render_rgb_height()
            try:
                candidate = sample_push(cell, height, goal_rng)
                if push(cell, *candidate[0], *candidate[1], candidate[2]).contact:
                    true = candidate
                    break
            except (Discard, IKError, PhysicsError) as err:
                log.info("push episode %d: goal push failed (%s)", i, err)
        if true is None:
            log.info("push episode %d has no contact goal in %d tries; skipped", i, GOAL_TRIES)
            bar.update(1)
            continue
        goal_pose = cell.object_pose()
        goal_rgb, goal_height = cell.render_rgb_height()
        centre = push_window_center(cell, height, goal_height)  # as in collection: both images decide
        for policy in policies:
            cell, rng = eps.get(i)
            cell.reset(rng)
            prng = np.random.default_rng([eps.seed_of(i), policies.index(policy)])
            action = None
            if policy == "model":
                with torch.no_grad():
                    pred = net.push(to_tensor(cell.camera.crop(rgb0, centre, S.PUSH_WINDOW)[None], device),
                                    to_tensor(cell.camera.crop(goal_rgb, centre, S.PUSH_WINDOW)[None], device))
                a = pred.cpu().numpy()[0] * std + mean + np.array([*centre, *centre, 0])
                a[:4] = np.clip(a[:4], -PUSH_REACH, PUSH_REACH)
                a[4] = float(np.clip(a[4], 0.003, 0.05))
                action = a
            elif policy == "random":
                s, f, z = sample_push(cell, height, prng)
                action = np.array([*s, *f, z])
            elif policy == "true action":
                action = np.array([*true[0], *true[1], true[2]])
            note = ""
            if action is not None:
                try:
                    push(cell, *action)
                except (IKError, PhysicsError) as err:
                    note = type(err).__name__
            final = cell.object_pose()
            pos_err = float(np.linalg.norm(final[:2] - goal_pose[:2])) * 100
            rot_err = abs(math.degrees((yaw_of(final[3:]) - yaw_of(goal_pose[3:]) + math.pi) % (2 * math.pi) - math.pi))
            rows.append({"task": "push", "episode": i, "policy": policy, "object_id": cell.obj.object_id,
                         "position_error_cm": pos_err, "orientation_error_deg": rot_err, "note": note,
                         "action": None if action is None else [round(float(v), 4) for v in action]})
            if len(images) < cfg.rollout_images * len(policies):
                images.append((f"push ep{i} {policy}: {pos_err:.1f} cm", _draw_push(cell, goal_rgb, action)))
        bar.update(1)
    result = {}
    for policy in policies:
        r = [x for x in rows if x["policy"] == policy]
        if r:
            result[policy] = {"position_error_cm": mean_ci([x["position_error_cm"] for x in r]),
                              "orientation_error_deg": mean_ci([x["orientation_error_deg"] for x in r]),
                              "trials": len(r)}
    _save_grid(images, out / "rollouts_push.png", cols=len(policies))
    return result, rows


def _draw_push(cell, goal_rgb, action):
    import cv2

    img = cv2.addWeighted(cell.render_rgb(), 0.6, goal_rgb, 0.4, 0)
    if action is not None:
        a = cell.camera.table_to_pixel(np.array([action[:2], action[2:4]])).astype(int)
        cv2.arrowedLine(img, tuple(a[0]), tuple(a[1]), (0, 0, 255), 2, tipLength=0.2)
        cv2.circle(img, tuple(a[0]), 4, (0, 255, 0), -1)
        cv2.circle(img, tuple(a[1]), 4, (255, 0, 0), -1)
    return img


# ------------------------------------------------------------------ poke
def eval_poke(cfg, net, norm, device, bar) -> tuple[dict, list[dict]]:
    import torch
    from pushgrasp.collect.episodes import Discard, poke_episode
    from pushgrasp.dataset import schema as S
    from pushgrasp.learn.model import to_tensor

    eps = Episodes(cfg, "poke")
    mean, std = np.array(norm["poke"]["mean"]), np.array(norm["poke"]["std"])
    rows = []
    for i in range(cfg.episodes):
        cell, rng = eps.get(i)
        try:
            row = poke_episode(cell, rng)
        except Discard:
            bar.update(1)
            continue
        if not row[S.CONTACT]:  # no response was measured; training leaves these out too
            bar.update(1)
            continue
        with torch.no_grad():
            pred = net.poke(to_tensor(row[S.IMAGE][None], device)).cpu().numpy()[0] * std + mean
        rows.append({"task": "poke", "episode": i, "policy": "model", "object_id": cell.obj.object_id,
                     "slope": float(row[S.RESPONSE][0]), "intercept": float(row[S.RESPONSE][1]),
                     "pred_slope": float(pred[0]), "pred_intercept": float(pred[1])})
        bar.update(1)
    y = np.array([[r["slope"], r["intercept"]] for r in rows])
    p = np.array([[r["pred_slope"], r["pred_intercept"]] for r in rows])
    mean_pred = np.broadcast_to(mean, y.shape)
    corr = [float(np.corrcoef(y[:, k], p[:, k])[0, 1]) if len(y) > 2 and y[:, k].std() > 0 and p[:, k].std() > 0
            else float("nan") for k in range(2)]
    result = {"model": {"mse_normalised": float((((p - y) / std) ** 2).mean()), "trials": len(rows),
                        "correlation_slope": corr[0], "correlation_intercept": corr[1]},
              "training mean": {"mse_normalised": float((((mean_pred - y) / std) ** 2).mean()), "trials": len(rows)}}
    return result, rows


# ------------------------------------------------------------------ output
def _save_grid(images: list, path: Path, cols: int) -> None:
    if not images:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = -(-len(images) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3 * cols, 3.2 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (title, img) in zip(axes.ravel(), images, strict=False):
        ax.imshow(img)
        ax.set_title(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def plot_results(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [t for t in ("grasp", "push") if t in results]
    if not panels:
        return
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.5), squeeze=False)
    for ax, task in zip(axes[0], panels, strict=False):
        names = list(results[task])
        if task == "grasp":
            vals = [results[task][n]["success_rate"] for n in names]
            lo = [v - results[task][n]["ci95"][0] for v, n in zip(vals, names, strict=False)]
            hi = [results[task][n]["ci95"][1] - v for v, n in zip(vals, names, strict=False)]
            ax.set_ylabel("grasp success rate (95% Wilson CI)")
            ax.set_ylim(0, 1)
        else:
            vals = [results[task][n]["position_error_cm"]["mean"] for n in names]
            lo = hi = [v - results[task][n]["position_error_cm"]["ci95"][0] for v, n in zip(vals, names, strict=False)]
            ax.set_ylabel("final position error to goal, cm (95% CI)")
        ax.bar(names, vals, yerr=[lo, hi], capsize=4, color=["tab:blue"] + ["tab:gray"] * (len(names) - 1))
        ax.set_title(f"{task}: n = {results[task][names[0]]['trials']} episodes per policy")
        ax.tick_params(axis="x", labelrotation=15)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_objects(rows: list[dict], path: Path) -> None:
    """Per-object grasp success, the model against each baseline: one point per object, its
    area the object's episodes; points above the diagonal are objects the model grasps better."""
    rows = [r for r in rows if r["task"] == "grasp"]
    baselines = [p for p in dict.fromkeys(r["policy"] for r in rows) if p != "model"]
    if not baselines:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rate: dict = {}
    for r in rows:
        rate.setdefault((r["policy"], r["object_id"]), []).append(r["success"])
    objects = sorted({r["object_id"] for r in rows})
    model = np.array([np.mean(rate["model", o]) for o in objects])
    size = np.array([len(rate["model", o]) for o in objects])
    fig, axes = plt.subplots(1, len(baselines), figsize=(4 * len(baselines), 4), squeeze=False)
    for ax, b in zip(axes[0], baselines, strict=True):
        other = np.array([np.mean(rate[b, o]) for o in objects])
        ax.plot([0, 1], [0, 1], color="0.7", lw=1, zorder=0)
        ax.scatter(other, model, s=12 * size, alpha=0.5, color="tab:blue", edgecolor="k", lw=0.5)
        names: dict = {}  # the objects that differ most, one label per spot
        for k in np.argsort(-np.abs(model - other), kind="stable")[:3]:
            if model[k] != other[k]:
                names.setdefault((other[k], model[k]), []).append(objects[k])
        for xy, ids in names.items():
            ax.annotate(", ".join(ids), xy, fontsize=7, xytext=(3, 3), textcoords="offset points")
        ax.set(xlim=(-0.05, 1.05), ylim=(-0.05, 1.05), aspect="equal", xlabel=f"{b} success",
               ylabel="model success", title=f"{len(objects)} objects: model vs {b}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def run(cfg: EvalConfig) -> dict:
    from pushgrasp.learn import checkpoint

    net, norm = checkpoint.load(cfg.checkpoint)
    device = "cpu"
    tasks = ["grasp", "push", "poke"] if cfg.task == "all" else [cfg.task]
    tasks = [t for t in tasks if cfg.task != "all" or t in net.tasks]
    for t in tasks:
        if t not in net.tasks:
            raise ValueError(f"the checkpoint {cfg.checkpoint} has no {t} head (its heads: {', '.join(net.tasks)}); "
                             f"train with --n-{t} > 0 or pick another --task")
    out = Path(cfg.out) if cfg.out else (Path(cfg.checkpoint) if Path(cfg.checkpoint).is_dir()
                                         else Path(cfg.checkpoint).parent) / "eval"
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(dataclasses.asdict(cfg), indent=1))
    from tqdm import tqdm

    results, rows = {}, []
    for t in tasks:
        with tqdm(total=cfg.episodes, desc=f"evaluate {t}", unit="ep", mininterval=0.1 if sys.stderr.isatty() else 30) as bar:
            if t == "grasp":
                results[t], r = eval_grasp(cfg, net, device, out, bar)
            elif t == "push":
                results[t], r = eval_push(cfg, net, norm, device, out, bar)
            else:
                results[t], r = eval_poke(cfg, net, norm, device, bar)
        rows += r
    tmp = out / ".results.json.tmp"
    tmp.write_text(json.dumps(results, indent=1))
    os.replace(tmp, out / "results.json")
    keys = sorted({k for r in rows for k in r})
    with open(out / "episodes.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    plot_results(results, out / "results.png")
    plot_objects(rows, out / "objects_grasp.png")
    return results


def format_table(results: dict) -> str:
    lines = []
    for task, res in results.items():
        for policy, r in res.items():
            if task == "grasp":
                paired = r.get("paired_with_model")
                vs = (f"  model alone won {paired['model_only']}, it alone {paired['baseline_only']} "
                      f"(McNemar p={paired['p_value']:.3g}); model - it {paired['difference']:+.1%}, "
                      f"95% CI over {paired['objects']} objects [{paired['ci95_by_object'][0]:+.1%}, "
                      f"{paired['ci95_by_object'][1]:+.1%}]") if paired else ""
                lines.append(f"grasp  {policy:12s} success {r['success_rate']:6.1%}  "
                             f"95% CI [{r['ci95'][0]:.1%}, {r['ci95'][1]:.1%}]  n={r['trials']}{vs}")
            elif task == "push":
                e = r["position_error_cm"]
                lines.append(f"push   {policy:12s} goal error {e['mean']:5.2f} cm  95% CI [{e['ci95'][0]:.2f}, "
                             f"{e['ci95'][1]:.2f}]  yaw {r['orientation_error_deg']['mean']:5.1f} deg  n={r['trials']}")
            else:
                extra = f"  corr(slope) {r['correlation_slope']:.2f}" if "correlation_slope" in r else ""
                lines.append(f"poke   {policy:12s} MSE (normalised) {r['mse_normalised']:.3f}{extra}  n={r['trials']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    headless()  # before mujoco loads
    p = argparse.ArgumentParser(prog="evaluate-in-sim", description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True, help="train-mtl run folder or model.safetensors")
    p.add_argument("--task", default="all", help="grasp, push, poke or all (the heads the model has)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--objects", default=None)
    p.add_argument("--split", default="test")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None)
    p.add_argument("--baselines", default="random,heuristic")
    p.add_argument("--candidates", type=int, default=CANDIDATES, help="grasp points the model scores")
    p.add_argument("--symmetries", action="store_true",
                   help="score each grasp by the mean over the 8 quarter turns and mirrors of its patch")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        cfg = EvalConfig(checkpoint=a.checkpoint, task=a.task, episodes=a.episodes, objects=a.objects,
                         split=a.split, seed=a.seed, out=a.out,
                         baselines=tuple(b for b in a.baselines.split(",") if b), candidates=a.candidates,
                         symmetries=a.symmetries)
        results = run(cfg)
    except (ValueError, FileNotFoundError) as err:
        print(f"evaluate-in-sim: error: {err}", file=sys.stderr)
        return 2
    print(format_table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
