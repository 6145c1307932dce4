"""The workcell's overhead camera: intrinsics, extrinsics, table <-> pixel mappings.

    >>> cam = Camera.from_model(model, data, "overhead", width=256, height=256)
    >>> u, v = cam.table_to_pixel(np.array([[0.1, -0.05]]))[0]
    >>> cam.pixel_to_table(np.array([[u, v]]))        # back to (0.1, -0.05)

Pixels are (u, v) = (column, row) in continuous image coordinates: pixel (i, j) covers
u in [i, i+1), v in [j, j+1), row 0 at the top of the image as returned by the renderer.
"""

from __future__ import annotations

import dataclasses

import cv2
import mujoco
import numpy as np


@dataclasses.dataclass(frozen=True)
class Camera:
    """A pinhole camera.

    Attributes:
        K: (3, 3) intrinsics in pixels.
        R: (3, 3) camera-to-world rotation; columns are the camera's x (image right),
            y (image up) and z (backwards, away from the scene) axes, as in MuJoCo.
        t: (3,) camera position in the table frame, m.
        width, height: image size, px.
    """

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    width: int
    height: int

    @classmethod
    def from_model(cls, model: mujoco.MjModel, data: mujoco.MjData, name: str, width: int, height: int) -> Camera:
        cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
        if cam_id < 0:
            raise ValueError(f"no camera named {name!r} in the model")
        fovy = np.deg2rad(model.cam_fovy[cam_id])
        f = 0.5 * height / np.tan(fovy / 2)
        K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])
        return cls(K=K, R=data.cam_xmat[cam_id].reshape(3, 3).copy(), t=data.cam_xpos[cam_id].copy(),
                   width=width, height=height)

    @property
    def metres_per_pixel(self) -> float:
        """Pixel size on the table plane (z = 0), m/px, at the image centre."""
        return float(-self.world_to_camera(np.zeros((1, 3)))[0, 2] / self.K[0, 0])

    def world_to_camera(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) table-frame points, m -> (N, 3) camera-frame points, m."""
        return (np.asarray(points, dtype=float) - self.t) @ self.R

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) table-frame points, m -> (N, 2) pixels (u, v)."""
        pc = self.world_to_camera(points)
        depth = -pc[:, 2]
        u = self.K[0, 2] + self.K[0, 0] * pc[:, 0] / depth
        v = self.K[1, 2] - self.K[1, 1] * pc[:, 1] / depth
        return np.stack([u, v], axis=1)

    def table_to_pixel(self, xy: np.ndarray, z: float = 0.0) -> np.ndarray:
        """(N, 2) points on the plane at height z (m) in the table frame -> (N, 2) pixels."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        return self.project(np.c_[xy, np.full(len(xy), z)])

    def pixel_to_table(self, uv: np.ndarray, z: float = 0.0) -> np.ndarray:
        """(N, 2) pixels -> (N, 2) table-frame points (m) where their rays meet the plane at z."""
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        rays_cam = np.stack(
            [(uv[:, 0] - self.K[0, 2]) / self.K[0, 0], -(uv[:, 1] - self.K[1, 2]) / self.K[1, 1],
             -np.ones(len(uv))], axis=1)
        rays = rays_cam @ self.R.T
        s = (z - self.t[2]) / rays[:, 2]
        return (self.t + s[:, None] * rays)[:, :2]

    def crop(self, image: np.ndarray, center_xy: np.ndarray, size: float, out: int = 64) -> np.ndarray:
        """A square window of ``size`` m on the table centred on ``center_xy`` (m), resized to
        (out, out). Axes stay those of the image (right = +x, up = +y). Outside the frame
        the border pixels are repeated."""
        u, v = self.table_to_pixel(np.asarray(center_xy, dtype=float)[None])[0]
        half = 0.5 * size / self.metres_per_pixel  # px
        scale = out / (2 * half)
        # Map the window [u-half, u+half] x [v-half, v+half] onto [0, out) x [0, out).
        M = np.array([[scale, 0, -(u - half) * scale], [0, scale, -(v - half) * scale]])
        interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
        return cv2.warpAffine(image, M, (out, out), flags=interp, borderMode=cv2.BORDER_REPLICATE)

    def to_dict(self) -> dict:
        return {"K": self.K.tolist(), "R": self.R.tolist(), "t": self.t.tolist(),
                "width": self.width, "height": self.height}
