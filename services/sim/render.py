"""Offscreen panorama rendering with MuJoCo's low-level renderer.

Why low level: one mjr_render per view reading RGB and depth together is far cheaper than the
high-level Renderer, which renders each output separately. The scene is built once per panorama
(mjv_updateScene) and only the camera changes between views (mjv_updateCamera). RGB is rendered at the
depth resolution and resampled, so one pass serves both sensors (same frustum, HFOV 90).
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass

import cv2
import mujoco
import numpy as np

from tsnav.services.sim.config import SensorConfig
from tsnav.services.sim.mjcf import RGB_GROUPS, SEGMENTATION_GROUPS


@dataclass
class RawPanorama:
    rgb: np.ndarray  # (views, rgb_size, rgb_size, 3) uint8
    depth: np.ndarray  # (views, depth_size, depth_size) float32 metres, 0 .. depth_max
    geom_ids: np.ndarray | None  # (views, seg, seg) int32 model geom id per pixel, -1 for nothing


def rasteriser_threads(setting: int) -> int | None:
    """LP_NUM_THREADS for `sensors.rasteriser_threads`: None leaves Mesa's default (one per CPU).

    One thread more than the CPUs renders a panorama in x 0.90-0.93 of the time on two cores (paired
    runs, docs/BENCHMARKS.md), presumably as the extra thread fills a core while the calling thread
    sets up the next view. With several renderers at once (sim workers) the cores are busy anyway,
    and it made no difference there."""
    if setting == 0:
        return None
    if setting > 0:
        return setting
    # the CPUs this process may run on (a container's or taskset's share), where the OS says so
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return cpus + 1


def _gl_context(size: int, threads: int):
    """An offscreen GL context of the platform MUJOCO_GL names (EGL by default), Mesa's CPU rasteriser
    given `rasteriser_threads(threads)` unless LP_NUM_THREADS says otherwise.

    Chosen here rather than through mujoco.GLContext, which fixes its platform when mujoco is first
    imported: a program that imported mujoco before tsnav would otherwise get GLFW and need a display.
    """
    platform = os.environ.get("MUJOCO_GL", "egl").lower()
    if platform not in ("egl", "osmesa", "glfw"):
        raise RuntimeError(f"MUJOCO_GL={platform!r} is not one of egl, osmesa, glfw")
    lp = rasteriser_threads(threads)
    if lp is not None:  # Mesa reads it when it opens its first screen; a GPU's driver ignores it
        os.environ.setdefault("LP_NUM_THREADS", str(lp))
    if platform != "glfw":
        os.environ.setdefault("PYOPENGL_PLATFORM", platform)
    try:
        return importlib.import_module(f"mujoco.{platform}").GLContext(size, size)
    except Exception as exc:  # the GL libraries are missing or cannot open a display
        raise RuntimeError(f"cannot open an offscreen {platform} GL context for rendering: {exc}") from exc


def _groups_option(groups: tuple[int, ...]) -> mujoco.MjvOption:
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 0
    for g in groups:
        opt.geomgroup[g] = 1
    return opt


class PanoramaRenderer:
    """Renders the agent's fixed view cameras. Owns one GL context; use from one thread."""

    def __init__(self, model: mujoco.MjModel, sensors: SensorConfig):
        """Opens a GL context big enough for every sensor and sets up the scene, one fixed camera per view
        (view_0, ...) and the read buffers; a ValueError if the model lacks a view's camera."""
        self.model = model
        self.sensors = sensors
        size = max(sensors.depth_size, sensors.segmentation_size, sensors.rgb_size)
        self._gl = _gl_context(size, sensors.rasteriser_threads)
        self._gl.make_current()
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._scene = mujoco.MjvScene(model, maxgeom=max(1000, model.ngeom + 100))
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(sensors.shadows)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._opt = _groups_option(RGB_GROUPS)
        self._seg_opt = _groups_option(SEGMENTATION_GROUPS)
        self._pert = mujoco.MjvPerturb()
        self._cams = []
        for i in range(sensors.views):
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, f"view_{i}")
            if cam.fixedcamid < 0:
                raise ValueError(
                    f"the model has no camera view_{i}; was it compiled for {sensors.views} views?"
                )
            self._cams.append(cam)
        d = sensors.depth_size
        self._rect = mujoco.MjrRect(0, 0, d, d)
        self._rgb_buf = np.empty((d, d, 3), np.uint8)
        self._depth_buf = np.empty((d, d), np.float32)
        s = sensors.segmentation_size
        self._seg_rect = mujoco.MjrRect(0, 0, s, s)
        self._seg_buf = np.empty((s, s, 3), np.uint8)
        extent = model.stat.extent
        self.drawn_geoms = 0  # geoms in the last RGB pass, for benchmarks
        self._near = model.vis.map.znear * extent
        self._far = model.vis.map.zfar * extent

    def gl_strings(self) -> dict[str, str]:
        """Which OpenGL renders, as its context names it: vendor, renderer and version (a benchmark
        says so; "llvmpipe" is Mesa's rasteriser on the CPU)."""
        from OpenGL import GL  # PyOpenGL comes with mujoco

        self._gl.make_current()
        return {
            "rasteriser_threads": os.environ.get("LP_NUM_THREADS", "one per CPU (Mesa's default)"),
            "vendor": GL.glGetString(GL.GL_VENDOR).decode(),
            "renderer": GL.glGetString(GL.GL_RENDERER).decode(),
            "version": GL.glGetString(GL.GL_VERSION).decode(),
        }

    def close(self) -> None:
        """Frees the MuJoCo and GL contexts; calling it again does nothing."""
        if self._gl is not None:
            self._ctx.free()
            self._gl.free()
            self._gl = None

    def __del__(self) -> None:  # a renderer left for the collector still releases its context
        try:  # noqa: SIM105 - not contextlib: at interpreter exit this module's globals may be None
            self.close()
        except Exception:
            pass

    def _linear_depth(self, zbuf: np.ndarray) -> np.ndarray:
        """OpenGL depth buffer (0..1, non-linear) to metres along the optical axis, in place."""
        near, far = self._near, self._far
        np.multiply(zbuf, -(1.0 - near / far), out=zbuf)
        zbuf += 1.0
        np.divide(near, zbuf, out=zbuf)
        # the far plane (30 m) lies beyond depth_max, so clipping also covers "nothing hit"
        return np.minimum(zbuf, self.sensors.depth_max, out=zbuf)

    def render(
        self, data: mujoco.MjData, segmentation: bool | None = None, rgb: np.ndarray | None = None
    ) -> RawPanorama:
        """All views from the current agent pose (data must have kinematics and cameras computed);
        the RGB is written into `rgb` when given (the frame it will travel in)."""
        s = self.sensors
        segmentation = s.segmentation if segmentation is None else segmentation
        self._gl.make_current()
        scn, ctx = self._scene, self._ctx
        n, d = s.views, s.depth_size
        shape = (n, s.rgb_size, s.rgb_size, 3)
        if rgb is None:
            rgb = np.empty(shape, np.uint8)
        elif rgb.shape != shape or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be uint8 {shape}, not {rgb.dtype} {rgb.shape}")
        depth = np.empty((n, d, d), np.float32)
        mujoco.mjv_updateScene(
            self.model, data, self._opt, self._pert, self._cams[0], mujoco.mjtCatBit.mjCAT_ALL, scn
        )
        self.drawn_geoms = scn.ngeom
        for i, cam in enumerate(self._cams):
            if i:
                mujoco.mjv_updateCamera(self.model, data, cam, scn)
            mujoco.mjr_render(self._rect, scn, ctx)
            mujoco.mjr_readPixels(self._rgb_buf, self._depth_buf, self._rect, ctx)
            # OpenGL rows run bottom-up
            img = self._rgb_buf[::-1]
            rgb[i] = (
                img
                if s.rgb_size == d
                else cv2.resize(img, (s.rgb_size, s.rgb_size), interpolation=cv2.INTER_LINEAR)
            )
            depth[i] = self._depth_buf[::-1]
        depth = self._linear_depth(depth)
        geom_ids = self._segment(data) if segmentation else None
        return RawPanorama(rgb=rgb, depth=depth, geom_ids=geom_ids)

    def _segment(self, data: mujoco.MjData) -> np.ndarray:
        """Model geom id per pixel of every view (-1 for nothing), from one ID-colour pass over the
        segmentation groups."""
        s, scn = self.sensors, self._scene
        flags = scn.flags
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 1
        flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
        mujoco.mjv_updateScene(
            self.model, data, self._seg_opt, self._pert, self._cams[0], mujoco.mjtCatBit.mjCAT_ALL, scn
        )
        try:
            # scene geom index -> model geom id (only geoms are drawn in our scenes)
            lut = np.full(scn.ngeom + 1, -1, np.int32)
            for k in range(scn.ngeom):
                g = scn.geoms[k]
                if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and 0 <= g.segid < scn.ngeom:
                    lut[g.segid + 1] = g.objid
            out = np.empty((s.views, s.segmentation_size, s.segmentation_size), np.int32)
            ctx = self._ctx
            for i, cam in enumerate(self._cams):
                if i:
                    mujoco.mjv_updateCamera(self.model, data, cam, scn)
                mujoco.mjr_render(self._seg_rect, scn, ctx)
                mujoco.mjr_readPixels(self._seg_buf, None, self._seg_rect, ctx)
                buf = self._seg_buf[::-1].astype(np.int32)
                ids = buf[..., 0] + (buf[..., 1] << 8) + (buf[..., 2] << 16)
                ids[ids > scn.ngeom] = 0
                out[i] = lut[ids]
            return out
        finally:
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 0
            flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 0
