"""Shard files: create -> add -> finalize, never read as finished before they are.

    >>> w = ShardWriter(folder, task="grasp", split="train", index=3, attrs={...})
    >>> w.add(row); w.add(row)           # each row checked against schema.FIELDS[task]
    >>> w.finalize()                     # grasp-train-00003.h5: hidden temporary name, fsync, rename

A shard exists under its final name only once it is complete: a run killed at any moment
leaves at most a hidden ``.*.tmp`` file, which the next run deletes. This module owns the
names of every file a dataset folder holds.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from pushgrasp.dataset import schema as S


def shard_name(task: str, split: str, index: int) -> str:
    """File name of shard ``index``: episodes [index * shard_size, (index + 1) * shard_size)."""
    return f"{task}-{split}-{index:05d}.h5"


def shard_glob(task: str, split: str) -> str:
    """Glob pattern of every shard of ``task`` and ``split``."""
    return f"{task}-{split}-*.h5"


def run_record_name(task: str, split: str) -> str:
    """The resolved collect config of a folder's ``task``/``split`` shards."""
    return f"collect-{task}-{split}.json"


def summary_name(task: str, split: str) -> str:
    return f"summary-{task}-{split}.json"


def tmp_path(path: Path) -> Path:
    """The hidden name a shard is written under, unique to the writing process."""
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


class RowError(ValueError):
    """A row that does not match the dataset contract; the message names the field."""


def check_row(task: str, row: dict) -> None:
    """Raise RowError unless ``row`` holds every required field of ``task``, no undeclared one,
    each with the declared dtype and per-row shape."""
    fields = S.FIELDS[task]
    unknown = sorted(set(row) - set(fields))
    if unknown:
        raise RowError(f"{task} row has undeclared field(s) {unknown}; declare them in pushgrasp.dataset.schema")
    missing = sorted(k for k in S.required(task) if k not in row)
    if missing:
        raise RowError(f"{task} row lacks the field(s) {missing}")
    for key, value in row.items():
        f, a = fields[key], np.asarray(value)
        ok = a.dtype.kind in "SU" if f.dtype == "S" else a.dtype == np.dtype(f.dtype)
        if not ok:
            raise RowError(f"{task} field {key!r} has dtype {a.dtype}, declared {f.dtype}")
        if a.ndim != len(f.shape) or any(s is not None and s != d for s, d in zip(f.shape, a.shape, strict=True)):
            raise RowError(f"{task} field {key!r} has shape {a.shape}, declared {f.shape}")


class ShardWriter:
    """Collects the rows of one shard and writes it whole."""

    def __init__(self, folder: Path, task: str, split: str, index: int, attrs: dict):
        if task not in S.FIELDS:
            raise ValueError(f"unknown task {task!r}; choose one of {', '.join(S.TASKS)}")
        self.path = Path(folder) / shard_name(task, split, index)
        self.task, self.split, self.attrs = task, split, attrs
        self.rows: list[dict] = []
        self.done = False

    def add(self, row: dict) -> None:
        if self.done:
            raise RuntimeError(f"{self.path} is already finalized")
        check_row(self.task, row)
        if self.rows and row.keys() != self.rows[0].keys():
            raise RowError(f"{self.task} row has fields {sorted(row)}, the shard's first row "
                           f"{sorted(self.rows[0])}: a shard stores one set of fields")
        self.rows.append(row)

    def _arrays(self) -> dict[str, np.ndarray]:
        if not self.rows:  # an empty shard still holds every required field, with no rows
            return {k: np.zeros((0, *[s or 0 for s in f.shape]), dtype="S1" if f.dtype == "S" else f.dtype)
                    for k, f in S.required(self.task).items()}
        out = {}
        for key in self.rows[0]:
            data = np.stack([np.asarray(r[key]) for r in self.rows])
            out[key] = data.astype("S") if data.dtype.kind == "U" else data
        return out

    def finalize(self) -> Path:
        """Write every row, flush and fsync, then rename into place; returns the path."""
        tmp = tmp_path(self.path)
        with h5py.File(tmp, "w") as f:
            f.attrs[S.ATTR_TASK] = self.task
            f.attrs[S.ATTR_FORMAT_VERSION] = S.FORMAT_VERSION
            f.attrs[S.ATTR_SPLIT] = self.split
            for key, value in self.attrs.items():
                f.attrs[key] = json.dumps(value) if isinstance(value, dict | list) else value
            for key, data in self._arrays().items():
                big = data.ndim >= 3
                f.create_dataset(key, data=data, compression="gzip" if big else None,
                                 compression_opts=1 if big else None)
            f.attrs[S.ATTR_COMPLETE] = True
            f.flush()
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)
        dir_fd = os.open(self.path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
        self.done = True
        return self.path
