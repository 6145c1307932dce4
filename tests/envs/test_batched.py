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
