"""Shard files: create -> add -> finalize, never read as finished before they are.

    >>> w = ShardWriter(path, task="grasp", split="train", attrs={...})
    >>> w.add(row); w.add(row)
    >>> w.finalize()        # written to a hidden temporary name, fsynced, renamed into place

A shard exists under its final name only once it is complete: a run killed at any moment
leaves at most a hidden ``.*.tmp`` file, which the next run deletes.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np
from pushgrasp.collect import schema as S


def tmp_path(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp")


class ShardWriter:
    def __init__(self, path: Path, task: str, split: str, attrs: dict):
        self.path = Path(path)
        self.task, self.split, self.attrs = task, split, attrs
        self.rows: list[dict] = []
        self.done = False

    def add(self, row: dict) -> None:
        if self.done:
            raise RuntimeError(f"{self.path} is already finalized")
        self.rows.append(row)

    def finalize(self) -> Path:
        """Write every row, flush and fsync, then rename into place; returns the path."""
        tmp = tmp_path(self.path)
        with h5py.File(tmp, "w") as f:
            f.attrs[S.ATTR_TASK] = self.task
            f.attrs[S.ATTR_FORMAT_VERSION] = S.FORMAT_VERSION
            f.attrs[S.ATTR_SPLIT] = self.split
            for key, value in self.attrs.items():
                f.attrs[key] = json.dumps(value) if isinstance(value, dict | list) else value
            keys = self.rows[0].keys() if self.rows else S.REQUIRED[self.task].keys() | S.COMMON.keys()
            for key in keys:
                if self.rows:
                    data = np.stack([np.asarray(r[key]) for r in self.rows])
                    if data.dtype.kind == "U":
                        data = data.astype("S")
                else:
                    kind, shape = S.REQUIRED[self.task].get(key) or S.COMMON[key]
                    data = np.zeros((0, *[s or 0 for s in shape]), dtype="S1" if kind == "S" else kind)
                f.create_dataset(key, data=data, compression="gzip" if data.ndim >= 3 else None,
                                 compression_opts=1 if data.ndim >= 3 else None)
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
