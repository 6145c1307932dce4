"""`collect`: self-supervised grasp, push or poke episodes into sharded HDF5 files.

    $ collect --task grasp --n 40000 --out data
    $ collect --task push --n 5000 --out data --split test --workers 2

Episodes ``[i * shard_size, (i + 1) * shard_size)`` make shard ``{task}-{split}-{i:05d}.h5``.
Each episode's seed is a function of (seed, task, episode index) alone, so the data do not
depend on ``--workers`` and an interrupted run resumes by writing only missing shards.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import json
import logging
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from pushgrasp import headless, installed_version
from pushgrasp.backends import run_jobs
from pushgrasp.config import build, parser
from pushgrasp.dataset.writer import run_record_name, shard_glob, shard_name, summary_name

log = logging.getLogger(__name__)


# Fields a dataset's config records only when they differ from these (what every dataset
# before them was made with), so that the folders of earlier versions still resume.
UNRECORDED = {"schedule": "long", "modality": "rgb", "appearance": "fixed", "render": "cpu", "policy": "random",
              "sleep": False, "still": 0.0}


@dataclasses.dataclass(frozen=True)
class CollectConfig:
    task: str
    """grasp, push or poke."""
    n: int
    """Episodes to run (discarded ones count: a shard holds at most shard_size rows)."""
    out: str = "data"
    """Output folder; several tasks and splits may share one."""
    objects: str | None = None
    """Object set folder (default: the shipped set)."""
    split: str = "train"
    """Which objects: train, test (novel objects, for evaluation) or all; names the shards."""
    workers: int = 0
    """Processes; 0 = one per core. With --backend ray: the CPUs of the local Ray instance
    started when there is no --address. Does not change the data."""
    backend: str = "local"
    """local (processes on this machine), ray (each shard a Ray task; the cluster extra) or
    warp (episodes in --worlds MuJoCo Warp worlds at once; the gpu extra). local and ray do
    not change the data; warp's physics is float32, so it is recorded with the data."""
    worlds: int = 64
    """With --backend warp: how many worlds step together (each holds one episode)."""
    device: str | None = None
    """With --backend warp: the Warp device (cpu, cuda:0); default Warp's own (a GPU if any)."""
    render: str = "cpu"
    """With --backend warp: who draws the overhead frames: cpu (the renderer of every other
    backend) or warp (MuJoCo Warp's batched renderer, all worlds in one draw, the scene's fixed
    look only; its frames differ from the CPU renderer's by under a grey level on average, so it is
    recorded with the data)."""
    address: str | None = None
    """With --backend ray: the cluster to join (auto, HOST:6379 or ray://HOST:10001); every node
    must see --out and --objects at the same path."""
    seed: int = 0
    """Base seed of every episode."""
    shard_size: int = 200
    """Episodes per shard file."""
    save_images: bool = False
    """Also store the full overhead frames (256x256) of every episode."""
    overwrite: bool = False
    """Replace what DIR holds for this task and split if it was made with another config."""
    modality: str = "rgb"
    """rgb (the paper's images) or rgbd: each image also stored with the height the camera sees
    in its window (docs/dataset-format.md), for train-mtl --modality rgbd. Changes no episode."""
    appearance: str = "fixed"
    """fixed (the scene as scene.xml and the object set made it) or random: the table's colour,
    the lights and the object's colour within its material's range drawn for each episode,
    from a stream of its seed of their own (``envs.appearance``). Changes no episode, only
    how it looks."""
    schedule: str = "long"
    """Grasp only: how long each phase of a grasp runs: long (every grasp the whole lift and
    hold, as every dataset so far) or short (fewer physics steps; see docs/benchmarks.md for
    how often its labels differ from long's)."""
    sleep: bool = False
    """MuJoCo's sleeping: the object, once at rest on the table, is not simulated (no contacts
    found or solved) until the arm touches it. The same steps, each cheaper while the object
    sleeps; it changes the physics a little, so it is recorded with the data (how much it moves
    the labels: docs/benchmarks.md, "Sleeping objects"). Off by default, as for every dataset so far."""
    still: float = 0.0
    """Grasps and pushes: after the drop's settle, wait up to this many s more until the object
    is at rest (slower than 5 mm/s and 0.05 rad/s) before the frame is drawn, as a poke's
    episode always does. 0 (every dataset so far): drawn 0.2 s after the drop (the short
    schedule: at most 0.06 s after), when some objects of other sets are still moving; each
    row records the object's velocity at the frame, and the summary counts the frames drawn
    while it moved (frames_moving)."""
    policy: str = "random"
    """Grasp only: the registered grasp policy that draws each grasp (pushgrasp.episodes.policies):
    random (a point of the object and one of 18 angles, every dataset so far), near-heuristic (the
    centroid grasp across the short axis, its point moved about 1 cm and its angle up to 2 steps)
    or heuristic. For a trained model's choice, --model."""
    model: str | None = None
    """Grasp only: a train-mtl run (or checkpoint) whose grasp head picks each grasp, the best of
    its candidate points x 18 angles, instead of a random one. A second stage of data, in
    which the model's confident mistakes become training examples."""
    keep_workcells: int | None = None
    """Workcells each worker keeps built, about 2.6 MB each (default: one per object of the
    split, as long as all workers' fit in a quarter of the machine's memory, and at least 256).
    A workcell closed to stay within the bound is built again when its object comes back (the
    summary's workcells_built). Does not change the data."""

    def __post_init__(self):
        from pushgrasp.dataset.schema import MODALITIES, TASKS

        if self.task not in TASKS:
            raise ValueError(f"unknown task {self.task!r}; choose one of {', '.join(TASKS)}")
        if self.n < 1:
            raise ValueError(f"--n must be at least 1, got {self.n}")
        if self.split not in ("train", "test", "all"):
            raise ValueError(f"--split must be 'train', 'test' or 'all', got {self.split!r}")
        if self.workers < 0:
            raise ValueError(f"--workers must be >= 0 (0 = one per core), got {self.workers}")
        if self.shard_size < 1:
            raise ValueError(f"--shard-size must be at least 1, got {self.shard_size}")
        if self.keep_workcells is not None and self.keep_workcells < 1:
            raise ValueError(f"--keep-workcells must be at least 1, got {self.keep_workcells}")
        from pushgrasp.envs.appearance import APPEARANCES
        from pushgrasp.envs.primitives import SCHEDULES

        if self.modality not in MODALITIES:
            raise ValueError(f"--modality must be one of {', '.join(MODALITIES)}, got {self.modality!r}")
        if self.appearance not in APPEARANCES:
            raise ValueError(f"--appearance must be one of {', '.join(APPEARANCES)}, got {self.appearance!r}")
        if self.schedule not in SCHEDULES:
            raise ValueError(f"--schedule must be one of {', '.join(SCHEDULES)}, got {self.schedule!r}")
        if self.schedule != "long" and self.task != "grasp":
            raise ValueError(f"--schedule times grasps; it does not apply to --task {self.task}")
        if not self.still >= 0:
            raise ValueError(f"--still is a time in s, at least 0, got {self.still}")
        if self.still and self.task == "poke":
            raise ValueError("--still waits for grasps and pushes; a poke's episode always waits until the object "
                             "is at rest")
        if self.model is not None and self.task != "grasp":
            raise ValueError(f"--model chooses grasps; it does not apply to --task {self.task}")
        if self.policy != "random":
            from pushgrasp.episodes.policies import names

            drawn = [n for n in names("grasp") if n != "model"]
            if self.task != "grasp":
                raise ValueError(f"--policy draws grasps; it does not apply to --task {self.task}")
            if self.policy == "model" or self.model is not None:
                raise ValueError("--model chooses each grasp by the model's weights; give it without --policy")
            if self.policy not in drawn:
                raise ValueError(f"--policy must be one of {', '.join(drawn)}, got {self.policy!r}")
        if self.backend == "warp":
            from pushgrasp.envs.batched import RENDERERS, check_warp

            check_warp()
            if self.worlds < 1:
                raise ValueError(f"--worlds must be at least 1, got {self.worlds}")
            if self.workers:
                raise ValueError("--workers sets processes; --backend warp runs one process of --worlds worlds")
            if self.address is not None:
                raise ValueError("--address names a Ray cluster; use it with --backend ray")
            if self.keep_workcells is not None:
                raise ValueError("--keep-workcells bounds each worker's workcells; --backend warp keeps every "
                                 "object's, which its worlds share")
            if self.render not in RENDERERS:
                raise ValueError(f"--render must be one of {', '.join(RENDERERS)}, got {self.render!r}")
            if self.sleep:
                raise ValueError("--sleep is for C MuJoCo; --backend warp does not put its worlds to sleep")
            if self.render == "warp" and self.appearance != "fixed":
                raise ValueError("--render warp draws the scene's fixed look; --appearance random needs --render cpu")
            return
        if self.render != "cpu":
            raise ValueError("--render chooses the renderer of --backend warp; the other backends draw on the CPU")
        from pushgrasp.backends import check

        check(self.backend, self.address)

    def data_fields(self, model_hash: str | None = None) -> dict:
        """The fields that decide the data; how many, where they go, where they are computed and
        overwrite do not. The object set is recorded by the hash of its index, wherever its
        folder lies."""
        from pushgrasp.assets.index import load_objects

        d = dataclasses.asdict(self)
        for k in ("n", "out", "workers", "address", "overwrite", "worlds", "device", "keep_workcells"):  # n: a larger --n extends the same episodes
            d.pop(k)
        if d["backend"] != "warp":  # the other backends run the same C MuJoCo: the same data
            d.pop("backend")
        d["objects"] = load_objects(self.objects).index_hash
        from pushgrasp.dataset.schema import FORMAT_VERSION

        d["format_version"] = FORMAT_VERSION  # shards of another version are never resumed into
        for key, first in UNRECORDED.items():  # recorded only when not what every earlier dataset
            if d[key] == first:  # was made with, so that their folders still resume
                d.pop(key)
        if self.model is not None:  # the weights decide the data, wherever the file lies
            d["model"] = model_hash
        return d


# ---------------------------------------------------------------- worker side
_WORKER: dict = {}


def _init_worker(objects_root: str | None, split: str, task: str, model: str | None = None,
                 schedule: str = "long", modality: str = "rgb", keep_workcells: int | None = None,
                 processes: int | None = None, policy: str = "random", sleep: bool = False,
                 still: float = 0.0) -> None:
    """A worker's set-up. ``processes``: how many workers share this machine (None: one per core,
    as a Ray node runs them), for the default bound on workcells; ``sleep``: its workcells';
    ``still``: the grasp's or push's wait for rest before the frame."""
    from pushgrasp.assets.index import load_objects
    from pushgrasp.envs.workcell import Workcell, WorkcellCache, workcell_bound

    if multiprocessing.parent_process() is not None:  # a pool worker: Ctrl-C is the driver's to handle
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER["objects"] = load_objects(objects_root).split(split)
    _WORKER["cells"] = WorkcellCache(keep_workcells or workcell_bound(len(_WORKER["objects"]),
                                                                      processes or os.cpu_count() or 1),
                                    sleep=sleep)
    _WORKER["identity"] = Workcell(None, sleep=sleep).identity()  # the scene without an object: the same for every shard
    _WORKER["policy"] = _policy(task, policy, model)
    from pushgrasp.envs.primitives import SCHEDULES

    _WORKER["episode_args"] = {"heights": modality == "rgbd"} | (
        {"schedule": SCHEDULES[schedule]} if task == "grasp" else {}) | ({"still": still} if still else {})


def _policy(task: str, policy: str, model: str | None):
    """The policy that chooses each episode's action: the registry's ``policy`` (random unless
    --policy), or (grasp, ``--model``) the trained model's choice."""
    from pushgrasp.episodes.policies import make

    if model is None:
        return make(task, policy)
    return make(task, "model", checkpoint=model, threads=1)  # threads: one process per core already


def _cell(obj):
    return _WORKER["cells"].get(obj)


def _draw_episode(cfg: CollectConfig, i: int):
    """Episode ``i``'s seed, generator and object: what decides it before any workcell exists."""
    from pushgrasp.episodes.tasks import draw_episode

    return draw_episode(cfg.seed, cfg.task, i, len(_WORKER["objects"]))


def _episode(cfg: CollectConfig, i: int, seed: int, rng: np.random.Generator, cell) -> dict:
    """Run episode ``i`` on ``cell`` (a workcell of its object): its row. Raises Discard."""
    from pushgrasp.dataset import schema as S
    from pushgrasp.envs.appearance import episode_appearance
    from pushgrasp.episodes.tasks import EPISODES

    if cfg.appearance == "random":
        cell.set_appearance(episode_appearance(seed, cell.obj.material))
    row = EPISODES[cfg.task](cell, rng, _WORKER["policy"], cfg.save_images, **_WORKER["episode_args"])
    row[S.EPISODE_SEED] = np.int64(seed)
    row[S.EPISODE_INDEX] = np.int64(i)
    return row


def _write_shard(cfg: CollectConfig, index: int, out: str, fields: dict, outcomes: list, stats: dict) -> dict:
    """Write shard ``index`` from its episodes' outcomes in episode order (a row, or the Discard
    that ended the episode); ``stats`` adds the time and physics figures. Returns its stats."""
    from pushgrasp.dataset import schema as S
    from pushgrasp.dataset.writer import ShardWriter

    first = index * cfg.shard_size
    writer = ShardWriter(Path(out), cfg.task, cfg.split, index, {})
    discarded: collections.Counter = collections.Counter()
    for outcome in outcomes:
        if isinstance(outcome, Exception):
            discarded[str(outcome)] += 1
        else:
            writer.add(outcome)
    from pushgrasp.envs.workcell import moving

    stats = {"episodes": len(outcomes), "rows": len(writer.rows),
             "successes": sum(int(r.get(S.SUCCESS, 0)) for r in writer.rows), "discarded": dict(discarded),
             "frames_moving": sum(bool(moving(r[S.OBJECT_VELOCITY])) for r in writer.rows), **stats}
    inputs = {"object_index_hash": fields["objects"], **_WORKER["identity"]}
    writer.attrs = {S.ATTR_CONFIG: fields, S.ATTR_STATS: stats, S.ATTR_FIRST_EPISODE: first, S.ATTR_INPUTS: inputs}
    writer.finalize()
    return {"shard": writer.path.name, **stats}


def _run_shard(args: tuple[CollectConfig, int, str, dict]) -> dict:
    cfg, index, out, fields = args
    from pushgrasp.episodes.tasks import Discard

    first = index * cfg.shard_size
    outcomes, step_s, steps = [], 0.0, 0
    built = _WORKER["cells"].built
    t0 = time.perf_counter()
    for i in range(first, first + _expected_episodes(cfg, index)):
        seed, rng, k = _draw_episode(cfg, i)
        cell = _cell(_WORKER["objects"][k])
        s0, n0 = cell.step_seconds, cell.n_steps
        try:
            outcomes.append(_episode(cfg, i, seed, rng, cell))
        except Discard as err:
            outcomes.append(err)
        finally:
            step_s += cell.step_seconds - s0
            steps += cell.n_steps - n0
    return _write_shard(cfg, index, out, fields, outcomes,
                        {"seconds": time.perf_counter() - t0, "step_seconds": step_s, "physics_steps": steps,
                         "workcells_built": _WORKER["cells"].built - built})


def _run_shards_in_worlds(cfg: CollectConfig, todo: list[int], out: str, fields: dict) -> Iterator[dict]:
    """--backend warp: every episode of the shards ``todo`` in ``cfg.worlds`` MuJoCo Warp worlds at
    once, each shard written when its last episode ends. The same episodes, rows and shards as
    the other backends, from float32 physics."""
    from pushgrasp.envs.batched import BatchedWorkcells
    from pushgrasp.envs.workcell import WorkcellCache
    from pushgrasp.episodes.tasks import Discard

    _init_worker(cfg.objects, cfg.split, cfg.task, cfg.model, cfg.schedule, cfg.modality, policy=cfg.policy,
                 still=cfg.still)
    worlds = BatchedWorkcells(_WORKER["objects"], cfg.worlds, cfg.device, render=cfg.render)
    cells = WorkcellCache(len(_WORKER["objects"]))  # every object's workcell kept: worlds' views share them
    episodes = [i for index in todo for i in range(index * cfg.shard_size,
                                                     index * cfg.shard_size + _expected_episodes(cfg, index))]

    def jobs():
        for i in episodes:
            seed, rng, k = _draw_episode(cfg, i)
            yield k, functools.partial(_episode, cfg, i, seed, rng)

    outcomes: dict[int, tuple] = {}
    left = {index: _expected_episodes(cfg, index) for index in todo}
    t0, s0 = time.perf_counter(), worlds.step_seconds
    for job, outcome, steps in worlds.run(jobs(), cells):
        if isinstance(outcome, Exception) and not isinstance(outcome, Discard):
            raise outcome
        i = episodes[job]
        outcomes[i] = (outcome, steps)
        index = i // cfg.shard_size
        left[index] -= 1
        if left[index] == 0:
            first, n = index * cfg.shard_size, _expected_episodes(cfg, index)
            done = [outcomes.pop(j) for j in range(first, first + n)]
            share = n / len(episodes)
            yield _write_shard(cfg, index, out, fields, [o for o, _ in done],
                               {"seconds": share * (time.perf_counter() - t0),
                                "step_seconds": share * (worlds.step_seconds - s0),
                                "physics_steps": sum(steps for _, steps in done)})


# ---------------------------------------------------------------- driver side
def _expected_episodes(cfg: CollectConfig, index: int) -> int:
    first = index * cfg.shard_size
    return max(0, min(first + cfg.shard_size, cfg.n) - first)


def _read_stats(path: Path, fields: dict, episodes: int) -> dict | None:
    """Stats of a finished shard of this config with ``episodes`` episodes, or None if the file
    is not one (partial, unreadable, of fewer episodes, or its arrays not as long as it says)."""
    import h5py

    from pushgrasp.dataset import schema as S

    try:
        with h5py.File(path, "r") as f:
            if not f.attrs.get(S.ATTR_COMPLETE, False) or json.loads(f.attrs[S.ATTR_CONFIG]) != fields:
                return None
            stats = json.loads(f.attrs[S.ATTR_STATS])
            if stats["episodes"] != episodes or any(len(f[k]) != stats["rows"] for k in f):
                return None
            return {"shard": path.name, **stats}
    except (OSError, KeyError, ValueError):
        return None


def _shard_config(path: Path) -> dict | None:
    import h5py

    from pushgrasp.dataset import schema as S

    try:
        with h5py.File(path, "r") as f:
            return json.loads(f.attrs[S.ATTR_CONFIG]) if f.attrs.get(S.ATTR_COMPLETE, False) else None
    except (OSError, KeyError, ValueError):
        return None


def _lock(out: Path):
    """Hold ``out``'s lock (released when the file closes or the process dies, however it dies):
    one collect writes into a folder at a time."""
    import fcntl

    f = open(out / ".collect.lock", "a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder = f.read().strip() or "another process"
        f.close()
        raise ValueError(f"{out} is being written by another collect ({holder}); wait for it to finish "
                         f"or use another --out") from None
    f.seek(0)
    f.truncate()
    f.write(f"pid {os.getpid()}")
    f.flush()
    return f


def _refuse(cfg: CollectConfig, out: Path, where: str, old: dict, fields: dict) -> None:
    def value(config: dict, key: str):
        return config.get(key, UNRECORDED.get(key))

    keys = list(fields) + [k for k in old if k not in fields]  # a field either side leaves out, too
    diff = {k: (value(old, k), value(fields, k)) for k in keys if value(old, k) != value(fields, k)}
    raise ValueError(f"{where} holds {cfg.task}/{cfg.split} data made with another config (old, new: {diff}); "
                     f"use another --out, the same settings, or --overwrite")


def _check_existing(cfg: CollectConfig, out: Path, fields: dict) -> None:
    """Refuse (or with --overwrite delete) what the folder holds of this task and split that was
    made otherwise: by the run record, and by each shard's own record."""
    config_path = out / run_record_name(cfg.task, cfg.split)
    shards = sorted(out.glob(shard_glob(cfg.task, cfg.split)))
    if config_path.exists() and json.loads(config_path.read_text()) != fields:
        if not cfg.overwrite:
            _refuse(cfg, out, str(out), json.loads(config_path.read_text()), fields)
        for p in shards:
            p.unlink()
        shards = []
    for p in shards:
        old = _shard_config(p)
        if old is not None and old != fields:
            if not cfg.overwrite:
                _refuse(cfg, out, str(p), old, fields)
            p.unlink()
    beyond = [p for p in out.glob(shard_glob(cfg.task, cfg.split))
              if int(p.stem.rsplit("-", 1)[1]) * cfg.shard_size >= cfg.n]
    if beyond and cfg.overwrite:
        for p in beyond:
            p.unlink()
    elif beyond:
        last = max(int(p.stem.rsplit("-", 1)[1]) for p in beyond)
        raise ValueError(f"{out} holds {cfg.task}/{cfg.split} shards beyond --n {cfg.n} (up to shard {last}, "
                         f"episodes from {last * cfg.shard_size}); ask for at least --n "
                         f"{(last + 1) * cfg.shard_size}, use another --out, or --overwrite to drop them")


def _remove_partial(cfg: CollectConfig, out: Path) -> None:
    """Delete the hidden files of this task and split's shards that were never renamed into place."""
    for p in out.glob(f".{shard_glob(cfg.task, cfg.split)}*.tmp"):
        p.unlink()


def _prepare_out(cfg: CollectConfig, fields: dict):
    """Make and lock ``--out`` and check what it holds; returns (folder, lock)."""
    out = Path(cfg.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise ValueError(f"cannot write to --out {cfg.out!r}: {err.strerror}") from None
    lock = _lock(out)
    try:
        _check_existing(cfg, out, fields)
        _remove_partial(cfg, out)  # left by a killed run (no other run writes here: the lock is ours)
        config_path = out / run_record_name(cfg.task, cfg.split)
        tmp = config_path.with_name(f".{config_path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(fields, indent=1))
        os.replace(tmp, config_path)
    except BaseException:
        lock.close()
        raise
    return out, lock


def _summary(cfg: CollectConfig, fields: dict, results: list[dict], done: list[dict], wall: float,
             workers: int) -> dict:
    """The run's summary over every shard, resumed ones included (its physics steps too: a count,
    kept in each shard's stats); speed over the shards run now."""
    ran = [r for r in results if r["shard"] not in {d["shard"] for d in done}]
    counted = [r for r in results if "physics_steps" in r]  # shards of older versions may lack it
    discarded: collections.Counter = collections.Counter()
    for r in results:
        discarded.update(r["discarded"])
    rows = sum(r["rows"] for r in results)
    ran_episodes = sum(r["episodes"] for r in ran)
    grasp = cfg.task == "grasp"
    summary = {
        "task": cfg.task, "split": cfg.split, "episodes": cfg.n, "written": rows,
        "successes": sum(r["successes"] for r in results) if grasp else None,
        "success_rate": (sum(r["successes"] for r in results) / rows) if grasp and rows else None,
        "discarded": dict(discarded), "shards": len(results), "shards_resumed": len(done),
        # rows whose frame was drawn while the object moved (Workcell.at_rest's test), over the
        # shards that count them (those of older versions do not)
        "frames_moving": sum(r["frames_moving"] for r in results if "frames_moving" in r),
        "frames_counted": sum(r["rows"] for r in results if "frames_moving" in r),
        "wall_seconds": wall, "episodes_per_second": ran_episodes / wall if wall > 0 and ran_episodes else None,
        "physics_seconds": sum(r["step_seconds"] for r in ran),
        "physics_steps_per_episode": (sum(r["physics_steps"] for r in counted) / sum(r["episodes"] for r in counted)
                                      if counted else None),
        "worker_seconds": sum(r["seconds"] for r in ran), "workers": workers, "backend": cfg.backend,
        # workcells the workers built (once per object met, and again per object met after its was closed)
        "workcells_built": sum(r.get("workcells_built", 0) for r in ran),
        # the physics' version: datasets of another MuJoCo are other data (docs/benchmarks.md, "MuJoCo 4.1")
        "mujoco": installed_version("mujoco"),
        "config": fields,
    }
    if summary["physics_seconds"]:
        summary["worker_time_over_physics"] = summary["worker_seconds"] / summary["physics_seconds"]
    return summary


def run(cfg: CollectConfig) -> dict:
    """Collect (or finish collecting, or extend to a larger ``n``) the episodes of ``cfg``;
    returns the summary."""
    from pushgrasp.assets.index import load_objects

    if not load_objects(cfg.objects).split(cfg.split):  # fails early on a bad folder
        raise ValueError(f"the object set has no {cfg.split!r} objects")
    model_hash = None
    if cfg.model is not None:  # a wrong checkpoint fails here, not in every worker
        from pushgrasp.episodes.policies import make

        model_hash = make("grasp", "model", checkpoint=cfg.model).fingerprint
    fields = cfg.data_fields(model_hash)
    out, lock = _prepare_out(cfg, fields)
    try:
        return _collect(cfg, out, fields)
    finally:
        lock.close()


def _collect(cfg: CollectConfig, out: Path, fields: dict) -> dict:
    from tqdm import tqdm

    done, todo = [], []
    for i in range(-(-cfg.n // cfg.shard_size)):
        stats = _read_stats(out / shard_name(cfg.task, cfg.split, i), fields, _expected_episodes(cfg, i))
        (done.append(stats) if stats else todo.append(i))
    start = time.perf_counter()
    workers = 1 if cfg.backend == "warp" else min(cfg.workers or os.cpu_count() or 1, max(1, len(todo)))
    results = list(done)
    bar = tqdm(total=cfg.n, initial=sum(s["episodes"] for s in done), unit="ep", desc=f"collect {cfg.task}",
               mininterval=0.1 if sys.stderr.isatty() else 30, smoothing=0.1)

    def record(r: dict) -> None:
        results.append(r)
        bar.update(r["episodes"])
        rows = sum(x["rows"] for x in results)
        if cfg.task == "grasp" and rows:
            bar.set_postfix(success=f"{sum(x['successes'] for x in results) / rows:.1%}", refresh=False)
        log.debug("shard %s: %d rows in %.1f s", r["shard"], r["rows"], r["seconds"])

    if cfg.backend == "warp":
        shards = _run_shards_in_worlds(cfg, todo, str(out), fields) if todo else iter(())
    else:
        shards = run_jobs(_run_shard, [(cfg, i, str(out), fields) for i in todo], workers, cfg.backend, cfg.address,
                          init=_init_worker,
                          initargs=(cfg.objects, cfg.split, cfg.task, cfg.model, cfg.schedule, cfg.modality,
                                    cfg.keep_workcells, workers if cfg.backend == "local" else None, cfg.policy,
                                    cfg.sleep, cfg.still))
    for r in shards:
        record(r)
    bar.close()
    unseen = [r["shard"] for r in results if not (out / r["shard"]).is_file()]
    if unseen:  # written by a worker whose --out is another folder at the same path
        raise ValueError(f"{len(unseen)} shard(s) a worker wrote are not in {out} (first: {unseen[0]}); every Ray "
                         f"node must see --out as the same shared folder (docs/scaling.md)")
    _remove_partial(cfg, out)  # a worker that died mid-write left one; the shard was written again
    summary = _summary(cfg, fields, results, done, time.perf_counter() - start, workers)
    tmp = out / f".{summary_name(cfg.task, cfg.split)}.tmp"
    tmp.write_text(json.dumps(summary, indent=1))
    os.replace(tmp, out / summary_name(cfg.task, cfg.split))
    return summary


def main(argv: list[str] | None = None) -> int:
    headless()  # before mujoco loads
    p = parser(CollectConfig, prog="collect", description=__doc__.split("\n\n")[0])
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        cfg = build(CollectConfig, args)
        s = run(cfg)
    except (ValueError, FileNotFoundError) as err:
        print(f"collect: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a full disk, a folder that vanished
        print(f"collect: error: {err.strerror or err}: {err.filename or args.out}; the finished shards are kept, "
              f"run the same command again to resume", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("collect: interrupted; the finished shards are kept, run the same command again to resume",
              file=sys.stderr)
        return 130
    rate = f", success {s['success_rate']:.1%}" if s["success_rate"] is not None else ""
    eps = f"{s['episodes_per_second']:.1f} episodes/s" if s["episodes_per_second"] else "nothing left to run"
    print(f"collect {s['task']}/{s['split']}: {s['written']} of {s['episodes']} episodes written{rate}; "
          f"discarded {_discarded(s['discarded'])}; {s['wall_seconds']:.1f} s, {eps}"
          f" -> {Path(cfg.out) / summary_name(cfg.task, cfg.split)}")
    if s["frames_moving"]:
        from pushgrasp.episodes.scene import moving_frames

        print(f"collect: {moving_frames(s['frames_moving'], s['frames_counted'])}; --still S waits up to S s for "
              f"rest before the frame (other data: a new --out)")
    return 0


def _discarded(reasons: dict) -> str:
    """'0', or the count and its reasons: '3 (diverged 2, no contact 1)'."""
    total = sum(reasons.values())
    if not total:
        return "0"
    return f"{total} (" + ", ".join(f"{why} {n}" for why, n in collections.Counter(reasons).most_common()) + ")"


if __name__ == "__main__":
    sys.exit(main())
