"""Reading shard folders into arrays, with the dataset contract checked.

    >>> from pushgrasp.dataset.reader import load_task
    >>> grasp = load_task(["data"], "grasp", "train")
    >>> grasp["patch"].shape, grasp["success"].mean()
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import h5py
import numpy as np

from pushgrasp.dataset import schema as S
from pushgrasp.dataset.writer import shard_glob


class DatasetError(ValueError):
    """A shard or folder that does not hold what the contract says; the message says what."""


def shard_paths(folders: list[str | Path], task: str, split: str) -> list[Path]:
    paths = []
    for folder in folders:
        folder = Path(folder)
        if not folder.is_dir():
            raise DatasetError(f"data folder {folder} does not exist")
        paths += sorted(folder.glob(shard_glob(task, split)))
    return paths


def check_shard(f: h5py.File, path: Path, task: str) -> None:
    """Raise DatasetError naming what is wrong with an open shard ``f``."""
    if S.ATTR_FORMAT_VERSION not in f.attrs or S.ATTR_TASK not in f.attrs:
        raise DatasetError(f"{path} is not a pushgrasp shard (no task/format_version attributes)")
    version = int(f.attrs[S.ATTR_FORMAT_VERSION])
    readable_versions = S.READABLE_VERSIONS.get(task, (S.FORMAT_VERSION,))
    if version not in readable_versions:
        readable = " or ".join(map(str, readable_versions))
        why = " (version 2 changed how pushes are aimed and framed and how a poke presses)" if version == 1 else ""
        raise DatasetError(f"{path} has format_version {version}; this version of pushgrasp reads {task} "
                           f"shards of version {readable}{why}. Re-collect it: 'collect --task {task} "
                           f"--n N --out {path.parent} --overwrite' (with the --split and --seed it was "
                           f"made with), or use the matching pushgrasp release")
    if f.attrs[S.ATTR_TASK] != task:
        raise DatasetError(f"{path} holds task {f.attrs[S.ATTR_TASK]!r}, expected {task!r}")
    if not f.attrs.get(S.ATTR_COMPLETE, False):
        raise DatasetError(f"{path} is not marked complete: it is a partial write; re-run collect")
    n = None
    for key, field in S.required(task, version).items():
        if key not in f:
            raise DatasetError(f"{path} lacks the field {key!r}")
        ds = f[key]
        if n is None:
            n = ds.shape[0]
        if ds.shape[0] != n:
            raise DatasetError(f"{path}: field {key!r} has {ds.shape[0]} rows, others {n}")
        shape = field.shape
        if any(s is not None and s != d for s, d in zip(shape, ds.shape[1:], strict=False)) or \
                len(ds.shape) - 1 != len(shape):
            raise DatasetError(f"{path}: field {key!r} has shape {ds.shape}, expected (N, {shape})")
        ok = ds.dtype.kind == "S" if field.dtype == "S" else ds.dtype == np.dtype(field.dtype)
        if np.dtype("S" if field.dtype == "S" else field.dtype).kind == "i" and ds.dtype.kind in "iu":
            ok = True  # any integer width reads as an index
        if not ok:
            raise DatasetError(f"{path}: field {key!r} has dtype {ds.dtype}, expected {field.dtype}")


_memo: dict | None = None  # set inside cached(): (folders, task, split, fields) -> arrays


@contextlib.contextmanager
def cached():
    """Inside this block load_task reads each (folders, task, split, fields) once and hands out
    the same arrays again (callers must not write into them): for sweeps of many runs on one
    dataset in one process."""
    global _memo
    outer, _memo = _memo, ({} if _memo is None else _memo)
    try:
        yield
    finally:
        _memo = outer


def load_task(folders: list[str | Path], task: str, split: str, fields: list[str] | None = None) -> dict:
    """Concatenate the ``task``/``split`` shards of ``folders``: field -> (N, ...) array.

    Returns an empty dict when no such shard exists. Raises DatasetError on a bad shard.
    """
    if _memo is None:
        return _read(folders, task, split, fields)
    key = (tuple(str(f) for f in folders), task, split, tuple(fields or ()))
    if key not in _memo:
        _memo[key] = _read(folders, task, split, fields)
    return dict(_memo[key])


def _read(folders: list[str | Path], task: str, split: str, fields: list[str] | None) -> dict:
    """Every field that all the shards hold (of ``fields`` if given). A field some shards hold
    and others lack (an optional one) is left out when ``fields`` is None and refused when it is
    asked for, so that the arrays returned always have one row per episode."""
    out: dict[str, list] = {}
    lacking: dict[str, Path] = {}
    paths = shard_paths(folders, task, split)
    for path in paths:
        try:
            with h5py.File(path, "r") as f:
                check_shard(f, path, task)
                for key in fields or f.keys():
                    if key in f:
                        out.setdefault(key, []).append(f[key][()])
                    else:
                        lacking.setdefault(key, path)
        except OSError as err:
            raise DatasetError(f"{path} cannot be read as HDF5 (truncated or foreign file): {err}") from None
    for key in [k for k in out if len(out[k]) < len(paths)]:
        if fields is not None:
            raise DatasetError(f"{len(out[key])} of the {len(paths)} {task}/{split} shards hold the field "
                               f"{key!r}, the others not ({lacking[key]} is one); read them apart, or "
                               f"re-collect one folder with the other's options")
        del out[key]
    return {k: np.concatenate(v) for k, v in out.items()}


def shard_config(path: Path) -> dict:
    with h5py.File(path, "r") as f:
        return json.loads(f.attrs[S.ATTR_CONFIG])
