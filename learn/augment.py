"""The eight exact symmetries of a top-down view (rotations by 90 degrees, mirror images).

    >>> g = sample(128, rng)                              # one transform per example
    >>> patches, angle = grasp(patches, angle, g)         # uint8 (B, 64, 64, 3), int (B,)
    >>> begin, end, act = push(begin, end, act, g)       # action in the window frame, metres

The camera looks straight down with image right = table +x and image up = table +y, the
table is uniform and the light comes from above, so turning the scene a quarter turn or
mirroring it gives another scene the robot could have met, with its labels transformed
exactly: no interpolation, nothing invented. A transform is (k, f): mirror left-right when
f, then turn k quarter turns counter-clockwise.

Labels: a grasp angle theta (the fingers close along (cos theta, sin theta)) becomes
180 deg - theta under the mirror and theta + 90 deg under a quarter turn, modulo 180 deg
(the gripper is symmetric), i.e. index a -> (18 - a) % 18 and a -> (a + 9) % 18. A point
(x, y) of a push action becomes (-x, y) and (-y, x). A poke's response does not change.
"""

from __future__ import annotations

import numpy as np
import torch

N_ANGLES = 18
QUARTER = N_ANGLES // 2  # 90 deg in angle bins of 10 deg
ALL = [(k, f) for k in range(4) for f in range(2)]  # the eight transforms


def sample(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 2) int: (quarter turns k in 0..3, mirror f in 0..1) per example."""
    return np.stack([rng.integers(0, 4, n), rng.integers(0, 2, n)], axis=1)


def images(x: torch.Tensor, g: np.ndarray) -> torch.Tensor:
    """Apply per-example transforms ``g`` to a (B, H, W, C) batch."""
    out = x.clone()
    for k in range(4):
        for f in range(2):
            idx = np.flatnonzero((g[:, 0] == k) & (g[:, 1] == f))
            if len(idx) == 0 or (k == 0 and f == 0):
                continue
            sel = x[torch.as_tensor(idx)]
            if f:
                sel = sel.flip(2)  # columns: image right -> left, table x -> -x
            out[torch.as_tensor(idx)] = torch.rot90(sel, k, dims=(1, 2))  # counter-clockwise as seen
    return out


def angles(a: torch.Tensor, g: np.ndarray) -> torch.Tensor:
    """Grasp angle indices (B,) under the transforms."""
    k = torch.as_tensor(g[:, 0], dtype=a.dtype)
    f = torch.as_tensor(g[:, 1], dtype=torch.bool)
    mirrored = torch.where(f, (N_ANGLES - a) % N_ANGLES, a)
    return (mirrored + QUARTER * k) % N_ANGLES


def points(xy: torch.Tensor, g: np.ndarray) -> torch.Tensor:
    """Planar points (B, 2) in a frame centred on the image centre, under the transforms."""
    x, y = xy[:, 0].clone(), xy[:, 1].clone()
    f = torch.as_tensor(g[:, 1], dtype=torch.bool)
    x = torch.where(f, -x, x)
    k = torch.as_tensor(g[:, 0])
    out_x, out_y = x.clone(), y.clone()
    for turns in range(1, 4):  # a rotation by turns x 90 deg: (cos, sin) of the angle
        sel = k == turns
        c, s = [(0, 1), (-1, 0), (0, -1)][turns - 1]
        out_x = torch.where(sel, c * x - s * y, out_x)
        out_y = torch.where(sel, s * x + c * y, out_y)
    return torch.stack([out_x, out_y], dim=1)


def grasp(patches: torch.Tensor, angle: torch.Tensor, g: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    return images(patches, g), angles(angle, g)


def push(begin: torch.Tensor, end: torch.Tensor, raw_action: torch.Tensor,
         g: np.ndarray) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Both images and the raw action (B, 5) = (x_s, y_s, x_f, y_f, z) in the window frame."""
    return images(begin, g), images(end, g), action(raw_action, g)


def action(a: torch.Tensor, g: np.ndarray) -> torch.Tensor:
    """Raw push actions (B, 5) in the window frame under the transforms (z unchanged)."""
    out = a.clone()
    out[:, 0:2] = points(a[:, 0:2], g)
    out[:, 2:4] = points(a[:, 2:4], g)
    return out
