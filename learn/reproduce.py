"""`reproduce`: the paper's Figures 5, 6 and 7 as resumable sweeps of `train-mtl` runs.

    $ reproduce fig5 --data data --out runs/fig5                  # the quick preset, 3 folds
    $ reproduce all --data data --out runs/paper --preset paper   # every figure, for a GPU
    $ reproduce fig7 --data data --out runs/fig7 --plan           # list the runs, train nothing
    $ reproduce fig5 --data data --out runs/fig5 --summarise      # results of the runs finished so far

Every run is `train-mtl`'s own ``run``, keyed by its full configuration and the data it
reads: a sweep that is stopped continues where it stopped, and a run two points share (the
50/50 mix is in Fig. 5 and Fig. 6) is trained once. The run folder is ``OUT/runs/KEY``.
Each point is evaluated at the iteration its task's figure on the validation objects chose
(grasp AUC, push MSE; the objects are training-split objects held out of training): the
test split is read, never chosen on.

OUT/runs.csv has one row per run and point it serves, OUT/summary.json the mean and 95%
interval over folds of each point and the paired per-fold difference from the point's
baseline (task-specific; r = 1; 100% of the evaluated task), and verdicts on the paper's
claims; OUT/fig5.png, fig6.png, fig7.png draw them in the layout of the paper's figures.
They cover every sweep run into OUT (OUT/sweep.json records each), so sweeps of one figure
after another into one folder give one summary; the sweeps of a folder share its data and
the settings that change every run (preset, regime, ema, bn_refresh, budget).
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import logging
import math
import os
import subprocess
import sys
from pathlib import Path

from pushgrasp import headless, installed_version
from pushgrasp.backends import connection, job_resources, run_jobs
from pushgrasp.config import build, parser

log = logging.getLogger(__name__)

FIGURES = ("fig5", "fig6", "fig7")
EVALUATED = ("grasp", "push")
REGIMES = {"collected": 0.0, "paper": 0.075}  # share of successful grasps: as collected; the paper's 3K of 40K
CPU_IMAGES_PER_S = {"small": 1400, "paper": 73}  # train-mtl on 2 CPU cores, evaluation included (docs/benchmarks.md)
PAIRED_OTHER = {"grasp": ("grasp_error", "grasp_balanced_error", "grasp_auc"), "push": ("push_mse_m",)}
HEADLINE = {("grasp", "collected"): "grasp_error", ("grasp", "paper"): "grasp_balanced_error",
            ("push", "collected"): "push_mse", ("push", "paper"): "push_mse"}


@dataclasses.dataclass(frozen=True)
class Preset:
    arch: str
    folds: int
    fig5_totals: tuple[int, ...]
    fig6_totals: tuple[int, ...]
    fig7_total: int
    iters: tuple[tuple[int, int], ...]
    """(total, iterations): every condition at one total trains this many iterations."""
    eval_every: int
    batch: int = 128
    val_share: float = 0.1
    val_max: int = 1000
    left_out: str = ""
    """What the preset leaves out of the paper's grids, and why."""
    fig5_optional: tuple[int, ...] = ()
    fig6_optional: tuple[int, ...] = ()
    """Totals of the paper's grids the preset leaves out unless ``--total`` names them."""

    def iterations(self, total: int) -> int:
        table = dict(self.iters)
        if total in table:
            return table[total]
        raise ValueError(f"this preset has no iteration budget for a total of {total}")


PRESETS = {
    "smoke": Preset(arch="small", folds=1, fig5_totals=(16, 32), fig6_totals=(32,), fig7_total=32,
                    iters=((16, 3), (32, 3)), eval_every=1, batch=8, val_share=0.2, val_max=16,
                    left_out="two tiny points per figure, one fold: checks the machinery, measures nothing"),
    "quick": Preset(arch="small", folds=3, fig5_totals=(1000, 2500, 5000, 10000), fig6_totals=(5000,),
                    fig7_total=4000, iters=((1000, 600), (2500, 800), (4000, 700), (5000, 1000), (10000, 1200),
                                            (20000, 1400)),
                    eval_every=100, fig5_optional=(20000,), fig6_optional=(20000,),
                    left_out="Fig. 5's 20K point and Fig. 6's 20K total unless --total 20000 names them "
                             "(over 2 hours per figure on 2 CPU cores)"),
    "paper": Preset(arch="paper", folds=5, fig5_totals=(1000, 2500, 5000, 10000, 20000), fig6_totals=(5000, 20000),
                    fig7_total=4000, iters=((1000, 10000), (2500, 10000), (4000, 10000), (5000, 10000),
                                            (10000, 15000), (20000, 20000)),
                    eval_every=500),
}


@dataclasses.dataclass(frozen=True)
class Point:
    """One bar or marker of a figure: the evaluated task trained on ``counts`` at ``total``."""

    figure: str
    task: str
    total: int
    condition: str
    counts: tuple[tuple[str, int], ...]
    baseline: str | None
    """The condition this one is compared with, fold by fold (None: it is the baseline)."""
    ratio: float  # the evaluated task's share of the total

    @property
    def count(self) -> dict[str, int]:
        return dict(self.counts)


def _mix(total: int, shares: dict[str, float]) -> tuple[tuple[str, int], ...]:
    return tuple((t, int(round(total * shares.get(t, 0.0)))) for t in ("grasp", "push", "poke"))


def _label(shares: dict[str, float]) -> str:
    return " + ".join(f"{100 * v:g}% {t}" for t, v in shares.items() if v)


def _other(task: str) -> str:
    return "push" if task == "grasp" else "grasp"


FIG7_MIXES = ((1.0, 0.0, 0.0), (0.5, 0.5, 0.0), (0.5, 0.0, 0.5), (0.625, 0.25, 0.125), (0.625, 0.125, 0.25),
              (0.5, 0.25, 0.25))  # (evaluated task, the other of grasp/push, poke), as in the paper's Fig. 7


def points(figure: str, preset: Preset, tasks: tuple[str, ...] = EVALUATED, optional: bool = False) -> list[Point]:
    """The paper's grid of ``figure`` at ``preset``'s sizes, for the evaluated ``tasks``; with
    ``optional``, also at the totals the preset runs only when asked for."""
    fig5_totals = sorted(set(preset.fig5_totals) | set(preset.fig5_optional if optional else ()))
    fig6_totals = sorted(set(preset.fig6_totals) | set(preset.fig6_optional if optional else ()))
    out = []
    for task in tasks:
        other = _other(task)
        if figure == "fig5":
            for total in fig5_totals:
                out.append(Point(figure, task, total, "task-specific", _mix(total, {task: 1.0}), None, 1.0))
                out.append(Point(figure, task, total, "50% grasp + 50% push", _mix(total, {task: 0.5, other: 0.5}),
                                 "task-specific", 0.5))
        elif figure == "fig6":
            for total in fig6_totals:
                for r in (0.25, 0.5, 0.75, 1.0):
                    out.append(Point(figure, task, total, f"r = {r:g}", _mix(total, {task: r, other: 1 - r}),
                                     None if r == 1.0 else "r = 1", r))
        elif figure == "fig7":
            total = preset.fig7_total
            for own, two, poke in FIG7_MIXES:
                shares = {task: own, other: two, "poke": poke}
                out.append(Point(figure, task, total, _label(shares), _mix(total, shares),
                                 None if own == 1.0 else _label({task: 1.0}), own))
        else:
            raise ValueError(f"unknown figure {figure!r}; choose from {', '.join(FIGURES)} or all")
    return out


def data_fingerprint(folders: tuple[str, ...]) -> list:
    """Names and sizes of the shards a run may read: a run is retrained when its data change."""
    from pushgrasp.dataset.reader import shard_paths

    rows = []
    for task in ("grasp", "push", "poke"):
        for split in ("train", "test"):
            rows += [[p.name, p.stat().st_size] for p in shard_paths(list(folders), task, split)]
    return sorted(rows)


def code_version() -> str:
    """The package's version and, in a git checkout, its commit (``+dirty`` with local edits)."""
    v = installed_version("pushgrasp")
    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                                text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
        return f"{v}+{commit}{'+dirty' if dirty else ''}"
    except (OSError, subprocess.SubprocessError):
        return v


@dataclasses.dataclass(frozen=True)
class Sweep:
    figures: tuple[str, ...] = dataclasses.field(metadata={"positional": True})
    """fig5, fig6, fig7 or all."""
    data: tuple[str, ...]
    """Shard folders (grasp, push and poke, train and test)."""
    out: str
    """Sweep folder; run again with the same --out to continue."""
    preset: str = "quick"
    """smoke (seconds, for tests), quick (the small net, CPU) or paper (the paper's net, a GPU)."""
    regime: str = "collected"
    """Grasp classes as collected, or 'paper': successes subsampled to 7.5% (headline: balanced error)."""
    folds: int | None = None
    """Folds per point; None: the preset's."""
    threads: int = 0
    """CPU threads for torch in each run; 0: torch's default where one run trains at a time,
    else each run's share of the CPUs: with --workers N on the local backend the cores divided
    among the N, on Ray the one CPU its task reserves (torch's default would give every run all
    the cores, and two such runs on two cores took 2.2 times as long as two of one thread)."""
    device: str = "auto"
    """'cpu', 'cuda' or 'auto'."""
    workers: int = 1
    """Runs trained at once (local processes; with --backend ray and no --address, the CPUs of
    the local Ray instance). Does not change any run's result."""
    backend: str = "local"
    """local, or ray: each run a Ray task, one per GPU where the cluster has GPUs (else per
    --threads CPUs); the cluster extra."""
    address: str | None = None
    """With --backend ray: the cluster to join (auto, HOST:6379 or ray://HOST:10001); every node
    must see --data and --out at the same path."""
    task: tuple[str, ...] = EVALUATED
    """Evaluated tasks: grasp, push or both."""
    condition: tuple[str, ...] = ()
    """Only these conditions, by the labels --plan prints (quoted, e.g. '50% push + 50% grasp');
    each brings the baseline it is paired with. None given: every condition."""
    total: tuple[int, ...] = ()
    """Only the points at these total sizes, among them the totals a preset leaves out unless
    named (quick: 20000). None given: every total of the preset's grid."""
    ema: float = 0.0
    """Evaluate, choose and save every run's moving average of the weights with this decay
    (train-mtl --ema; not the presets' recipe). 0: off, and the runs are the sweeps' without it."""
    bn_refresh: int | None = None
    """Re-estimate every run's BatchNorm averages over this many training batches before each
    evaluation (train-mtl --bn-refresh). None: each preset's recipe (0 for quick's `small` net,
    20 for paper), and the runs are the sweeps' without it."""
    budget: float = 1.0
    """Every point's iteration budget times this (the conditions at one total still train alike):
    whether a preset's budget is long enough. 1: the preset's, and the runs are the sweeps'."""

    def __post_init__(self):
        if "all" in self.figures:
            object.__setattr__(self, "figures", FIGURES)
        if self.preset not in PRESETS:
            raise ValueError(f"--preset must be one of {', '.join(PRESETS)}, got {self.preset!r}")
        if self.regime not in REGIMES:
            raise ValueError(f"--regime must be one of {', '.join(REGIMES)}, got {self.regime!r}")
        bad = [f for f in self.figures if f not in FIGURES]
        if bad or not self.figures:
            raise ValueError(f"unknown figure(s) {bad}; choose from {', '.join(FIGURES)} or all")
        if self.folds is not None and self.folds < 1:
            raise ValueError(f"--folds must be >= 1, got {self.folds}")
        if self.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {self.workers}")
        if self.bn_refresh is not None and self.bn_refresh < 0:
            raise ValueError(f"--bn-refresh must be >= 0, got {self.bn_refresh}")
        if not self.budget > 0:
            raise ValueError(f"--budget must be > 0, got {self.budget}")
        if not self.task or any(t not in EVALUATED for t in self.task):
            raise ValueError(f"--task must be among {', '.join(EVALUATED)}, got {' '.join(self.task) or 'none'}")
        object.__setattr__(self, "task", tuple(t for t in EVALUATED if t in self.task))  # one order, no repeats
        totals = sorted({p.total for f in self.figures
                         for p in points(f, PRESETS[self.preset], self.task, optional=True)})
        if any(t not in totals for t in self.total):
            raise ValueError(f"--total {' '.join(map(str, self.total))}: {' '.join(self.figures)} at the "
                             f"{self.preset} preset has the totals {' '.join(map(str, totals))}")
        labels = {p.condition for p in grid(self)}
        unknown = [c for c in self.condition if c not in labels]
        if unknown:
            raise ValueError(f"unknown condition(s) {unknown} for {' '.join(self.figures)} evaluated on "
                             f"{' and '.join(self.task)}; choose from: {'; '.join(sorted(labels))}")
        from pushgrasp.backends import check

        check(self.backend, self.address)

    @property
    def n_folds(self) -> int:
        return self.folds or PRESETS[self.preset].folds

    @property
    def run_threads(self) -> int:
        """The torch threads each run is given (``threads`` above)."""
        if self.threads:
            return self.threads
        if self.backend == "ray":
            return 1  # job_resources reserves one CPU for a run without --threads
        if self.workers == 1:
            return 0
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        return max(1, cores // self.workers)

    @property
    def runs_bn_refresh(self) -> int:
        """The batches every run re-estimates its BatchNorm averages over: --bn-refresh, or the
        preset's recipe (train-mtl's RECIPES) where it is not given."""
        from pushgrasp.learn.train import RECIPES

        return RECIPES[PRESETS[self.preset].arch]["bn_refresh"] if self.bn_refresh is None else self.bn_refresh


def train_config(sweep: Sweep, counts: dict[str, int], fold: int):
    """The TrainConfig of one run (its ``out`` left empty: the key decides it)."""
    from pushgrasp.learn.train import TrainConfig

    p = PRESETS[sweep.preset]
    total = sum(counts.values())
    return TrainConfig(data=sweep.data, out="", n_grasp=counts["grasp"], n_push=counts["push"],
                       n_poke=counts["poke"], arch=p.arch, iters=max(1, round(p.iterations(total) * sweep.budget)), batch=p.batch,
                       eval_every=p.eval_every, seed=fold, fold=fold, threads=sweep.run_threads, device=sweep.device,
                       val_share=p.val_share, val_max=p.val_max, ema=sweep.ema, bn_refresh=sweep.bn_refresh,
                       grasp_success_share=REGIMES[sweep.regime] if counts["grasp"] else 0.0)


def run_key(cfg, fingerprint: list) -> str:
    """A hash of everything that decides a run's result: its configuration less where it is
    written, how many threads or which device computes it, whether it may replace a folder
    (and less the fields added since at the value runs had before them), and the data's shards."""
    from pushgrasp.learn.train import ADDED_FIELDS, NOT_RESULT_FIELDS

    fields = {k: v for k, v in dataclasses.asdict(cfg).items()
              if k not in NOT_RESULT_FIELDS + ("data",) and not (k in ADDED_FIELDS and ADDED_FIELDS[k] == v)}
    blob = json.dumps({"config": fields, "data": fingerprint}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def grid(sweep: Sweep) -> list[Point]:
    """The points of the sweep's figures and evaluated tasks at its totals (every condition): the
    preset's grid, or the totals ``--total`` names, the preset's optional ones among them."""
    return [p for f in sweep.figures for p in points(f, PRESETS[sweep.preset], sweep.task, optional=bool(sweep.total))
            if not sweep.total or p.total in sweep.total]


def selected_points(sweep: Sweep) -> list[Point]:
    """The sweep's grid; with --condition, those conditions and the baselines they are paired with."""
    pts = grid(sweep)
    if not sweep.condition:
        return pts
    keep = {(p.figure, p.task, p.total, c) for p in pts if p.condition in sweep.condition
            for c in (p.condition, p.baseline) if c}
    return [p for p in pts if (p.figure, p.task, p.total, p.condition) in keep]


def plan(sweep: Sweep) -> list[tuple[Point, int, str, object]]:
    """(point, fold, run key, TrainConfig) for every selected point of the sweep and fold."""
    fingerprint = data_fingerprint(sweep.data)
    rows = []
    for point in selected_points(sweep):
        for fold in range(sweep.n_folds):
            cfg = train_config(sweep, point.count, fold)
            key = run_key(cfg, fingerprint)
            rows.append((point, fold, key, dataclasses.replace(cfg, out=str(Path(sweep.out) / "runs" / key))))
    return rows


RESULT_SETTINGS = ("preset", "regime", "ema", "bn_refresh", "budget")
"""What a folder's summary.json is of, beside its data: every sweep run into one --out folder
shares these, and the data's shards (``data_fingerprint``)."""
SCOPE = ("figures", "task", "condition", "total", "folds")
"""What the sweeps run into one folder may differ in: the summary is of all of them together."""


def _settings(sweep: Sweep) -> dict:
    return {k: getattr(sweep, k) for k in RESULT_SETTINGS} | {"bn_refresh": sweep.runs_bn_refresh}


def _entries(out: str) -> list[dict]:
    """OUT/sweep.json's record, one dict a sweep (a folder of an earlier version records its
    last sweep alone, as a bare dict)."""
    f = Path(out) / "sweep.json"
    if not f.is_file():
        return []
    record = json.loads(f.read_text())
    return record.get("sweeps", [record])


def recorded(sweep: Sweep) -> list[Sweep]:
    """The sweeps recorded as run into ``sweep``'s folder, on ``sweep``'s data folders; ValueError
    if one was run on other shards or with other settings than ``sweep``'s, whose results one
    summary cannot hold: it names them."""
    entries = _entries(sweep.out)
    fingerprint = data_fingerprint(sweep.data) if entries else None
    mine = _settings(sweep)
    out = []
    for d in entries:
        # the same shards whatever their folders are called from here (a record of an earlier
        # version names the folders alone: their shards as they are now)
        recorded_data = d["data_fingerprint"] if "data_fingerprint" in d else data_fingerprint(tuple(d["data"]))
        same_data = recorded_data == fingerprint
        d = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items() if k in {*RESULT_SETTINGS, *SCOPE}}
        other = Sweep(**d, data=sweep.data, out=sweep.out)  # threads, workers, backend change no result
        theirs = _settings(other)
        differ = [f"--{k.replace('_', '-')} {_flag(theirs[k])}" for k in RESULT_SETTINGS if theirs[k] != mine[k]]
        if not same_data:
            differ.insert(0, "other data (other shards than those of --data now)")
        if differ:
            raise ValueError(f"{sweep.out} holds a sweep run with {', '.join(differ)}; the runs.csv and "
                             f"summary.json of one folder are of one setting: give this sweep another --out")
        out.append(other)
    return out


def _flag(v) -> str:
    return " ".join(map(str, v)) if isinstance(v, tuple) else str(v)


def record(sweep: Sweep, version: str) -> None:
    """Add ``sweep`` to OUT/sweep.json's record unless a sweep of the same scope is there
    (ValueError, and nothing written, for a folder swept on other data or with other settings)."""
    entries = _entries(sweep.out)
    if not any(all(getattr(s, k) == getattr(sweep, k) for k in SCOPE) for s in recorded(sweep)):
        entries.append(dataclasses.asdict(sweep) | {"code_version": version,
                                                    "data_fingerprint": data_fingerprint(sweep.data)})
    (Path(sweep.out) / "sweep.json").write_text(json.dumps({"sweeps": entries}, indent=1))


def folder_plan(sweep: Sweep) -> list[tuple[Point, int, str, object]]:
    """The plan of ``sweep`` and of every sweep recorded in its folder: the rows of the
    folder's runs.csv and summary.json, one per point and fold (``sweep``'s own run where two
    sweeps' runs differ), in the order of the paper's grids whichever sweep asked."""
    rows = {}
    for s in [sweep, *recorded(sweep)]:
        for row in plan(s):
            rows.setdefault((row[0].figure, row[0].task, row[0].total, row[0].condition, row[1]), row)
    order = {(p.figure, p.task, p.total, p.condition): i for i, p in
             enumerate(p for f in FIGURES for p in points(f, PRESETS[sweep.preset], optional=True))}
    return [rows[k] for k in sorted(rows, key=lambda k: (order[k[:4]], k[4]))]


def check_sizes(rows) -> None:
    """Raise DatasetError before any training when the data cannot serve the largest count of
    a task in the sweep (reads through the dataset reader's cache: call inside ``cached()``)."""
    from pushgrasp.learn.train import load_training_data

    for task in ("grasp", "push", "poke"):
        largest = max((cfg for *_, cfg in rows), key=lambda c: c.counts[task], default=None)
        if largest is not None and largest.counts[task]:
            load_training_data(dataclasses.replace(largest, **{f"n_{t}": 0 for t in ("grasp", "push", "poke")
                                                              if t != task}))


def _done(run_dir: Path) -> dict | None:
    """The metrics of a finished run (metrics.json is written last, atomically), else None."""
    f = run_dir / "metrics.json"
    return json.loads(f.read_text()) if f.is_file() else None


def _train(job: tuple[str, object, str]) -> str:
    """One run of the sweep, on whichever worker: ``train-mtl``'s own ``run``, which resumes a
    run folder a killed worker left (state.pt)."""
    from pushgrasp.learn.train import run

    key, cfg, version = job
    run_dir = Path(cfg.out)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "key.json").write_text(json.dumps({"key": key, "code_version": version}))
    run(cfg)
    return key


def execute(sweep: Sweep, stop_after: int | None = None) -> list[dict]:
    """Train every run of the sweep that has not finished (at most ``stop_after`` of them),
    then write runs.csv, summary.json and the figures from every finished run of the sweeps
    run into its folder."""
    from tqdm import tqdm

    from pushgrasp.dataset.reader import cached

    rows = plan(sweep)
    todo = {}
    for _, _, key, cfg in rows:
        if key not in todo and _done(Path(cfg.out)) is None:
            todo[key] = cfg
    # smallest totals first, fold by fold: a sweep stopped early has whole points to show
    todo = dict(sorted(todo.items(), key=lambda kv: (sum(kv[1].counts.values()), kv[1].fold)))
    out = Path(sweep.out)
    out.mkdir(parents=True, exist_ok=True)
    version = code_version()
    record(sweep, version)  # refuses a folder swept with other settings before anything trains
    unique = len({key for _, _, key, _ in rows})
    print(f"reproduce: {len(rows)} points x folds on {unique} runs; {unique - len(todo)} already done, "
          f"{len(todo)} to train -> {out}", file=sys.stderr)
    jobs = [(key, cfg, version) for key, cfg in todo.items()][:stop_after]
    with cached(), connection(sweep.backend, sweep.workers, sweep.address):
        check_sizes(rows)
        bar = tqdm(total=len(jobs), desc="reproduce", unit="run", mininterval=0 if sys.stderr.isatty() else 60)
        workers = min(sweep.workers, max(1, len(jobs)))
        resources = job_resources(sweep.backend, sweep.device, sweep.threads)
        for key in run_jobs(_train, jobs, workers, sweep.backend, sweep.address, resources=resources):
            bar.set_postfix_str(f"{key} done")
            bar.update(1)
    bar.close()
    return write_results(sweep, folder_plan(sweep))


def _selected(metrics: dict, task: str) -> dict:
    """The evaluated task's figures at the iteration its validation figure chose (the last
    iteration's when the run had no validation set)."""
    chosen = metrics.get("selected", {}).get(task)
    if chosen:
        return {k: v for k, v in chosen.items() if not k.startswith("val_") and k != "iteration"} | {
            "selected_iteration": chosen["iteration"]}
    return {k: v for k, v in metrics.items() if k.startswith(task) and isinstance(v, float)} | {
        "selected_iteration": metrics["iterations"]}


RUN_COLUMNS = ["figure", "task", "regime", "total", "condition", "n_grasp", "n_push", "n_poke", "fold", "seed",
               "preset", "ema", "bn_refresh", "iterations", "selected_iteration", "run", "code_version", "baseline"]


def collect_rows(sweep: Sweep, rows) -> list[dict]:
    """runs.csv's rows for every finished run: the point, the run, and its figures."""
    out = []
    for point, fold, key, cfg in rows:
        m = _done(Path(cfg.out))
        if m is None:
            continue
        version = json.loads((Path(cfg.out) / "key.json").read_text()).get("code_version", "") \
            if (Path(cfg.out) / "key.json").is_file() else ""
        row = {"figure": point.figure, "task": point.task, "regime": sweep.regime, "total": point.total,
               "condition": point.condition, **{f"n_{t}": n for t, n in point.counts}, "fold": fold,
               "seed": cfg.seed, "preset": sweep.preset, "ema": cfg.ema, "bn_refresh": cfg.bn_refresh,
               "iterations": cfg.iters, "run": key, "code_version": version, "baseline": point.baseline or ""}
        row |= _selected(m, point.task)
        for k, v in m.items():  # the ceilings are the run's; the rest are its last iteration's
            if isinstance(v, float) and not k.startswith("val_") and k != "seconds":
                reference = "_ceiling" in k or k.endswith(("_mean", "_mean_m"))
                row[k if reference else f"last_{k}"] = v
        row["seconds"] = m["seconds"]
        out.append(row)
    return out


T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228)  # Student's t, 97.5%, df 1..10


def interval(values: list[float]) -> dict:
    """Mean and 95% t-interval over folds (no interval from one fold)."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return {"mean": mean, "ci95": [None, None], "n": n}
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    half = (T975[n - 2] if n - 1 <= len(T975) else 1.96) * sd / math.sqrt(n)
    return {"mean": mean, "ci95": [mean - half, mean + half], "n": n}


def summarise(sweep: Sweep, table: list[dict]) -> dict:
    """Per point: the headline figure's mean and interval over folds, and the per-fold paired
    difference from its baseline (negative: lower error than the baseline)."""
    points_out = []
    keyed = {}
    for r in table:
        keyed.setdefault((r["figure"], r["task"], r["total"], r["condition"]), {})[r["fold"]] = r
    for (figure, task, total, condition), folds in keyed.items():
        metric = HEADLINE[(task, sweep.regime)]
        first = next(iter(folds.values()))
        point = {"figure": figure, "task": task, "total": total, "condition": condition, "metric": metric,
                 "counts": {t: first[f"n_{t}"] for t in ("grasp", "push", "poke")}, "folds": sorted(folds),
                 **interval([r[metric] for r in folds.values()])}
        for extra in ("grasp_error", "grasp_balanced_error", "grasp_auc", "push_mse_m", "push_mse_ceiling",
                      "push_mse_mean"):
            if all(extra in r for r in folds.values()) and extra != metric:
                point[extra] = interval([r[extra] for r in folds.values()])["mean"]
        baseline = first["baseline"]
        if baseline:
            base = keyed.get((figure, task, total, baseline), {})
            common = sorted(set(folds) & set(base))
            if common:
                diffs = [folds[f][metric] - base[f][metric] for f in common]
                point["paired"] = {"baseline": baseline, **interval(diffs), "per_fold": diffs}
                # the other figures of the evaluated task, paired the same way (in the paper's
                # class regime the balanced error at 0.5 can sit at 0.5 where the AUC still ranks)
                point["paired_other"] = {
                    m: interval([folds[f][m] - base[f][m] for f in common]) for m in PAIRED_OTHER[task]
                    if m != metric and all(m in folds[f] and m in base[f] for f in common)}
        points_out.append(point)
    return {"preset": sweep.preset, "regime": sweep.regime, "ema": sweep.ema, "bn_refresh": sweep.runs_bn_refresh,
            "budget": sweep.budget,
            "headline": {t: HEADLINE[(t, sweep.regime)] for t in EVALUATED if any(r["task"] == t for r in table)},
            "left_out": PRESETS[sweep.preset].left_out, "points": points_out, "verdicts": verdicts(points_out)}


def _verdict(paired: dict | None) -> str:
    """'holds' when the whole interval of the paired difference lies below 0 (lower error),
    'reversed' when it lies above 0, else 'not resolved'."""
    if not paired or paired["ci95"][0] is None:
        return "not resolved"
    lo, hi = paired["ci95"]
    return "holds" if hi < 0 else ("reversed" if lo > 0 else "not resolved")


def verdicts(pts: list[dict]) -> list[dict]:
    """The paper's claims, each judged on the paired differences over folds."""
    by = {(p["figure"], p["task"], p["total"], p["condition"]): p for p in pts}
    out = []
    for p in pts:
        if p["figure"] == "fig5" and "paired" in p:
            out.append({"claim": f"replacing 50% of the {p['task']} data with {_other(p['task'])} data lowers "
                                 f"{p['task']} error at N = {p['total']}",
                        "verdict": _verdict(p["paired"]), "difference": p["paired"]["mean"],
                        "ci95": p["paired"]["ci95"], "folds": p["paired"]["n"]})
    for task, best in (("grasp", "r = 0.5"), ("push", "r = 0.75")):
        for total in sorted({p["total"] for p in pts if p["figure"] == "fig6" and p["task"] == task}):
            cands = [p for p in pts if p["figure"] == "fig6" and p["task"] == task and p["total"] == total]
            if len(cands) < 2 or (p := by.get(("fig6", task, total, best))) is None:
                continue
            lowest = min(cands, key=lambda c: c["mean"])["condition"]
            out.append({"claim": f"{best} is the best ratio for {task} at N = {total} (lower error than r = 1)",
                        "verdict": _verdict(p.get("paired")), "lowest_mean": lowest,
                        "difference": p.get("paired", {}).get("mean"), "ci95": p.get("paired", {}).get("ci95"),
                        "folds": p.get("paired", {}).get("n")})
    for task in dict.fromkeys(p["task"] for p in pts):
        mixes = {p["condition"]: p for p in pts if p["figure"] == "fig7" and p["task"] == task}
        if not mixes:
            continue
        two = [c for c in mixes if c.count("+") == 1]
        three = [c for c in mixes if c.count("+") == 2]
        for c in three:
            if "paired" in mixes[c]:
                out.append({"claim": f"{c} lowers {task} error against 100% {task} at N = {mixes[c]['total']}",
                            "verdict": _verdict(mixes[c]["paired"]), "difference": mixes[c]["paired"]["mean"],
                            "ci95": mixes[c]["paired"]["ci95"], "folds": mixes[c]["paired"]["n"]})
        if two and three:
            best2 = min(two, key=lambda c: mixes[c]["mean"])
            best3 = min(three, key=lambda c: mixes[c]["mean"])
            out.append({"claim": f"the best three-task mix beats the best two-task mix on {task} "
                                 f"(paper, grasping at 4K: 28% -> 26%)",
                        "best_two": [best2, mixes[best2]["mean"]], "best_three": [best3, mixes[best3]["mean"]],
                        "verdict": "not a paired test: both are chosen on the test figures, as in the paper"})
    return out


def write_results(sweep: Sweep, rows) -> list[dict]:
    out = Path(sweep.out)
    out.mkdir(parents=True, exist_ok=True)
    table = collect_rows(sweep, rows)
    columns = RUN_COLUMNS + sorted({k for r in table for k in r} - set(RUN_COLUMNS))
    with open(out / "runs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        w.writerows(table)
    if not table:
        return table
    summary = summarise(sweep, table)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    from pushgrasp.learn.plots import draw_figures

    draw_figures(summary, out)
    return table


def images(cfg) -> int:
    """Images through the shared tower in a run: 128 per task per iteration, 2 x 128 for push."""
    return cfg.iters * cfg.batch * ((cfg.n_grasp > 0) + 2 * (cfg.n_push > 0) + (cfg.n_poke > 0))


def print_plan(sweep: Sweep, rows) -> None:
    seen, todo = set(), {}
    for point, fold, key, cfg in rows:
        state = "done" if _done(Path(cfg.out)) else ("shared" if key in seen else "to train")
        if state == "to train":
            todo[key] = cfg
        seen.add(key)
        print(f"{point.figure} {point.task:5s} N={point.total:<6d} {point.condition:38s} fold {fold} "
              f"{cfg.iters:6d} it  {key}  {state}")
    n = sum(images(c) for c in todo.values())
    arch = PRESETS[sweep.preset].arch
    print(f"{len(seen)} runs, {len(todo)} to train: {n / 1e6:.1f} M images through the tower, about "
          f"{n / CPU_IMAGES_PER_S[arch] / 3600:.1f} h on 2 CPU cores at {CPU_IMAGES_PER_S[arch]} images/s "
          f"(sweeps there took 0.8 to 1.5 times as long; docs/benchmarks.md, \"Sweeps\")")


def _ci(ci) -> str:
    return f"[{ci[0]:.3f}, {ci[1]:.3f}]" if ci and ci[0] is not None else "(one fold)"


def format_summary(summary: dict) -> str:
    """The summary as Markdown: one row per point, then the verdicts."""
    lines = ["| figure | task | total | condition | folds | headline, mean [95%] | paired difference [95%] |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for p in summary["points"]:
        d = p.get("paired")
        diff = f"{d['mean']:+.3f} {_ci(d['ci95'])}" if d else ""
        lines.append(f"| {p['figure']} | {p['task']} | {p['total']} | {p['condition']} | {len(p['folds'])} | "
                     f"{p['metric']} {p['mean']:.3f} {_ci(p['ci95'])} | {diff} |")
    lines.append("")
    for v in summary["verdicts"]:
        detail = f" ({v['difference']:+.3f} {_ci(v['ci95'])}, {v['folds']} folds)" if v.get("difference") is not None \
            else ""
        lines.append(f"- {v['claim']}: **{v['verdict']}**{detail}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    headless()  # before mujoco loads
    p = parser(Sweep, prog="reproduce", description=__doc__.split("\n\n")[0])
    p.add_argument("--plan", action="store_true", help="list the runs and what is done; train nothing")
    p.add_argument("--summarise", action="store_true",
                   help="write runs.csv, summary.json and the figures from the runs finished so far; train nothing")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    from pushgrasp.dataset.reader import DatasetError, cached

    try:
        sweep = build(Sweep, a)
        if a.plan:
            recorded(sweep)  # a sweep the folder would refuse says so before its plan
            rows = plan(sweep)
            print_plan(sweep, rows)
            with cached():
                check_sizes(rows)  # a plan the data cannot serve says so, as the sweep would at its start
            return 0
        table = write_results(sweep, folder_plan(sweep)) if a.summarise else execute(sweep)
    except (ValueError, FileNotFoundError, DatasetError) as err:
        print(f"reproduce: error: {err}", file=sys.stderr)
        return 2
    drawn = []
    if table:
        summary = json.loads((Path(a.out) / "summary.json").read_text())
        print(format_summary(summary))
        drawn = [f + ".png" for f in FIGURES if any(p["figure"] == f for p in summary["points"])]
    print(f"reproduce: {len(table)} rows -> {Path(a.out) / 'runs.csv'}" + "".join(f", {f}" for f in
                                                                              (["summary.json"] if table else []) + drawn))
    return 0


if __name__ == "__main__":
    sys.exit(main())
