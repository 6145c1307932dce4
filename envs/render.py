"""Offscreen rendering with one GL context and one MjrContext per process, shared by every
workcell (and one MjvScene, filled anew for each draw).

    >>> r = OffscreenRenderer(model, 256, 256, "overhead")
    >>> rgb = r.rgb(data); depth = r.depth(data)
    >>> rgb, depth = r.rgb_depth(data)              # one draw for both

mujoco.Renderer makes a GL context per instance (~150 ms on Mesa llvmpipe); a worker that
meets dozens of objects would spend more time there than simulating. An MjrContext per model
costs 3 to 11 ms more and holds a 640 x 640 offscreen buffer, so a worker that meets hundreds
of objects spent a fifth of its time making them (docs/benchmarks.md, "Peak memory"). The
workcells differ only in their object's meshes, so one MjrContext serves them all: a renderer
whose model is not the one the context last drew uploads the meshes it draws first (tens of
microseconds). A model the shared context cannot serve (materials, textures, height fields,
skins or flexes) gets an MjrContext of its own, and one with other visual settings makes the
shared one again.
"""

from __future__ import annotations

import mujoco
import numpy as np

_GL: mujoco.GLContext | None = None
_MAX_SIZE = 640  # px, the offscreen buffer of scene.xml (visual/global offwidth)
_MAX_GEOMS = 500  # a scene's room for geoms: the workcell draws about 25


def _gl() -> mujoco.GLContext:
    global _GL
    if _GL is None:
        _GL = mujoco.GLContext(_MAX_SIZE, _MAX_SIZE)
        _GL.make_current()
    return _GL


def _settings(model: mujoco.MjModel) -> tuple:
    """What mjr_makeContext takes from its model besides meshes, materials, textures, height
    fields, skins and flexes: two models that agree here and have none of the last five draw
    alike through one context once their meshes are uploaded."""
    g, q, m = model.vis.global_, model.vis.quality, model.vis.map
    planes = model.geom_size[model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE]  # each plane's grid is a list
    return (g.offwidth, g.offheight, g.linewidth, q.offsamples, q.shadowsize, q.numslices, q.numstacks,
            q.numquads, m.fogstart, m.fogend, m.shadowclip, m.shadowscale, m.zfar, *model.vis.rgba.fog,
            model.stat.extent, planes.tobytes())


def _shareable(model: mujoco.MjModel) -> bool:
    return not (model.nmat or model.ntex or model.nhfield or model.nskin or model.nflex)


class _SharedContext:
    """The process's MjrContext and MjvScene for shareable models: made from the first model it
    serves (again when a model has more meshes than it was made with, or other settings),
    holding the meshes a renderer draws of the model it drew last. The scene is filled anew
    for every draw."""

    def __init__(self):
        self.con: mujoco.MjrContext | None = None
        self.scene: mujoco.MjvScene | None = None
        self.settings, self.meshes = None, 0
        self.model, self.uploaded = None, frozenset()  # whose meshes the display lists hold

    def serve(self, model: mujoco.MjModel, settings: tuple, drawn: frozenset) -> mujoco.MjrContext:
        if self.model is model and drawn <= self.uploaded:
            return self.con
        if self.con is None or model.nmesh > self.meshes or settings != self.settings:
            if self.con is not None:
                self.con.free()
            self.con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
            if self.scene is None:  # filled anew by every draw, so it outlives the contexts
                self.scene = mujoco.MjvScene(model, maxgeom=_MAX_GEOMS)
            self.settings, self.meshes, self.uploaded = settings, model.nmesh, frozenset(range(model.nmesh))
        else:  # the other display lists keep older meshes, which none of the geoms drawn uses
            for mesh in drawn:
                mujoco.mjr_uploadMesh(model, self.con, mesh)
            self.uploaded = drawn
        self.model = model
        return self.con


_SHARED = _SharedContext()


class OffscreenRenderer:
    """Renders one model's named camera to RGB (uint8) and metric depth (m)."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int, camera: str):
        if max(width, height) > min(model.vis.global_.offwidth, model.vis.global_.offheight):
            raise ValueError(f"image {width}x{height} exceeds the model's offscreen buffer")
        _gl()
        self.model = model
        self.width, self.height = width, height
        # An MjrContext and MjvScene of its own only when the shared ones cannot draw its model.
        shared = _shareable(model)
        self._own = None if shared else mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
        self._scene = None if shared else mujoco.MjvScene(model, maxgeom=_MAX_GEOMS)
        self._settings = _settings(model) if shared else None  # taken once: none of them changes while it draws
        meshes = model.geom_type == mujoco.mjtGeom.mjGEOM_MESH
        self._mesh_geoms = (model.geom_dataid[meshes], np.clip(model.geom_group[meshes], 0, mujoco.mjNGROUP - 1))
        self.option = mujoco.MjvOption()
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.cam.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        self.rect = mujoco.MjrRect(0, 0, width, height)
        extent = model.stat.extent
        self.near, self.far = model.vis.map.znear * extent, model.vis.map.zfar * extent

    def _context(self) -> mujoco.MjrContext:
        if self._own is not None:
            return self._own
        # The meshes of the geoms in the groups it shows (the workcell's object: its visual mesh;
        # its convex parts are a hidden group): the ones the shared context must hold.
        ids, groups = self._mesh_geoms
        drawn = frozenset(ids[np.asarray(self.option.geomgroup, bool)[groups]].tolist())
        return _SHARED.serve(self.model, self._settings, drawn)

    def _draw(self, data: mujoco.MjData) -> mujoco.MjrContext:
        con = self._context()
        scene = self._scene if self._scene is not None else _SHARED.scene
        # Bind this context's framebuffer: another renderer may have bound its own since.
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
        mujoco.mjv_updateScene(self.model, data, self.option, None, self.cam, mujoco.mjtCatBit.mjCAT_ALL, scene)
        mujoco.mjr_render(self.rect, scene, con)
        return con

    def rgb(self, data: mujoco.MjData) -> np.ndarray:
        """(H, W, 3) uint8, row 0 at the top."""
        con = self._draw(data)
        out = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(out, None, self.rect, con)
        return np.flipud(out).copy()

    def depth(self, data: mujoco.MjData) -> np.ndarray:
        """(H, W) float32 distance along the optical axis, m, row 0 at the top."""
        con = self._draw(data)
        buf = np.empty((self.height, self.width), dtype=np.float32)
        mujoco.mjr_readPixels(None, buf, self.rect, con)
        return self._metric(buf)

    def rgb_depth(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Both of the above from a single draw."""
        con = self._draw(data)
        out = np.empty((self.height, self.width, 3), dtype=np.uint8)
        buf = np.empty((self.height, self.width), dtype=np.float32)
        mujoco.mjr_readPixels(out, buf, self.rect, con)
        return np.flipud(out).copy(), self._metric(buf)

    def _metric(self, buf: np.ndarray) -> np.ndarray:
        # The depth buffer holds non-linear [0, 1] values; this inverts OpenGL's projection.
        z = self.near / (1.0 - buf * (1.0 - self.near / self.far))
        return np.flipud(z).copy()

    def close(self) -> None:
        if self._own is not None:
            self._own.free()
            self._own = None
