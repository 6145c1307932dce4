"""An object set of N entries made from a smaller set's training objects, for memory benchmarks:
each entry a distinct object id on one of the source's meshes, so a worker meets N workcells
without N CoACD runs (a workcell costs the same memory whether or not its mesh files are shared).

    $ .venv/bin/python benchmarks/wide_set.py SOURCE_SET OUT 1000
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main() -> int:
    source, out, n = Path(sys.argv[1]).resolve(), Path(sys.argv[2]), int(sys.argv[3])
    index = json.loads((source / "objects.json").read_text())
    train = [o for o in index["objects"] if o["split"] == "train"]
    out.mkdir(parents=True, exist_ok=True)
    if not (out / "meshes").exists():
        (out / "meshes").symlink_to(source / "meshes")
    objects = [dict(train[k % len(train)], object_id=f"wide_{k:04d}", split="train") for k in range(n)]
    index = {**index, "source": f"{index['source']} x {n} entries", "objects": objects}
    (out / "objects.json").write_text(json.dumps(index, indent=1))
    print(f"{out}: {n} entries on {len(train)} meshes of {source}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
