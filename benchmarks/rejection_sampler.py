"""`collect` with another draw of random grasp points, to measure how tightly two physics
variants then pair episode by episode (a measurement; the package's draw is unchanged).

    $ .venv/bin/python benchmarks/rejection_sampler.py --task grasp --n 10000 --out A [--schedule short --sleep]
    $ .venv/bin/python benchmarks/label_agreement.py A B

The package draws a point of the object's silhouette by its index among the silhouette's
pixels, so a silhouette that differs by one pixel anywhere (another settle time, sleeping,
float32 physics) redraws the point anywhere on the object. Here each point is drawn instead
by rejection: uniform points of the whole frame from a generator of the point's own (one draw
of the episode's generator per point, whatever the silhouette), the first that falls on the
silhouette taken. The distribution is the same (uniform over the silhouette), but a changed
pixel moves the point only if a draw lands on it. Runs `collect` in this process (one
worker: a spawned worker would not see the patched draw); every other argument is collect's.
"""

import sys

import numpy as np

BATCH = 256  # frame points tried at once


def iter_on_mask_by_rejection(camera, mask, rng, n):
    """As ``episodes.scene.iter_on_mask``, each point drawn by rejection in the whole frame."""
    if not mask.any():
        raise ValueError("the object's image region is empty")
    h, w = mask.shape
    for _ in range(n):
        own = np.random.default_rng(int(rng.integers(2**63)))
        while True:
            uv = own.uniform((0, 0), (w, h), size=(BATCH, 2))
            hit = mask[uv[:, 1].astype(int), uv[:, 0].astype(int)]
            if hit.any():
                uv = uv[int(np.argmax(hit))]
                break
        yield camera.pixel_to_table(uv[None])[0], uv


def main(argv=None) -> int:
    from pushgrasp.collect import cli
    from pushgrasp.episodes import scene

    scene.iter_on_mask = iter_on_mask_by_rejection  # samples_on_mask looks it up at each call
    args = list(sys.argv[1:] if argv is None else argv)
    return cli.main(args + ["--workers", "1"])


if __name__ == "__main__":
    sys.exit(main())
