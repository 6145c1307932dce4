"""The figures of `reproduce`, in the layout of the paper's Figures 5, 6 and 7.

    >>> draw_figures(json.loads(Path("runs/fig5/summary.json").read_text()), Path("runs/fig5"))

Each figure has a grasp panel and a push panel; markers are means over folds and error bars
their 95% intervals (none from a single fold).
"""

from __future__ import annotations

import textwrap
from pathlib import Path

LABELS = {"grasp_error": "grasp error (novel objects)", "grasp_balanced_error": "grasp balanced error (novel objects)",
          "push_mse": "push MSE, normalised (novel objects)"}


def _yerr(points: list[dict]) -> list[list[float]]:
    lo = [p["mean"] - p["ci95"][0] if p["ci95"][0] is not None else 0.0 for p in points]
    hi = [p["ci95"][1] - p["mean"] if p["ci95"][1] is not None else 0.0 for p in points]
    return [lo, hi]


def _panels(summary: dict, figure: str, height: float = 4.6):
    """One panel a task; 4.6 inches tall leaves room for a legend below the axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [p for p in summary["points"] if p["figure"] == figure]
    tasks = [t for t in ("grasp", "push") if any(p["task"] == t for p in pts)]
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.2 * len(tasks), height), squeeze=False)
    return plt, fig, {t: (ax, [p for p in pts if p["task"] == t]) for t, ax in zip(tasks, axes[0], strict=True)}


def _finish(plt, fig, summary: dict, title: str, path: Path) -> None:
    folds = max((len(p["folds"]) for p in summary["points"]), default=0)
    budget = summary.get("budget", 1.0)
    text = (f"{title}  ({summary['preset']} preset" + (f", its budget x{budget:g}" if budget != 1 else "")
            + f", grasp classes {summary['regime']}, "
            f"up to {folds} folds; bars: 95% interval)")
    # about 15 characters of 9-point text per inch: a one-panel figure gets its title on two lines
    fig.suptitle(textwrap.fill(text, width=int(15 * fig.get_figwidth())), fontsize=9)
    fig.tight_layout()
    _save(plt, fig, path)


def _save(plt, fig, path: Path) -> None:
    fig.savefig(path, dpi=110, bbox_inches="tight", pad_inches=0.1)  # the legend below the axes included, no margin past it
    plt.close(fig)


def _legend(ax) -> None:
    """The legend below the panel, outside it: inside, it hid part of the push panel's
    reference lines, which run along the panel's top (training mean) and bottom (ceiling)."""
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)


def fig5(summary: dict, path: Path) -> None:
    """Error against total data, one line per condition (task-specific, 50/50)."""
    plt, fig, panels = _panels(summary, "fig5")
    for task, (ax, pts) in panels.items():
        for (condition, style), shift in zip((("task-specific", "o-"), ("50% grasp + 50% push", "s--")),
                                             (0.97, 1.03), strict=True):
            line = sorted((p for p in pts if p["condition"] == condition), key=lambda p: p["total"])
            if line:
                ax.errorbar([p["total"] * shift for p in line], [p["mean"] for p in line], yerr=_yerr(line),
                            fmt=style, capsize=3, label=condition if condition != "task-specific" else f"{task} only")
        _push_references(ax, pts, lambda p: p["total"])
        totals = sorted({p["total"] for p in pts})
        ax.set_xscale("log")
        ax.set_xlim(totals[0] / 1.4, totals[-1] * 1.4)  # a margin around the shifted markers, one total or many
        ax.set_xticks(totals, [f"{t / 1000:g}K" if t >= 1000 else str(t) for t in totals])
        ax.minorticks_off()
        ax.set_xlabel("total training examples")
        ax.set_ylabel(LABELS.get(pts[0]["metric"], pts[0]["metric"]))
        ax.set_title(task)
        _legend(ax)
        ax.grid(alpha=0.3)
    _finish(plt, fig, summary, "Fig. 5: task-specific against multitask at equal total", path)


def _push_references(ax, pts: list[dict], x) -> None:
    """Thin lines at the push ceilings (docs/results.md): the regression on the true motion
    (green), and the training mean (grey). At a single total each is only its bar marker, so
    the colour, not the line style, tells them apart."""
    for key, style, color, label in (("push_mse_ceiling", ":", "C2", "ceiling: regression on true motion"),
                                     ("push_mse_mean", "-.", "0.5", "training mean")):
        ref = sorted((p for p in pts if key in p and p["condition"] in ("task-specific", "r = 1", "100% push")),
                     key=x)
        if ref:
            ax.plot([x(p) for p in ref], [p[key] for p in ref], style, color=color, lw=1, marker="_", ms=14,
                    label=label)


def fig6(summary: dict, path: Path) -> None:
    """Error against the evaluated task's share r of the total, one line per total."""
    plt, fig, panels = _panels(summary, "fig6")
    for task, (ax, pts) in panels.items():
        for total in sorted({p["total"] for p in pts}):
            line = sorted((p for p in pts if p["total"] == total), key=lambda p: p["condition"])
            ax.errorbar([float(p["condition"].split("=")[1]) for p in line], [p["mean"] for p in line],
                        yerr=_yerr(line), fmt="o-", capsize=3, label=f"total {total}")
        ax.set_xlabel(f"r: share of {task} data (the rest {'push' if task == 'grasp' else 'grasp'})")
        ax.set_xticks([0.25, 0.5, 0.75, 1.0])
        ax.set_ylabel(LABELS.get(pts[0]["metric"], pts[0]["metric"]))
        ax.set_title(task)
        _legend(ax)
        ax.grid(alpha=0.3)
    _finish(plt, fig, summary, "Fig. 6: the data ratio", path)


def fig7(summary: dict, path: Path) -> None:
    """Bars for the three-task mixes at one total."""
    plt, fig, panels = _panels(summary, "fig7", height=4.0)  # no legend below
    for task, (ax, pts) in panels.items():
        ax.bar(range(len(pts)), [p["mean"] for p in pts], yerr=_yerr(pts), capsize=3,
               color=["0.6" if "+" not in p["condition"] else ("C0" if p["condition"].count("+") == 1 else "C1")
                      for p in pts])
        ax.set_xticks(range(len(pts)))
        ax.set_xticklabels([p["condition"].replace(" + ", "\n+ ") for p in pts], fontsize=6.5)
        ax.set_ylabel(LABELS.get(pts[0]["metric"], pts[0]["metric"]))
        ax.set_title(f"{task}, total {pts[0]['total']}")
        low = min(p["ci95"][0] if p["ci95"][0] is not None else p["mean"] for p in pts)
        high = max(p["ci95"][1] if p["ci95"][1] is not None else p["mean"] for p in pts)
        pad = 0.15 * max(high - low, 1e-3)
        ax.set_ylim(max(0.0, low - pad), high + pad)
        ax.grid(alpha=0.3, axis="y")
    _finish(plt, fig, summary, "Fig. 7: three tasks (grey: one task, blue: two, orange: three)", path)


def draw_figures(summary: dict, out: Path) -> list[Path]:
    """Write fig5.png, fig6.png, fig7.png for the figures the summary has points of."""
    written = []
    for name, draw in (("fig5", fig5), ("fig6", fig6), ("fig7", fig7)):
        if any(p["figure"] == name for p in summary["points"]):
            draw(summary, Path(out) / f"{name}.png")
            written.append(Path(out) / f"{name}.png")
    return written
