"""Offscreen rendering with one GL context per process shared by every workcell.

    >>> r = OffscreenRenderer(model, 256, 256, "overhead")
    >>> rgb = r.rgb(data); depth = r.depth(data)
    >>> rgb, depth = r.rgb_depth(data)              # one draw for both

mujoco.Renderer makes a GL context per instance (~150 ms on Mesa llvmpipe); a worker that
meets dozens of objects would spend more time there than simulating. A context per
process and an MjrContext per model (~10 ms) keep the per-object cost small.
"""

from __future__ import annotations

import mujoco
import numpy as np

_GL: mujoco.GLContext | None = None
_MAX_SIZE = 640  # px, the offscreen buffer of scene.xml (visual/global offwidth)


def _gl() -> mujoco.GLContext:
    global _GL
    if _GL is None:
        _GL = mujoco.GLContext(_MAX_SIZE, _MAX_SIZE)
        _GL.make_current()
    return _GL


class OffscreenRenderer:
    """Renders one model's named camera to RGB (uint8) and metric depth (m)."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int, camera: str):
        if max(width, height) > min(model.vis.global_.offwidth, model.vis.global_.offheight):
            raise ValueError(f"image {width}x{height} exceeds the model's offscreen buffer")
        _gl()
        self.model = model
        self.width, self.height = width, height
        self.con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.con)
        self.scene = mujoco.MjvScene(model, maxgeom=500)
        self.option = mujoco.MjvOption()
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.cam.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        self.rect = mujoco.MjrRect(0, 0, width, height)
        extent = model.stat.extent
        self.near, self.far = model.vis.map.znear * extent, model.vis.map.zfar * extent

    def _draw(self, data: mujoco.MjData) -> None:
        # Bind this context's own framebuffer: another renderer may have bound its own since.
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.con)
        mujoco.mjv_updateScene(self.model, data, self.option, None, self.cam, mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        mujoco.mjr_render(self.rect, self.scene, self.con)

    def rgb(self, data: mujoco.MjData) -> np.ndarray:
        """(H, W, 3) uint8, row 0 at the top."""
        self._draw(data)
        out = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(out, None, self.rect, self.con)
        return np.flipud(out).copy()

    def depth(self, data: mujoco.MjData) -> np.ndarray:
        """(H, W) float32 distance along the optical axis, m, row 0 at the top."""
        self._draw(data)
        buf = np.empty((self.height, self.width), dtype=np.float32)
        mujoco.mjr_readPixels(None, buf, self.rect, self.con)
        return self._metric(buf)

    def rgb_depth(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Both of the above from a single draw."""
        self._draw(data)
        out = np.empty((self.height, self.width, 3), dtype=np.uint8)
        buf = np.empty((self.height, self.width), dtype=np.float32)
        mujoco.mjr_readPixels(out, buf, self.rect, self.con)
        return np.flipud(out).copy(), self._metric(buf)

    def _metric(self, buf: np.ndarray) -> np.ndarray:
        # The depth buffer holds non-linear [0, 1] values; this inverts OpenGL's projection.
        z = self.near / (1.0 - buf * (1.0 - self.near / self.far))
        return np.flipud(z).copy()

    def close(self) -> None:
        self.con.free()
