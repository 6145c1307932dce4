"""The batched workcells (MuJoCo Warp, on Warp's CPU device) against each object's own workcell.

A grasp is run in C MuJoCo with the long schedule while every call to step is taped (the
controls, and the state whenever the primitive placed the arm kinematically). The tape is
then played in a batch of worlds, each holding one of the objects, and in each object's own
model put alone on the device."""

import numpy as np
import pytest

from pushgrasp.assets.index import load_objects
from pushgrasp.envs.primitives import grasp
from pushgrasp.envs.workcell import Workcell

mujoco_warp = pytest.importorskip("mujoco_warp", reason="the [gpu] extra: pip install '.[gpu]'")


def _taped_grasp(obj, seed):
    """(the grasp's outcome, its tape: per step call (n, qpos, qvel, ctrl before, qpos after))."""
    cell = Workcell(obj)
    tape, step = [], cell.step

    def taped(n):
        d = cell.data
        before = (n, d.qpos.copy(), d.qvel.copy(), d.ctrl.copy())
        step(n)
        tape.append(before + (d.qpos.copy(),))

    cell.step = taped
    cell.reset(np.random.default_rng(seed), pose=(0.0, 0.0, 0.3))
    return grasp(cell, 0.0, 0.0, 0.5), tape


def _play(worlds, tapes):
    """Play one tape per world; (chunks, worlds) largest |qpos| departure from the tape after each."""
    errors = np.zeros((len(tapes[0]), len(tapes)))
    for j in range(len(tapes[0])):
        qpos, qvel = worlds.qpos, worlds.qvel
        for w, tape in enumerate(tapes):
            if j == 0 or not np.array_equal(tape[j][1], tape[j - 1][4]):  # placed kinematically
                qpos[w], qvel[w] = tape[j][1], tape[j][2]
        worlds.set_state(qpos, qvel, np.stack([tape[j][3] for tape in tapes]))
        worlds.step(tapes[0][j][0])
        errors[j] = [np.abs(worlds.qpos[w] - tape[j][4]).max() for w, tape in enumerate(tapes)]
    return errors


class _Alone:
    """One object's own workcell model (``build_model``) put on the device as it is, one world."""

    def __init__(self, obj):
        import mujoco
        import warp

        from pushgrasp.envs.workcell import build_model

        model = build_model(obj)
        with warp.ScopedDevice("cpu"):
            self.m = mujoco_warp.put_model(model)
            self.d = mujoco_warp.put_data(model, mujoco.MjData(model), nworld=1, nconmax=64, njmax=256)

    def set_state(self, qpos, qvel, ctrl):
        for name, value in (("qpos", qpos), ("qvel", qvel), ("ctrl", ctrl)):
            getattr(self.d, name).assign(np.asarray(value, dtype=np.float32))

    def step(self, n):
        import warp

        with warp.ScopedDevice("cpu"):
            for _ in range(n):
                mujoco_warp.step(self.m, self.d)

    @property
    def qpos(self):
        return self.d.qpos.numpy().astype(np.float64)

    @property
    def qvel(self):
        return self.d.qvel.numpy().astype(np.float64)


def test_each_world_follows_its_own_object():
    from pushgrasp.envs.batched import BatchedWorkcells

    train = load_objects(None).split("train")
    by_parts = sorted(train[:12], key=lambda o: len(o.parts))
    objects = [by_parts[-1], by_parts[0], by_parts[len(by_parts) // 2]]  # most, fewest and middling parts
    assert len({len(o.parts) for o in objects}) == 3
    runs = [_taped_grasp(obj, k) for k, obj in enumerate(objects)]
    tapes = [tape for _, tape in runs]
    assert all(len(t) == len(tapes[0]) and [c[0] for c in t] == [c[0] for c in tapes[0]] for t in tapes)

    worlds = BatchedWorkcells(objects, nworld=4, device="cpu")
    worlds.place([2, 0, 1, 0])  # any world may hold any object, one object in several worlds
    batched = _play(worlds, [tapes[2], tapes[0], tapes[1], tapes[0]])
    alone = np.stack([_play(_Alone(obj), [tape])[:, 0] for obj, tape in zip(objects, tapes, strict=True)], axis=1)
    # a world holding an object is that object's own model on the device, to the bit
    for w, k in enumerate([2, 0, 1, 0]):
        assert np.array_equal(batched[:, w], alone[:, k]), (w, k)
    assert np.array_equal(batched[:, 1], batched[:, 3])  # the same object and tape in two worlds
    # float32 against C MuJoCo's float64: close while the object settles (the first chunks),
    # within millimetres over the whole grasp, where contacts amplify the difference
    assert batched[:4].max() < 1e-5 and batched.max() < 0.01
    with pytest.raises(ValueError, match="one object index"):
        worlds.place([0, 1, 2])


def _grasp_jobs(objects, seed, n):
    """The first ``n`` grasp episodes as collect draws them: (object index, episode on a cell)."""
    from pushgrasp.episodes.policies import make
    from pushgrasp.episodes.tasks import draw_episode, grasp_episode

    policy = make("grasp", "random")
    for i in range(n):
        _, rng, k = draw_episode(seed, "grasp", i, len(objects))
        yield k, lambda cell, rng=rng: grasp_episode(cell, rng, policy)


def test_episodes_run_in_the_worlds_as_on_their_own_workcells():
    """The project's grasp episodes, unchanged, in 3 worlds for 5 episodes (so worlds take new
    jobs), against the same episodes on C MuJoCo: the same objects and grasps, labels that
    mostly agree; and the batch gives the same rows when run again."""
    from pushgrasp.dataset import schema as S
    from pushgrasp.envs.batched import BatchedWorkcells
    from pushgrasp.envs.workcell import WorkcellCache

    objects = load_objects(None).split("train")
    cells = WorkcellCache()
    on_c = [fn(cells.get(objects[k])) for k, fn in _grasp_jobs(objects, 0, 5)]
    worlds = BatchedWorkcells(objects, nworld=3, device="cpu")
    runs = [{job: row for job, row, _ in worlds.run(_grasp_jobs(objects, 0, 5), WorkcellCache(len(objects)))}
            for _ in range(2)]
    with pytest.raises(ValueError, match="cache of at least"):  # a cache that would close a shared renderer
        next(worlds.run(_grasp_jobs(objects, 0, 1), WorkcellCache(2)))
    assert sorted(runs[0]) == list(range(5))
    for i, row in runs[0].items():
        assert not isinstance(row, Exception), row
        c = on_c[i]
        assert row[S.OBJECT_ID] == c[S.OBJECT_ID] and row[S.ANGLE_INDEX] == c[S.ANGLE_INDEX]
        assert np.abs(row[S.GRASP_XY] - c[S.GRASP_XY]).max() < 0.003  # the settled object within a patch pixel
        for key in row:  # run again: the same rows to the bit
            assert np.array_equal(row[key], runs[1][i][key]), key
    agree = sum(runs[0][i][S.SUCCESS] == on_c[i][S.SUCCESS] for i in range(5))
    assert agree >= 4, agree


def test_collect_with_the_warp_backend_writes_the_same_shards_and_resumes(tmp_path):
    from pushgrasp.collect.cli import CollectConfig, run
    from pushgrasp.dataset import schema as S
    from pushgrasp.dataset.reader import load_task

    common = dict(task="grasp", n=4, shard_size=2)
    local = run(CollectConfig(out=str(tmp_path / "local"), workers=1, **common))
    warp = run(CollectConfig(out=str(tmp_path / "warp"), backend="warp", worlds=3, device="cpu", **common))
    assert warp["written"] == local["written"] == 4 and warp["shards"] == 2
    assert warp["config"]["backend"] == "warp" and "backend" not in local["config"]
    assert warp["physics_steps_per_episode"] == pytest.approx(local["physics_steps_per_episode"])
    a, b = (load_task([tmp_path / d], "grasp", "train") for d in ("local", "warp"))
    assert set(a) == set(b)
    for key in (S.OBJECT_ID, S.EPISODE_SEED, S.EPISODE_INDEX, S.ANGLE_INDEX):
        assert np.array_equal(a[key], b[key]), key
    assert (a[S.SUCCESS] == b[S.SUCCESS]).sum() >= 3
    from pushgrasp.envs.workcell import moving

    moved = moving(b[S.OBJECT_VELOCITY])  # the worlds' velocities at the frame, as C MuJoCo's
    assert warp["frames_moving"] == moved.sum() and moved[2] and moving(a[S.OBJECT_VELOCITY])[2]  # proc_0023 rolls
    again = run(CollectConfig(out=str(tmp_path / "warp"), backend="warp", worlds=2, device="cpu", **common))
    assert again["shards_resumed"] == 2  # finished shards are not run again, whatever --worlds
    with pytest.raises(ValueError, match="another config"):  # C MuJoCo's shards are not extended with float32 ones
        run(CollectConfig(out=str(tmp_path / "local"), backend="warp", worlds=2, device="cpu", **common))
    for bad, message in (({"worlds": 0}, "--worlds must be at least 1"), ({"workers": 2}, "--workers sets processes"),
                         ({"sleep": True}, "--sleep is for C MuJoCo")):
        with pytest.raises(ValueError, match=message):
            CollectConfig(task="grasp", n=1, backend="warp", **bad)


@pytest.mark.parametrize("task", ["push", "poke"])
def test_pushes_and_pokes_run_on_the_warp_backend_as_on_c_mujoco(tmp_path, task):
    """The same seeded pushes and pokes on both backends: the same episodes and fields, the
    policy's choice (drawn from the settled scene's image) within a patch pixel, and the
    outcome's yes/no label (contact) agreeing on most of them."""
    from pushgrasp.collect.cli import CollectConfig, run
    from pushgrasp.dataset import schema as S
    from pushgrasp.dataset.reader import load_task

    common = dict(task=task, n=4)
    run(CollectConfig(out=str(tmp_path / "local"), workers=1, **common))
    run(CollectConfig(out=str(tmp_path / "warp"), backend="warp", worlds=4, device="cpu", **common))
    a, b = (load_task([tmp_path / d], task, "train") for d in ("local", "warp"))
    assert set(a) == set(b)
    both = np.intersect1d(a[S.EPISODE_INDEX], b[S.EPISODE_INDEX])
    assert len(both) >= 3
    a, b = ({k: v[np.isin(d[S.EPISODE_INDEX], both)] for k, v in d.items()} for d in (a, b))
    for key in (S.OBJECT_ID, S.EPISODE_SEED):
        assert np.array_equal(a[key], b[key]), key
    chosen = (lambda d: d[S.ACTION][:, :2]) if task == "push" else (lambda d: d[S.POKE_XY])
    assert np.abs(chosen(a) - chosen(b)).max() < 0.003
    assert (a[S.CONTACT] == b[S.CONTACT]).sum() >= len(both) - 1


def test_the_batched_renderer_draws_the_frames_the_cpu_renderer_draws(tmp_path):
    """--render warp: every world's frame from MuJoCo Warp's renderer in one draw. The same
    episodes give the same poses and angles as with the CPU renderer, grasp points within a
    pixel, mostly the same labels, and patches within a few grey levels of its (the two draw
    the same scene by other methods)."""
    from pushgrasp.collect.cli import CollectConfig, run
    from pushgrasp.dataset import schema as S
    from pushgrasp.dataset.reader import load_task

    common = dict(task="grasp", n=4, backend="warp", worlds=4, device="cpu")
    run(CollectConfig(out=str(tmp_path / "cpu"), **common))
    summary = run(CollectConfig(out=str(tmp_path / "warp"), render="warp", **common))
    assert summary["config"]["render"] == "warp"
    a, b = (load_task([tmp_path / d], "grasp", "train") for d in ("cpu", "warp"))
    for key in (S.OBJECT_ID, S.EPISODE_SEED, S.ANGLE_INDEX, S.OBJECT_POSE):  # decided before the frame
        assert np.array_equal(a[key], b[key]), key
    # drawn from the frame's silhouette: a pixel that differs may move the point, and the label may follow
    assert np.abs(a[S.GRASP_XY] - b[S.GRASP_XY]).max() < 0.003
    assert (a[S.SUCCESS] == b[S.SUCCESS]).sum() >= 3
    diff = np.abs(a[S.PATCH].astype(int) - b[S.PATCH].astype(int))
    assert diff.mean() < 2 and (diff > 8).mean() < 0.01, (diff.mean(), (diff > 8).mean())
    with pytest.raises(ValueError, match="another config"):  # frames of two renderers are not mixed in a folder
        run(CollectConfig(out=str(tmp_path / "cpu"), render="warp", **common))


def test_render_is_checked_against_the_backend_and_the_look():
    from pushgrasp.collect.cli import CollectConfig

    with pytest.raises(ValueError, match="fixed look"):
        CollectConfig(task="grasp", n=1, backend="warp", render="warp", appearance="random")
    with pytest.raises(ValueError, match="--render must be one of"):
        CollectConfig(task="grasp", n=1, backend="warp", render="gl")
    with pytest.raises(ValueError, match="renderer of --backend warp"):
        CollectConfig(task="grasp", n=1, render="warp")
    assert "render" not in CollectConfig(task="grasp", n=1, backend="warp").data_fields()
