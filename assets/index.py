"""Reading an object set's index, ``objects.json`` (written by ``build-assets``).

    >>> from pushgrasp.assets.index import load_objects
    >>> objects = load_objects()          # the shipped default set
    >>> [o.object_id for o in objects.split("test")][:3]
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

from pushgrasp.assets.build import INDEX_NAME, INDEX_VERSION, SHIPPED

SPLITS = ("train", "test", "all")  # "all": every object of the set, whatever its split


@dataclasses.dataclass(frozen=True)
class ObjectEntry:
    """One object of a set. Paths are absolute; lengths in m, mass in kg."""

    object_id: str
    split: str
    visual: Path
    parts: tuple[Path, ...]
    mass: float
    com: tuple[float, float, float]
    fullinertia: tuple[float, ...]
    material: dict
    extent: float
    source: str


@dataclasses.dataclass(frozen=True)
class ObjectSet:
    root: Path
    objects: tuple[ObjectEntry, ...]
    index_hash: str = ""
    """First 24 hex digits of the SHA-256 of objects.json: what identifies the set."""

    def split(self, name: str) -> tuple[ObjectEntry, ...]:
        if name not in SPLITS:
            raise ValueError(f"unknown split {name!r}; choose one of {', '.join(SPLITS)}")
        return tuple(o for o in self.objects if name == "all" or o.split == name)

    def by_id(self, object_id: str) -> ObjectEntry:
        for o in self.objects:
            if o.object_id == object_id:
                return o
        raise KeyError(f"no object {object_id!r} in {self.root}")


def load_objects(root: str | Path | None = None) -> ObjectSet:
    """Load the object set in ``root`` (default: the set shipped under ``assets/objects``).

    Raises:
        FileNotFoundError: the folder has no ``objects.json``; the message says how to make one.
        ValueError: the index is of another version or lists no objects.
    """
    # Absolute: MuJoCo resolves a relative mesh file against the scene file's folder, not the cwd.
    root = Path(root).resolve() if root is not None else SHIPPED
    path = root / INDEX_NAME
    if not path.is_file():
        raise FileNotFoundError(
            f"{root} has no {INDEX_NAME}: it is not an object set. Build one with "
            f"'build-assets --source procedural --out {root}' or 'build-assets --source MESH_FOLDER --out {root}'"
        )
    raw = path.read_bytes()
    try:
        index = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not a readable object index ({err}); rebuild it with build-assets") from None
    if index.get("index_version") != INDEX_VERSION:
        raise ValueError(f"{path} has index_version {index.get('index_version')!r}, expected {INDEX_VERSION}; rebuild it")
    try:
        objects = _entries(root, index)
    except (KeyError, TypeError) as err:
        raise ValueError(f"{path}: an object entry lacks or mistypes {err}; rebuild it with build-assets") from None
    if not objects:
        raise ValueError(f"{path} lists no objects")
    return ObjectSet(root=root, objects=objects, index_hash=hashlib.sha256(raw).hexdigest()[:24])


def _entries(root: Path, index: dict) -> tuple[ObjectEntry, ...]:
    return tuple(
        ObjectEntry(
            object_id=o["object_id"], split=o["split"], visual=root / o["visual"],
            parts=tuple(root / p for p in o["parts"]), mass=o["mass"], com=tuple(o["com"]),
            fullinertia=tuple(o["fullinertia"]), material=o["material"], extent=o["extent"],
            source=o["source"],
        )
        for o in index["objects"]
    )
