"""What an evaluation shows: rollout images, the results plots and the table printed.

    >>> save_grid([(title, image), ...], out / "rollouts_grasp.png", cols=3)
    >>> plot_results(results, out / "results.png"); print(format_table(results))
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pushgrasp.dataset import schema as S


def draw_grasp(cell, rgb, xy, a):
    """The overhead frame with the grasp drawn: the fingers' closing line, the point."""
    import cv2

    img = rgb.copy()
    u, v = cell.camera.table_to_pixel(np.asarray(xy)[None])[0]
    th = math.radians(S.ANGLE_STEP_DEG * a)
    half = cell.finger_open / cell.camera.metres_per_pixel  # the open fingers' span
    du, dv = half * math.cos(th), -half * math.sin(th)
    cv2.line(img, (int(u - du), int(v - dv)), (int(u + du), int(v + dv)), (0, 255, 0), 2)
    cv2.circle(img, (int(u), int(v)), 3, (255, 0, 0), -1)
    return img


def draw_push(cell, goal_rgb, action):
    """The frame after the push over the goal frame, with the push drawn (an arrow from the start, green, to the end, red)."""
    import cv2

    img = cv2.addWeighted(cell.render_rgb(), 0.6, goal_rgb, 0.4, 0)
    if action is not None:
        a = cell.camera.table_to_pixel(np.array([action.start, action.final])).astype(int)
        cv2.arrowedLine(img, tuple(a[0]), tuple(a[1]), (0, 0, 255), 2, tipLength=0.2)
        cv2.circle(img, tuple(a[0]), 4, (0, 255, 0), -1)
        cv2.circle(img, tuple(a[1]), 4, (255, 0, 0), -1)
    return img


def save_grid(images: list, path: Path, cols: int) -> None:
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
        # rounding can put an interval's end a hair inside its estimate (a rate of 100%)
        lo, hi = (np.nan_to_num(np.clip(e, 0, None)) for e in (lo, hi))
        ax.bar(names, vals, yerr=[lo, hi], capsize=4, color=["tab:blue" if n == "model" else "tab:gray" for n in names])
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
    if not baselines or not any(r["policy"] == "model" for r in rows):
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


def _moving_note(r: dict) -> list[str]:
    """A line when some of the episodes' frames were drawn while the object still moved (every
    policy of an evaluation sees the same frames)."""
    from pushgrasp.episodes.scene import moving_frames

    moved, seen = r.get("frames_moving", 0), r.get("frames_counted", 0)
    if not moved:
        return []
    return [f"grasp  {moving_frames(moved, seen, '; --still S waits up to S s for rest first')}"]


def format_table(results: dict) -> str:
    lines = []
    for task, res in results.items():
        w = max([12, *map(len, res)])  # the policies' column, as wide as the longest name
        for policy, r in res.items():
            if task == "grasp":
                paired = r.get("paired_with_model")
                vs = (f"  model alone won {paired['model_only']}, it alone {paired['baseline_only']} "
                      f"(McNemar p={paired['p_value']:.3g}); model - it {paired['difference']:+.1%}, "
                      f"95% CI over {paired['objects']} objects [{paired['ci95_by_object'][0]:+.1%}, "
                      f"{paired['ci95_by_object'][1]:+.1%}]") if paired else ""
                lines.append(f"grasp  {policy:{w}s} success {r['success_rate']:6.1%}  "
                             f"95% CI [{r['ci95'][0]:.1%}, {r['ci95'][1]:.1%}]  n={r['trials']}{vs}")
            elif task == "push":
                e = r["position_error_cm"]
                lines.append(f"push   {policy:{w}s} goal error {e['mean']:5.2f} cm  95% CI [{e['ci95'][0]:.2f}, "
                             f"{e['ci95'][1]:.2f}]  yaw {r['orientation_error_deg']['mean']:5.1f} deg  n={r['trials']}")
            else:
                extra = f"  corr(slope) {r['correlation_slope']:.2f}" if "correlation_slope" in r else ""
                lines.append(f"poke   {policy:{w}s} MSE (normalised) {r['mse_normalised']:.3f}{extra}  n={r['trials']}")
        if task == "grasp" and res:
            lines += _moving_note(next(iter(res.values())))
    return "\n".join(lines)
