"""The optional OpenGL depth backend (``--renderer gl``): MuJoCo's offscreen depth rendering.

The same interface as :class:`sim.render.DepthRenderer` (``render``, ``render_with_normals``,
``projector_visibility``, ``render_noisy``), two rasterised depth images per frame instead of
two ray casts:

- Depth: MuJoCo's offscreen renderer (``mjr_render`` + ``mjr_readPixels``, what
  ``mujoco.Renderer`` with ``enable_depth_rendering()`` does) with a reversed-Z float depth
  buffer, converted back to metres along the optical axis (planar depth, which is what the
  Kinect reports; no per-ray correction is needed). The frustum of the scene's OpenGL camera is
  set from the spec's ``fx, fy, cx, cy`` directly, so non-square pixels and an off-centre
  principal point are exact (this is what a model camera's ``focalpixel``/``sensorsize``/
  ``principalpixel`` attributes compile to). Near and far planes sit at
  :data:`NEAR_M` and ``2 max_range + 1`` metres; no multisampling (one depth per pixel centre,
  as one ray per pixel centre); the scene's cylinders are drawn with :data:`CYLINDER_SLICES`
  slices (their facets within 0.002 % of the radius of the true surface; seen at grazing
  incidence next to a silhouette that is still up to 0.7 mm of depth).
- Normals: from the depth image itself (a depth buffer holds no normals), by
  :func:`normals_from_depth`: on a plane the inverse depth is affine in the pixel coordinates,
  so its one-sided differences to a horizontal and a vertical neighbour (each on the side whose
  depth is closer, so a normal does not straddle a depth edge) give the plane's normal. On
  planes this agrees with the ray cast's exact normals to a few thousandths of a degree (median;
  99 % within 0.03 degrees, float32 arithmetic); it differs where a pixel's neighbours lie on
  another surface (creases such as the wall-floor line and box edges, about 0.3 % of the
  readings off by more than 1 degree) and on curved surfaces (a cylinder's rendered facets).
- Projector visibility: a shadow map. A second depth image is rendered from the projector
  (``spec.baseline_m`` along the camera's +x, same orientation, same focal lengths, widened on
  the left by the largest disparity ``fx b / min_range``). A reading at pixel ``(u, v)`` and
  depth ``z`` lies on the projector's row ``v`` at column ``u - fx b / z``; the projector's
  depth there (inverse depth interpolated between the two neighbouring columns, exact on a
  plane) is compared with ``z``: shorter by more than :data:`sim.render.PROJECTOR_TOLERANCE_M`
  plus 0.1 % means something nearer blocks the projector.

An OpenGL context is needed: ``MUJOCO_GL=egl`` (headless, also without a GPU through Mesa's
llvmpipe) or ``osmesa``. If ``MUJOCO_GL`` is not set, EGL is used. Without a context,
:class:`GLRenderer` raises :class:`GLUnavailableError` (the CLI prints one line and exits 2).
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import warnings

import mujoco
import numpy as np

from kinect_model.errors import FloorbenchError
from kinect_model.spec import KINECT_V1, KinectSpec
from scenes.model import Pose, Scene
from sim.render import PROJECTOR_TOLERANCE_M, DepthRenderer, _check_pose

__all__ = ["CYLINDER_SLICES", "NEAR_M", "GLRenderer", "GLUnavailableError", "gl_available",
           "normals_from_depth"]

#: Near clipping plane of both OpenGL cameras, metres (well inside any sensor's minimum range,
#: so nothing that could block the projector is clipped).
NEAR_M = 0.02

#: Slices of a rendered cylinder (MuJoCo's default 28 leaves 0.6 % of the radius between the
#: facets and the true surface; 512 leaves 0.002 %).
CYLINDER_SLICES = 512


class GLUnavailableError(FloorbenchError):
    """No OpenGL context could be made for ``--renderer gl``."""


def _gl_context_class():
    """The GL context class: the one ``MUJOCO_GL`` chose, EGL when it is not set."""
    choice = os.environ.get("MUJOCO_GL", "").strip().lower()
    if choice in ("disable", "disabled", "off", "false", "0"):
        raise GLUnavailableError(f"renderer 'gl' needs OpenGL, but MUJOCO_GL={choice!r} "
                                 "disables it")
    if choice == "":
        # mujoco read MUJOCO_GL when it was imported (and chose GLFW, which needs a display);
        # the headless EGL context can still be used directly
        from mujoco.egl import GLContext
        return GLContext
    cls = getattr(mujoco, "GLContext", None)
    if cls is None:
        raise GLUnavailableError(f"renderer 'gl': mujoco has no GL context for "
                                 f"MUJOCO_GL={choice!r}")
    return cls


def _make_context(width: int, height: int):
    try:
        with warnings.catch_warnings():
            # GLFW reports a missing display as a warning and returns no context
            warnings.simplefilter("error")
            context = _gl_context_class()(width, height)
            context.make_current()
    except GLUnavailableError:
        raise
    except Exception as exc:  # noqa: BLE001 (ImportError, RuntimeError, GLError, OSError ...)
        message = " ".join(str(exc).split()) or type(exc).__name__
        raise GLUnavailableError(
            f"renderer 'gl' needs an OpenGL context (MUJOCO_GL=egl or osmesa) and none could be "
            f"made: {message[:200]}; use --renderer raycast") from None
    return context


def gl_available() -> tuple[bool, str]:
    """Whether a GL context can be made in this process, and why not.

    Returns
    -------
    ok : bool
    reason : str
        Empty when ``ok``.
    """
    try:
        context = _make_context(16, 16)
    except GLUnavailableError as exc:
        return False, str(exc)
    with contextlib.suppress(Exception):        # freeing a probe context must not fail it
        context.free()
    return True, ""


class _DepthView:
    """One OpenGL camera (the sensor's or the projector's) rendering depth in metres."""

    def __init__(self, model, data, context, width: int, height: int, fx: float, fy: float,
                 cx: float, cy: float, far: float) -> None:
        self.width, self.height = int(width), int(height)
        self.near, self.far = NEAR_M, float(far)
        self._context = context
        self._scene = mujoco.MjvScene(model, maxgeom=max(100, 2 * model.ngeom + 10))
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        mujoco.mjv_defaultFreeCamera(model, camera)
        mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), None, camera,
                               mujoco.mjtCatBit.mjCAT_ALL.value, self._scene)
        # depth only: flat colours, no lighting or reflections (as mujoco.Renderer's depth mode)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
        self._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_FOG",
                     "mjRND_HAZE"):
            self._scene.flags[getattr(mujoco.mjtRndFlag, flag)] = False
        # the frustum through the pixel edges: column u spans [u - 0.5, u + 0.5] around u - cx
        left = (-0.5 - cx) / fx
        right = (self.width - 0.5 - cx) / fx
        top = (cy + 0.5) / fy
        bottom = -(self.height - 0.5 - cy) / fy
        for glcam in self._scene.camera:
            glcam.orthographic = 0
            glcam.frustum_near = self.near
            glcam.frustum_far = self.far
            glcam.frustum_center = self.near * (left + right) / 2.0
            glcam.frustum_width = self.near * (right - left) / 2.0
            glcam.frustum_bottom = self.near * bottom
            glcam.frustum_top = self.near * top
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._raw = np.empty((self.height, self.width), dtype=np.float32)
        # reversed-Z: window depth w in [0, 1] (0 = far) -> metres d / (w + c), as
        # mujoco.Renderer converts it (glFrustum's coefficients in float32)
        zfar, znear = np.float32(self.far), np.float32(self.near)
        c = -(zfar + znear) / (zfar - znear)
        d = -(np.float32(2) * zfar * znear) / (zfar - znear)
        self._c = float(np.float32(-0.5) * c - np.float32(0.5))
        self._d = float(np.float32(-0.5) * d)

    def render(self, mjr_context, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """Depth (H, W) float32, metres along the optical axis; ``far`` where nothing is hit."""
        raw, c, d = self.render_raw(mjr_context, position, rotation)
        depth = raw + np.float32(c)              # float32 keeps 1e-7 of the depth here
        np.divide(np.float32(d), depth, out=depth)
        return depth

    def render_raw(self, mjr_context, position: np.ndarray,
                   rotation: np.ndarray) -> tuple[np.ndarray, float, float]:
        """The reversed-Z buffer ``w`` (H, W) float32, top row first, and ``(c, d)`` with
        depth ``d / (w + c)`` metres (so inverse depth is affine in ``w``)."""
        forward, up = -rotation[:, 2], rotation[:, 1]
        for glcam in self._scene.camera:
            glcam.pos[:] = position
            glcam.forward[:] = forward
            glcam.up[:] = up
        self._context.make_current()
        mujoco.mjr_render(self._rect, self._scene, mjr_context)
        mujoco.mjr_readPixels(None, self._raw, self._rect, mjr_context)
        return self._raw[::-1], self._c, self._d             # OpenGL's rows run bottom-up


class GLRenderer(DepthRenderer):
    """Depth images by OpenGL rasterisation (see the module docstring); the ray cast's interface.

    Parameters
    ----------
    scene : Scene
    spec : KinectSpec

    Raises
    ------
    GLUnavailableError
        No OpenGL context can be made (no EGL/OSMesa, ``MUJOCO_GL`` off, ...).
    """

    def __init__(self, scene: Scene, spec: KinectSpec = KINECT_V1) -> None:
        super().__init__(scene, spec, workers=1)        # no threads: the casts are GL
        model = self.model
        fb = spec.fx * spec.baseline_m
        # the projector sees a reading at column u - fx b / z: widen its image on the left
        self._margin = math.ceil(fb / max(spec.min_range_m, NEAR_M)) + 2
        width_p = spec.width + self._margin
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width_p)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), spec.height)
        model.vis.quality.numslices = max(int(model.vis.quality.numslices), CYLINDER_SLICES)
        model.vis.quality.offsamples = 0          # no multisampling: one depth per pixel centre
        far = 2.0 * spec.max_range_m + 1.0
        model.vis.map.znear = NEAR_M / model.stat.extent
        model.vis.map.zfar = far / model.stat.extent
        self._context = _make_context(width_p, spec.height)
        try:
            self._mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100.value)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._mjr)
            self._mjr.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        except Exception as exc:  # noqa: BLE001 (whatever MuJoCo's GL setup raises)
            self._context.free()
            raise GLUnavailableError(f"renderer 'gl': MuJoCo could not set up OpenGL "
                                     f"rendering: {exc}") from None
        self._camera = _DepthView(model, self.data, self._context, spec.width, spec.height,
                                  spec.fx, spec.fy, spec.cx, spec.cy, far)
        self._projector = _DepthView(model, self.data, self._context, width_p, spec.height,
                                     spec.fx, spec.fy, spec.cx + self._margin, spec.cy, far)
        # a reading at (v, u) is on the projector's row v, column u + margin - fx b / z
        self._columns = np.arange(spec.width, dtype=np.float32)[None, :] + self._margin
        self._row_starts = (np.arange(spec.height, dtype=np.intp) * width_p)[:, None]

    def close(self) -> None:
        """Free the OpenGL resources (also done when the renderer is garbage-collected)."""
        mjr, context = getattr(self, "_mjr", None), getattr(self, "_context", None)
        self._mjr = self._context = None
        if context is None:
            return
        try:
            context.make_current()
            if mjr is not None:
                mjr.free()
        finally:
            context.free()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):    # at interpreter exit GL may be gone already
            self.close()

    def _check_open(self) -> None:
        if self._mjr is None:
            raise RuntimeError("the GLRenderer was closed")

    def _cast(self, pose: Pose, *, with_normals: bool):
        _check_pose(pose)
        self._check_open()
        spec = self.spec
        depth = self._camera.render(self._mjr, pose.position, pose.camera_to_world())
        depth[(depth < spec.min_range_m) | (depth > spec.max_range_m)] = 0.0
        if not with_normals:
            return depth, None
        return depth, normals_from_depth(depth, spec)

    def projector_visibility(self, pose: Pose, depth: np.ndarray,
                             tolerance_m: float = PROJECTOR_TOLERANCE_M) -> np.ndarray:
        """Which readings of ``depth`` the IR projector lights (a shadow map); see
        :meth:`sim.render.DepthRenderer.projector_visibility` and the module docstring."""
        _check_pose(pose)
        self._check_open()
        depth = np.asarray(depth)
        spec = self.spec
        shape = (spec.height, spec.width)
        if depth.shape != shape:
            raise ValueError(f"depth must have shape {shape}, got {depth.shape}")
        valid = depth > 0
        if not valid.any():
            return valid
        rotation = pose.camera_to_world()
        projector = pose.position + rotation[:, 0] * spec.baseline_m
        # inverse depth is affine in the reversed-Z buffer, so the buffer is interpolated
        raw, c, d = self._projector.render_raw(self._mjr, projector, rotation)
        width_p = raw.shape[1]
        # float32 throughout: a 1e-4 pixel column and 1e-7 of the inverse depth, far below the
        # tolerance
        f32 = np.float32
        z = np.where(valid, depth, f32(1.0)).astype(np.float32, copy=False)
        column = np.divide(f32(spec.fx * spec.baseline_m), z)
        np.subtract(self._columns, column, out=column)
        inside = (column >= 0) & (column <= width_p - 1)
        i0 = np.floor(column)
        np.clip(i0, 0, width_p - 2, out=i0)
        column -= i0                                        # the weight t of column i0 + 1
        flat = i0.astype(np.intp)
        flat += self._row_starts
        raw = raw.ravel()
        r0 = raw.take(flat)
        flat += 1
        r1 = raw.take(flat)
        r1 -= r0
        r1 *= column
        r1 += r0
        r1 += f32(c)                                        # d / the projector's depth there
        # blocked: projector depth d / r1 < z (1 - 1e-3) - tolerance
        z *= f32(1.0 - 1e-3)
        z -= f32(tolerance_m)
        z *= r1
        blocked = z > f32(d)
        blocked &= inside
        return valid & ~blocked


def normals_from_depth(depth: np.ndarray, spec: KinectSpec) -> np.ndarray:
    """Surface normals of a depth image from the inverse depth of neighbouring pixels.

    On a plane ``n . p = c`` the inverse depth ``w = 1/z`` is affine in the pixel coordinates,
    ``c w = n . r(u, v)`` with ``r`` the pixel's depth-1 ray, so one-sided differences of ``w``
    give the plane's normal exactly: ``n ~ (fx w_u, -fy w_v, fx w_u r_x - fy w_v r_y - w)``.
    Along each image axis the difference is taken to the neighbour (left or right, up or down)
    whose depth is closer to the pixel's, among the neighbours with a reading, so a normal does
    not straddle a depth edge; with no such neighbour the gradient along that axis is taken as 0.

    Parameters
    ----------
    depth : (H, W) float, metres, 0 = no reading
        ``(H, W) = (spec.height, spec.width)``.
    spec : KinectSpec

    Returns
    -------
    normals : (H, W, 3) float64, unit vectors in the camera frame
        Pointing towards the sensor; zero where ``depth == 0``.
    """
    depth = np.asarray(depth, dtype=np.float32)
    if depth.shape != (spec.height, spec.width):
        raise ValueError(f"depth must have shape ({spec.height}, {spec.width}), got "
                         f"{depth.shape}")
    # float32 inside (the depth buffer's precision; a few thousandths of a degree on a plane)
    valid = depth > 0
    inverse = np.divide(np.float32(1.0), depth, out=np.zeros_like(depth), where=valid)
    rx, ry = _ray_planes(spec)
    nx = _one_sided_gradient(depth, inverse, valid, axis=1)
    nx *= np.float32(spec.fx)
    ny = _one_sided_gradient(depth, inverse, valid, axis=0)
    ny *= np.float32(-spec.fy)
    nz = nx * rx
    nz += ny * ry
    nz -= inverse
    scale = nx * nx
    scale += ny * ny
    scale += nz * nz
    np.sqrt(scale, out=scale)
    # -n / |n|: n . p = z (n . r) = 1 > 0 points away from the sensor
    np.divide(np.float32(-1.0), scale, out=scale, where=valid)
    scale[~valid] = 0.0
    normals = np.empty(depth.shape + (3,), dtype=np.float64)
    np.multiply(nx, scale, out=normals[..., 0])
    np.multiply(ny, scale, out=normals[..., 1])
    np.multiply(nz, scale, out=normals[..., 2])
    return normals


@functools.lru_cache(maxsize=4)
def _ray_planes(spec: KinectSpec) -> tuple[np.ndarray, np.ndarray]:
    rays = spec.pixel_rays()
    return (np.ascontiguousarray(rays[..., 0], dtype=np.float32),
            np.ascontiguousarray(rays[..., 1], dtype=np.float32))


def _one_sided_gradient(depth: np.ndarray, inverse: np.ndarray, valid: np.ndarray,
                        axis: int) -> np.ndarray:
    """Difference of ``inverse`` per pixel step along ``axis`` (towards the higher index), to
    the neighbour with a reading whose depth is closer; 0 without such a neighbour."""
    head = (slice(None, -1), slice(None)) if axis == 0 else (slice(None), slice(None, -1))
    tail = (slice(1, None), slice(None)) if axis == 0 else (slice(None), slice(1, None))
    pair = valid[head] & valid[tail]
    step = inverse[tail] - inverse[head]                  # from pixel i to i + 1
    step *= pair                                          # 0 across a missing reading
    jump = np.abs(depth[tail] - depth[head])
    jump[~pair] = np.inf
    gradient = np.empty_like(inverse)
    # first and last pixel: their only neighbour
    first = (slice(0, 1), slice(None)) if axis == 0 else (slice(None), slice(0, 1))
    last = (slice(-1, None), slice(None)) if axis == 0 else (slice(None), slice(-1, None))
    gradient[first] = step[first]
    gradient[last] = step[last]
    # inside: forward (step i) or backward (step i - 1), whichever jump is smaller; with both
    # missing the forward step is 0
    inner = (slice(1, -1), slice(None)) if axis == 0 else (slice(None), slice(1, -1))
    fwd = (slice(1, None), slice(None)) if axis == 0 else (slice(None), slice(1, None))
    bwd = (slice(None, -1), slice(None)) if axis == 0 else (slice(None), slice(None, -1))
    np.copyto(gradient[inner], np.where(jump[fwd] <= jump[bwd], step[fwd], step[bwd]))
    return gradient
