"""`evaluate-in-sim`: the trained model against baselines, closed loop, on novel objects.

    $ evaluate-in-sim --checkpoint runs/mtl --task all --episodes 100 --out runs/mtl/eval
    $ evaluate-in-sim --objects my_objects --task grasp --episodes 200 --out baselines  # no model yet

Every policy meets the same seeded episodes (same object, same pose), so comparisons are
paired (``evaluate.rollouts``). Grasps and pushes are executed with the primitives
``collect`` uses, and a grasp succeeds by the same test. Statistics: ``evaluate.stats``;
plots and the table: ``evaluate.report``.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import os
import sys
from pathlib import Path

import numpy as np

from pushgrasp import headless
from pushgrasp.backends import connection, run_jobs
from pushgrasp.config import build, parser
from pushgrasp.dataset import schema as S
from pushgrasp.evaluate.report import format_table

log = logging.getLogger(__name__)

TASK_CHOICES = ("grasp", "push", "poke", "all")
BASELINES = ("random", "heuristic")  # the default; any registered grasp policy but the model may be one
SPLITS = ("train", "test", "all")


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    checkpoint: str | None = None
    """Run folder or model.safetensors written by train-mtl; without it only the baselines run
    (grasp and push episodes; --out needed), e.g. on one's own objects before any training."""
    task: str = "all"
    """grasp, push, poke or all (the heads the model has)."""
    episodes: int = 100
    """Episodes per task; every policy runs each of them."""
    objects: str | None = None
    """Object set folder (default: the shipped set)."""
    split: str = "test"
    """Which objects: test (novel), train, or all."""
    seed: int = 0
    """Seed of the evaluation episodes (scenes and the policies' streams)."""
    out: str | None = None
    """Output folder (default: CHECKPOINT_RUN/eval)."""
    baselines: tuple[str, ...] = dataclasses.field(default=BASELINES, metadata={"comma": True})
    """Grasp baselines beside the model, comma-separated: any registered grasp policy
    (pushgrasp.episodes.policies); none: --baselines ''."""
    rollout_images: int = 4
    """Episodes per task drawn as before/after images."""
    candidates: int | None = None
    """Grasp points on the object's image region that the model scores, each at 18 angles
    (default: the model policy's, 64)."""
    symmetries: bool = False
    """Score each grasp by the mean over the 8 quarter turns and mirrors of its patch."""
    axes: bool = False
    """Also score the silhouette's centroid and points along its two principal axes (13 more
    grasp points, the heuristic's among them)."""
    ensemble: tuple[str, ...] = dataclasses.field(default=(), metadata={"comma": True})
    """More grasp models (runs or checkpoint files, comma-separated), e.g. trained on the same
    grasps from other seeds: each grasp is scored by the mean predicted success of the
    checkpoint's grasp head and theirs. Grasp episodes only."""
    veto: float = 0.0
    """Grasp where the heuristic does unless the model predicts that grasp succeeds less often
    than this (then the model's best candidate); 0: off, the model's best always. Grasp episodes only."""
    near_axis: int | None = None
    """Let the model choose only among the angles within this many steps (10 degrees each) of
    the heuristic's, across the silhouette's short axis; its points as without it. Grasp episodes only."""
    still: float = 0.0
    """Grasp episodes only: after the drop's 0.2 s settle, wait up to this many s more until the
    object is at rest before the frame that chooses the grasp is drawn (0: drawn at 0.2 s, as in
    every evaluation of record; some registry meshes are still moving then, docs/results.md,
    "Out-of-family objects")."""
    workers: int = 1
    """Processes the episodes are spread over (one torch thread each when more than 1); with
    --backend ray and no --address, the CPUs of the local Ray instance. Does not change the results."""
    threads: int = 0
    """torch's CPU threads in each process; 0: torch's default with one worker, 1 with more.
    The thread count moves the model's scores in their last bits (docs/results.md, "Runs that repeat")."""
    backend: str = "local"
    """local (processes on this machine) or ray (each episode a Ray task; the cluster extra)."""
    address: str | None = None
    """With --backend ray: the cluster to join (auto, HOST:6379 or ray://HOST:10001); every node
    must see the checkpoint and --objects at the same path."""

    def __post_init__(self):
        if self.task not in TASK_CHOICES:
            raise ValueError(f"--task must be one of {', '.join(TASK_CHOICES)}, got {self.task!r}")
        if self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {self.episodes}")
        if self.candidates is not None and self.candidates < 1:
            raise ValueError(f"--candidates must be >= 1, got {self.candidates}")
        if self.threads < 0:
            raise ValueError(f"--threads must be >= 0 (0 = torch's default), got {self.threads}")
        if not 0.0 <= self.veto < 1.0:
            raise ValueError(f"--veto is a predicted success in [0, 1), got {self.veto}")
        half = S.N_ANGLES // 2  # the farthest an angle can be from another, in steps
        if self.near_axis is not None and not 0 <= self.near_axis < half:
            raise ValueError(f"--near-axis is a number of angle steps ({S.ANGLE_STEP_DEG:g} degrees each) in "
                             f"[0, {half}) ({half} or more is every angle: leave it out), got {self.near_axis}")
        if self.still < 0:
            raise ValueError(f"--still is a time in s, at least 0, got {self.still}")
        if self.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {self.workers}")
        from pushgrasp.backends import check

        check(self.backend, self.address)
        if self.checkpoint is None:
            self._check_without_model()
        if self.split not in SPLITS:
            raise ValueError(f"--split must be one of {', '.join(SPLITS)}, got {self.split!r}")
        from pushgrasp.episodes.policies import names  # here, not at import: it loads mujoco

        known = [n for n in names("grasp") if n != "model"]
        bad = [b for b in self.baselines if b not in known]
        if bad:
            raise ValueError(f"unknown baseline(s) {bad}; choose from {', '.join(known)}")

    def _check_without_model(self) -> None:
        """Without --checkpoint only the baselines run: refuse what needs the model."""
        if self.task == "poke":
            raise ValueError("--task poke evaluates the model's poke head: it needs --checkpoint")
        if self.task == "grasp" and not self.baselines:
            raise ValueError("no --checkpoint and no --baselines: nothing to evaluate")
        if self.out is None:
            raise ValueError("without --checkpoint there is no run folder to write into: give --out")
        model_only = {"--candidates": self.candidates is not None, "--symmetries": self.symmetries,
                      "--axes": self.axes, "--ensemble": bool(self.ensemble), "--veto": bool(self.veto),
                      "--near-axis": self.near_axis is not None}
        asked = [name for name, on in model_only.items() if on]
        if asked:
            raise ValueError(f"{', '.join(asked)} change(s) how the model grasps: it needs --checkpoint")


def _policies(cfg: EvalConfig, net, norm: dict, device, task: str) -> dict:
    """The policies of ``task``'s episodes, by name: the model's (when there is one) and the baselines."""
    from pushgrasp.episodes.policies import make

    if task == "grasp":
        chosen = {"candidates": cfg.candidates} if cfg.candidates is not None else {}
        model = {} if net is None else {
            "model": make("grasp", "model", net=net, device=device, symmetries=cfg.symmetries, axes=cfg.axes,
                          ensemble=_ensemble(cfg), veto=cfg.veto, near_axis=cfg.near_axis, **chosen)}
        return {**model, **{b: make("grasp", b) for b in cfg.baselines}}
    model = {} if net is None else {"model": make("push", "model", net=net, norm=norm, device=device)}
    return {**model, "no push": make("push", "no push"), "random": make("push", "random")}


def _model(cfg: EvalConfig) -> tuple:
    """(network, label normalisation) of ``--checkpoint``; (None, {}) without one: the baselines alone."""
    from pushgrasp.learn import checkpoint

    return checkpoint.load(cfg.checkpoint) if cfg.checkpoint else (None, {})


def _ensemble(cfg: EvalConfig) -> tuple:
    """The networks of ``--ensemble``, each checked for a grasp head."""
    from pushgrasp.learn import checkpoint

    nets = tuple(checkpoint.load(path)[0] for path in cfg.ensemble)
    for path, net in zip(cfg.ensemble, nets, strict=True):
        if "grasp" not in net.tasks:
            raise ValueError(f"--ensemble {path} has no grasp head (its heads: {', '.join(net.tasks)})")
    return nets


# ------------------------------------------------------------------ episodes, on whichever worker
_WORKER: dict = {}


def _prepare(cfg: EvalConfig, task: str) -> None:
    """A worker's model, episodes and policies for ``task`` (once per process)."""
    from pushgrasp.assets.index import load_objects
    from pushgrasp.evaluate import rollouts

    if cfg.threads or cfg.workers > 1 or cfg.backend == "ray":  # by default one core per worker
        import torch

        torch.set_num_threads(cfg.threads or 1)
    net, norm = _model(cfg)
    eps = rollouts.EvalEpisodes(load_objects(cfg.objects).split(cfg.split), cfg.seed, task,
                                still=cfg.still if task == "grasp" else 0.0)
    if task == "poke":
        _WORKER["episode"] = lambda i, draw: (rollouts.poke_episode_rows(eps, i, net, norm, "cpu"), [])
    else:
        one = rollouts.grasp_episode if task == "grasp" else rollouts.push_episode
        policies = _policies(cfg, net, norm, "cpu", task)
        _WORKER["episode"] = lambda i, draw: one(eps, i, policies, draw)


def _episode(job: tuple[int, bool]) -> tuple[int, list, list]:
    i, draw = job
    return (i, *_WORKER["episode"](i, draw))


def _evaluate(cfg: EvalConfig, task: str, norm: dict, out: Path, bar) -> tuple[dict, list]:
    """Run (or finish) ``task``'s episodes, spread over the backend's workers; every episode's
    rows are recorded as it ends, and the results are summarised in episode order. ``norm``:
    the checkpoint's label normalisation (the poke figures are read through it)."""
    from pushgrasp.evaluate import report, rollouts

    progress = rollouts.Progress(out / f".progress-{task}.jsonl", _key(cfg))
    images = 0 if task == "poke" else cfg.rollout_images
    todo, by_episode = progress.todo(cfg.episodes, bar, redo_below=images)
    drawn = {}
    jobs = [(i, i < images) for i in todo]
    for i, rows, pictures in run_jobs(_episode, jobs, min(cfg.workers, max(1, len(jobs))), cfg.backend, cfg.address,
                                      init=_prepare, initargs=(cfg, task)):
        progress.add(i, rows)
        by_episode[i], drawn[i] = rows, pictures
        bar.update(1)
    rows = [r for i in sorted(by_episode) for r in by_episode[i]]
    if task == "poke":
        poke = norm["poke"]
        return rollouts.summarise_poke(rows, np.array(poke["mean"]), np.array(poke["std"])), rows
    if task == "grasp":
        result = rollouts.summarise_grasp(rows, [*(["model"] if cfg.checkpoint else []), *cfg.baselines])
    else:
        result = rollouts.summarise_push(rows)
    # one column per policy that ran
    report.save_grid([d for i in sorted(drawn) for d in drawn[i]], out / f"rollouts_{task}.png", cols=len(result))
    return result, rows


_LATER = {"ensemble": (), "veto": 0.0, "near_axis": None, "still": 0.0}  # options added later, and their "off"


def _key(cfg: EvalConfig) -> str:
    """What decides an evaluation's episodes: its configuration (but the output folder, the
    images drawn, where it is computed and how many episodes: a killed evaluation run again
    with more episodes keeps those it finished) and the checkpoint's bytes."""
    import hashlib

    from pushgrasp.learn.checkpoint import checkpoint_path

    fields = {k: v for k, v in dataclasses.asdict(cfg).items()
              if k not in ("out", "episodes", "rollout_images", "workers", "threads", "backend", "address")
              and not (k in _LATER and v == _LATER[k])}  # as before these existed: unfinished runs resume
    h = hashlib.sha256(json.dumps(fields, sort_keys=True, default=str).encode())
    for path in (*([cfg.checkpoint] if cfg.checkpoint else []), *cfg.ensemble):
        h.update(checkpoint_path(path).read_bytes())
    return h.hexdigest()[:16]


def _heads(cfg: EvalConfig, net) -> list[str]:
    """The tasks to evaluate: those asked that the model has a head for; without a model, the
    tasks with baselines (grasp with --baselines, push)."""
    if net is None:
        return [cfg.task] if cfg.task != "all" else ["grasp", "push"] if cfg.baselines else ["push"]
    tasks = [t for t in ("grasp", "push", "poke") if t in net.tasks] if cfg.task == "all" else [cfg.task]
    for t in tasks:
        if t not in net.tasks:
            raise ValueError(f"the checkpoint {cfg.checkpoint} has no {t} head (its heads: {', '.join(net.tasks)}); "
                             f"train with --n-{t} > 0 or pick another --task")
    return tasks


def _write(out: Path, results: dict, rows: list[dict]) -> None:
    from pushgrasp.evaluate import report

    tmp = out / ".results.json.tmp"
    tmp.write_text(json.dumps(results, indent=1))
    os.replace(tmp, out / "results.json")
    keys = sorted({k for r in rows for k in r})
    with open(out / "episodes.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    report.plot_results(results, out / "results.png")
    report.plot_objects(rows, out / "objects_grasp.png")
    for p in out.glob(".progress-*.jsonl"):  # the results stand: nothing left to resume
        p.unlink()


def grasp_rows(out: Path | str, policy: str) -> dict[int, dict]:
    """Episode -> the row (``episodes.csv``'s columns, as text) of each of ``policy``'s grasp
    episodes in the evaluation written to ``out`` (empty when it holds none of them)."""
    with open(Path(out) / "episodes.csv", newline="") as f:
        return {int(r["episode"]): r for r in csv.DictReader(f) if r["task"] == "grasp" and r["policy"] == policy}


def grasp_outcomes(out: Path | str, policy: str) -> dict[int, tuple[int, str]]:
    """Episode -> (success, object id) of ``policy``'s grasp episodes, as ``grasp_rows``."""
    return {i: (int(r["success"]), r["object_id"]) for i, r in grasp_rows(out, policy).items()}


def policy_outcomes(spec: str) -> dict[int, tuple[int, str]]:
    """``RUN:POLICY`` (an evaluation's output folder and a policy named in it) -> its grasp
    episodes, as ``grasp_outcomes``; ValueError naming what is wrong when there are none."""
    folder, _, policy = spec.rpartition(":")
    if not folder:
        raise ValueError(f"{spec}: expected RUN_FOLDER:POLICY, e.g. eval:model")
    path = Path(folder) / "episodes.csv"
    if not path.is_file():
        raise ValueError(f"{path}: no such file (is {folder} an evaluate-in-sim output folder?)")
    episodes = grasp_outcomes(folder, policy)
    if not episodes:
        raise ValueError(f"{path}: no grasp episodes of policy {policy!r}")
    return episodes


def run(cfg: EvalConfig) -> dict:
    """Evaluate ``cfg.checkpoint`` (or, without one, the baselines alone) on every task asked;
    writes the outputs, returns the results."""
    from tqdm import tqdm

    from pushgrasp.assets.index import load_objects

    if not load_objects(cfg.objects).split(cfg.split):
        raise ValueError(f"the object set has no {cfg.split!r} objects")
    net, norm = _model(cfg)
    tasks = _heads(cfg, net)
    if cfg.ensemble:
        if "grasp" not in tasks:
            raise ValueError("--ensemble scores grasps: it needs --task grasp or all, with a grasp head")
        _ensemble(cfg)  # each one there and with a grasp head, before any episode
    for name, on in (("--veto", bool(cfg.veto)), ("--near-axis", cfg.near_axis is not None), ("--still", bool(cfg.still))):
        if on and "grasp" not in tasks:
            raise ValueError(f"{name} is for grasp episodes: it needs --task grasp or all, with a grasp head")
    out = Path(cfg.out) if cfg.out else (Path(cfg.checkpoint) if Path(cfg.checkpoint).is_dir()
                                         else Path(cfg.checkpoint).parent) / "eval"
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(dataclasses.asdict(cfg), indent=1))
    results, rows = {}, []
    with connection(cfg.backend, cfg.workers, cfg.address):
        for t in tasks:
            with tqdm(total=cfg.episodes, desc=f"evaluate {t}", unit="ep",
                      mininterval=0.1 if sys.stderr.isatty() else 30) as bar:
                results[t], r = _evaluate(cfg, t, norm, out, bar)
            rows += r
    _write(out, results, rows)
    return results


def main(argv: list[str] | None = None) -> int:
    headless()  # before mujoco loads
    p = parser(EvalConfig, prog="evaluate-in-sim", description=__doc__.split("\n\n")[0])
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        results = run(build(EvalConfig, a))
    except (ValueError, FileNotFoundError) as err:
        print(f"evaluate-in-sim: error: {err}", file=sys.stderr)
        return 2
    print(format_table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
