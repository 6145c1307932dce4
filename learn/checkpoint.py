"""Checkpoints: safetensors weights plus JSON metadata (preset, tasks, target statistics).

    >>> save(path, net, norm)
    >>> net, norm = load(path, expect_preset="small")

safetensors files hold tensors and strings only, so loading one executes no code.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from safetensors.torch import load_file, save_file

from pushgrasp.learn.model import MultiTaskNet

CHECKPOINT = "model.safetensors"


def save(path: Path, net: MultiTaskNet, norm: dict, extra: dict | None = None) -> Path:
    """Write atomically: a temporary file renamed into place."""
    path = Path(path)
    meta = {"preset": net.preset, "tasks": json.dumps(list(net.tasks)), "norm": json.dumps(norm),
            "head_norm": json.dumps(net.head_norm), "modality": net.modality,
            "extra": json.dumps(extra or {})}
    tmp = path.with_name(f".{path.name}.tmp")
    save_file({k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()}, str(tmp), metadata=meta)
    os.replace(tmp, path)
    return path


def checkpoint_path(path: Path | str) -> Path:
    """The checkpoint file of a run folder (or the file itself); FileNotFoundError if none."""
    path = Path(path)
    if path.is_dir():
        path = path / CHECKPOINT
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path} (train-mtl writes RUN/{CHECKPOINT})")
    return path


def load(path: Path | str, expect_preset: str | None = None, device: str = "cpu") -> tuple[MultiTaskNet, dict]:
    """Load a checkpoint file, or the one inside a run folder.

    Raises:
        FileNotFoundError: no checkpoint there.
        ValueError: it was made with another preset than ``expect_preset``.
    """
    path = checkpoint_path(path)
    from safetensors import SafetensorError, safe_open

    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
        for key in ("preset", "tasks", "norm"):
            if key not in meta:
                raise ValueError(f"no {key!r} in its metadata")
        if expect_preset is not None and meta["preset"] != expect_preset:
            raise ValueError(f"it holds a {meta['preset']!r} model, not {expect_preset!r}; pass --arch {meta['preset']}")
        # Checkpoints written before head_norm and modality existed have neither: the paper's heads and input.
        net = MultiTaskNet(meta["preset"], tuple(json.loads(meta["tasks"])), json.loads(meta.get("head_norm", "false")),
                           meta.get("modality", "rgb"))
        net.load_state_dict(load_file(str(path), device="cpu"))
        norm = json.loads(meta["norm"])
    except (SafetensorError, OSError, RuntimeError, TypeError, KeyError, json.JSONDecodeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ValueError(f"{path} is not a train-mtl checkpoint this version can load ({first})") from None
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
    return net.to(device).eval(), norm
