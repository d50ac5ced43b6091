"""A simulated Kinect: depth images of a scene by ray casting with ``mujoco.mj_multiRay``.

No OpenGL is needed (the optional OpenGL backend, the same interface, is
:mod:`sim.render_gl`; :func:`make_renderer` picks one by name). One ray goes through every pixel centre (``KinectSpec.pixel_rays``); the
distance to the first surface is turned into depth along the optical axis, and readings outside
the sensor's range become 0, as the Kinect reports them.

Scenes are cast by :class:`sim.envs.raycast.FaceCaster` instead where they can be: boxes,
planes and cylinders by exact faces, the rays near a mesh (a polygon obstacle, an outline
opening's floor slab) by ``mj_multiRay``; the same float32 depth, normals and hit geoms bit for
bit, at a ninth to a quarter of the CPU (issue 18).

For the structured-light effects of :mod:`kinect_model.noise` the renderer also gives the
surface normals (``render_with_normals``) and, by a second ray cast from the IR projector
``spec.baseline_m`` to the camera's right, which surface points the projector lights
(``projector_visibility``). :meth:`DepthRenderer.render_noisy` feeds a noise model what it
needs.
"""

from __future__ import annotations

import copy
import math
import os
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np

from kinect_model.spec import KINECT_V1, KinectSpec
from scenes.model import Pose, Scene
from sim.mjcf import scene_to_mjcf

__all__ = ["DepthRenderer", "HandheldPose", "PROJECTOR_TOLERANCE_M", "RENDERERS", "RayCaster",
           "make_renderer"]

#: The depth backends by name: ``raycast`` (the default, no OpenGL) and ``gl``
#: (:class:`sim.render_gl.GLRenderer`, needs an EGL or OSMesa context).
RENDERERS = ("raycast", "gl")

#: A projector ray that stops this much (plus 0.1 % of its length) short of the surface point it
#: was cast at has hit something else first: the point is in the projector's shadow.
PROJECTOR_TOLERANCE_M = 1e-3

#: The projector's clear test (``RayCaster._clear_of_geoms``): a bounding-box face separates the
#: projector from a point when the projector is more than ``_CLEAR_MARGIN_M`` outside its plane
#: and the point at most ``_ON_FACE_M`` inside; their ratio (5e-4) must stay below the 1e-3 of
#: the length that a blocking hit needs.
_CLEAR_MARGIN_M = 0.02
_ON_FACE_M = 1e-5
#: More bounding-box faces than this and the test costs more than the rays it saves: all cast.
_MAX_CLEAR_FACES = 96
#: Image rows per band of the clear test (its temporaries stay in the CPU cache).
_CLEAR_BAND_ROWS = 32
#: The shadow windows (``RayCaster._shadow_window``) use a box's part at least this far in front
#: of the camera (metres of depth).
_NEAR_M = 1e-3
#: A bounding box's corners (bit 0: +x, bit 1: +y, bit 2: +z) and its 12 edges.
_BOX_SIGNS = np.array([[1.0 if k & bit else -1.0 for bit in (1, 2, 4)] for k in range(8)])
_BOX_EDGES = np.array([(a, a | bit) for bit in (1, 2, 4) for a in range(8) if not a & bit])


class DepthRenderer:
    """Render ideal depth images of one scene.

    The MuJoCo model is compiled once here; each render only casts rays.

    Parameters
    ----------
    scene : Scene
    spec : KinectSpec
        Resolution, field of view and depth range of the simulated sensor.
    workers : int, optional
        Threads the ``mj_multiRay`` casts are split over (the same result bit for bit); by
        default 2 on a machine with two cores or more, else 1. The exact faces
        (:class:`sim.envs.raycast.FaceCaster`, where the scene allows) run in the calling
        thread.

    Attributes
    ----------
    model : mujoco.MjModel
        The compiled scene (geoms named as in :func:`sim.mjcf.scene_to_mjcf`).
    data : mujoco.MjData
    """

    def __init__(self, scene: Scene, spec: KinectSpec = KINECT_V1, *,
                 workers: int | None = None) -> None:
        if not isinstance(spec, KinectSpec):
            raise TypeError(f"spec must be a KinectSpec, got {type(spec).__name__}")
        self.scene = scene
        self.spec = spec
        self.model = mujoco.MjModel.from_xml_string(scene_to_mjcf(scene))
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)  # places the static geoms

        # the scene's geoms never move: cast from two threads where there are two cores
        workers = min(2, os.cpu_count() or 1) if workers is None else int(workers)
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers!r}")
        self._caster = RayCaster(self.model, self.data, spec, static_copies=workers - 1)
        # boxes, planes and cylinders by exact faces (meshes by mj_multiRay): the same
        # readings, cheaper
        from sim.envs.raycast import face_caster_for

        self._faces = face_caster_for(self.model, self.data, spec, ray_caster=self._caster)

    def render(self, pose: Pose) -> np.ndarray:
        """Depth image seen from ``pose``.

        Parameters
        ----------
        pose : Pose
            Sensor position and heading in the world; ``|tilt_deg| <= 27`` (the motor's range).

        Returns
        -------
        depth : (H, W) float32, metres along the optical axis, 0 = no reading
            No surface hit, or a reading outside ``[spec.min_range_m, spec.max_range_m]``.
        """
        return self._cast(pose, with_normals=False)[0]

    def render_with_normals(self, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """Depth image and the surface normal at every reading.

        Returns
        -------
        depth : (H, W) float32, metres, 0 = no reading
        normals : (H, W, 3) float64, unit vectors in the camera frame
            Outward normal of the surface hit (pointing back at the sensor for the walls, floor
            and boxes it sees); zero where ``depth == 0``.
        """
        return self._cast(pose, with_normals=True)

    def projector_visibility(self, pose: Pose, depth: np.ndarray) -> np.ndarray:
        """Which readings of ``depth`` the IR projector lights (a second ray cast).

        The projector sits ``spec.baseline_m`` along the camera's +x. A ray is cast from it to
        the surface point of every reading; the point is lit when the ray reaches it (within
        :data:`PROJECTOR_TOLERANCE_M` plus 0.1 % of the ray's length) before hitting anything.

        Parameters
        ----------
        pose : Pose
            The pose ``depth`` was rendered from.
        depth : (H, W) float, metres, 0 = no reading
            As returned by :meth:`render`.

        Returns
        -------
        visible : (H, W) bool
            True where the projector sees the reading's surface point; False where it does not
            and where ``depth == 0``.
        """
        _check_pose(pose)
        depth = np.asarray(depth)
        shape = (self.spec.height, self.spec.width)
        if depth.shape != shape:
            raise ValueError(f"depth must have shape {shape}, got {depth.shape}")
        return self._caster.projector_visibility(pose, depth)

    def render_noisy(self, pose: Pose, noise, rng=None) -> np.ndarray:
        """Depth seen from ``pose`` through a noise model, rendering only what it needs.

        Parameters
        ----------
        pose : Pose
        noise : kinect_model.noise.NoiseModel
            Its ``required_inputs()`` decide whether normals and the projector's visibility
            are rendered.
        rng : numpy.random.Generator, int or None

        Returns
        -------
        depth : (H, W) float32, metres, 0 = no reading
        """
        needs = noise.required_inputs()
        normals = None
        if "normals" in needs:
            depth, normals = self.render_with_normals(pose)
        else:
            depth = self.render(pose)
        visible = self.projector_visibility(pose, depth) if "projector_visible" in needs else None
        return noise.apply(depth, rng, spec=self.spec, normals=normals, projector_visible=visible)

    def _cast(self, pose: Pose, *, with_normals: bool):
        _check_pose(pose)
        cast = None
        if self._faces is not None:
            cast = self._faces.cast(pose, with_normals=with_normals)
        if cast is None:            # the sensor inside a box, a frame mostly under meshes
            cast = self._caster.cast(pose, with_normals=with_normals)
        depth, normals, _ = cast
        return depth, normals


class RayCaster:
    """The Kinect's rays cast into a compiled MuJoCo model with ``mujoco.mj_multiRay``.

    Shared by :class:`DepthRenderer` (a scene alone) and the navigation robot
    (``sim.envs.robot``, whose own body is excluded from what the sensor sees).

    Parameters
    ----------
    model : mujoco.MjModel
    data : mujoco.MjData
        Forwarded, so the geoms are in place.
    spec : KinectSpec
    exclude_body : int
        Body id the rays pass through (``-1``: none).
    static_copies : int, >= 0
        Extra copies of ``data`` to cast from in threads (``mj_multiRay`` releases the GIL and
        each ray is independent, so the result is the same bit for bit): the rays are split
        into ``1 + static_copies`` chunks. Only for a model whose geoms never move after this
        call (the copies are taken here); 0 (the default) casts in the calling thread alone.
    """

    def __init__(self, model, data, spec: KinectSpec, *, exclude_body: int = -1,
                 static_copies: int = 0) -> None:
        if int(static_copies) != static_copies or static_copies < 0:
            raise ValueError(f"static_copies must be an integer >= 0, got {static_copies!r}")
        self.model, self.data, self.spec = model, data, spec
        self.exclude_body = int(exclude_body)
        self._datas = [data] + [copy.copy(data) for _ in range(int(static_copies))]
        self._pool = (ThreadPoolExecutor(max_workers=len(self._datas) - 1,
                                         thread_name_prefix="raycast")
                      if len(self._datas) > 1 else None)
        rays = spec.pixel_rays().reshape(-1, 3)             # depth-1 rays, camera frame
        self._ray_length = np.linalg.norm(rays, axis=1)      # metres along a ray per metre of depth
        self._unit_rays = rays / self._ray_length[:, None]
        self._rays = rays
        # nothing beyond the farthest in-range reading (at the image corner) matters
        self._cutoff = float(spec.max_range_m * self._ray_length.max() * 1.01)
        # the pinhole's rays are separable, ((u - cx) / fx, -(v - cy) / fy, -1): for the
        # projector's clear test (None if a camera model's are not)
        grid = spec.pixel_rays()
        ray_x, ray_y = grid[0, :, 0].copy(), grid[:, :1, 1].copy()
        separable = (np.array_equal(grid[..., 0], np.broadcast_to(ray_x, grid.shape[:2]))
                     and np.array_equal(grid[..., 1], np.broadcast_to(ray_y, grid.shape[:2]))
                     and np.all(grid[..., 2] == -1.0))
        self._ray_planes = (ray_x, ray_y) if separable else None
        # a projector segment's points less than _NEAR_M deep lie this close to the projector
        # (depth grows along it at least 1 / (longest ray + baseline / min range) per metre);
        # doubled for safety
        self._shadow_reach = 2.0 * _NEAR_M * (float(self._ray_length.max())
                                              + spec.baseline_m / spec.min_range_m)
        n = rays.shape[0]
        self._geomid = np.empty(n, dtype=np.int32)
        self._dist = np.empty(n, dtype=np.float64)
        self._normal = np.empty(3 * n, dtype=np.float64)

    def cast(self, pose: Pose, *, with_normals: bool = False):
        """Depth from ``pose``; the pose is not checked here.

        Returns
        -------
        depth : (H, W) float32, metres along the optical axis, 0 = no reading
        normals : (H, W, 3) float64 unit vectors, camera frame (zero where no reading), or None
        geomid : (H, W) int32
            The geom each reading hit, ``-1`` where there is no reading.
        """
        rotation = pose.camera_to_world()
        position = pose.position
        n = self._dist.shape[0]
        low, high = self.spec.min_range_m, self.spec.max_range_m
        depth = np.empty(n, dtype=np.float32)
        geomid = np.empty(n, dtype=np.int32)
        normals = np.empty((n, 3), dtype=np.float64) if with_normals else None

        def cast_rows(k: int, lo: int, hi: int) -> None:
            # each thread turns, casts and converts its own rows (numpy and mj_multiRay release
            # the GIL), so the conversions run in parallel too; row by row the same arithmetic
            vec = _rotate_rows(self._unit_rays[lo:hi], rotation).reshape(-1)
            hit, dist = self._geomid[lo:hi], self._dist[lo:hi]
            normal = self._normal[3 * lo:3 * hi] if with_normals else None
            mujoco.mj_multiRay(self.model, self._datas[k], position, vec, None, 1,
                               self.exclude_body, hit, dist, normal, hi - lo, self._cutoff)
            along = dist / self._ray_length[lo:hi]
            valid = (hit >= 0) & (along >= low) & (along <= high)
            geomid[lo:hi] = np.where(valid, hit, -1)
            depth[lo:hi] = np.where(valid, along, 0.0)    # rounded to float32 as astype does
            if with_normals:
                turned = _rotate_rows(normal.reshape(-1, 3), rotation.T,
                                      out=normals[lo:hi])          # world -> camera
                turned[~valid] = 0.0

        self._in_chunks(n, cast_rows)
        shape = (self.spec.height, self.spec.width)
        return (depth.reshape(shape), None if normals is None else normals.reshape(*shape, 3),
                geomid.reshape(shape))

    def projector_visibility(self, pose: Pose, depth: np.ndarray,
                             tolerance_m: float = PROJECTOR_TOLERANCE_M) -> np.ndarray:
        """Which readings of ``depth`` the IR projector lights (a second ray cast); see
        :meth:`DepthRenderer.projector_visibility`."""
        depth = np.asarray(depth)
        shape = (self.spec.height, self.spec.width)
        valid = depth > 0
        visible = valid.copy()
        rotation = pose.camera_to_world()
        projector = pose.position + rotation[:, 0] * self.spec.baseline_m
        # readings no geom can shadow are lit without a ray (the same answer, see
        # _clear_of_geoms); the rest are cast
        cast = valid
        if tolerance_m >= 0:
            clear = self._clear_of_geoms(pose, rotation, projector, depth)
            if clear is not None:
                cast = valid & ~clear
        visible = visible.reshape(-1)
        index = np.flatnonzero(cast)                  # a gather is faster than a mask here
        n = index.size
        if n == 0:
            return visible.reshape(shape)
        points = (depth.reshape(-1).take(index)[:, None].astype(np.float64)
                  * self._rays.take(index, axis=0))
        offsets = _rotate_rows(points, rotation)                # projector -> point, world
        offsets += pose.position - projector
        length = np.linalg.norm(offsets, axis=1)
        vec = np.ascontiguousarray(offsets / length[:, None]).reshape(-1)
        geomid = np.empty(n, dtype=np.int32)
        dist = np.empty(n, dtype=np.float64)
        self._multi_ray(projector, vec, geomid, dist, None,
                        float(length.max() * 1.01 + tolerance_m))
        blocked = (geomid >= 0) & (dist < length * (1.0 - 1e-3) - tolerance_m)
        visible[index] = ~blocked
        return visible.reshape(shape)

    def _clear_of_geoms(self, pose: Pose, rotation: np.ndarray, projector: np.ndarray,
                        depth: np.ndarray) -> np.ndarray | None:
        """(H, W) bool: readings whose projector ray provably hits no geom before the point.

        Two proofs, per geom:

        - *Outside its shadow window.* A point ``P`` whose projector segment meets the geom at
          ``Y`` is ``Q + s (Y - Q)`` with ``s >= 1`` (``Q`` the projector, ``spec.baseline_m``
          along the camera's +x): it is seen on ``Y``'s image row, between ``Y``'s column and
          ``fx b / depth(Y)`` columns to its left. So a geom can shadow only the readings of
          its bounding box's image rectangle widened on the left by ``fx b / zmin`` (``zmin``
          the box's least depth in front of the camera); a box wholly behind the camera plane,
          or within :data:`_NEAR_M` of depth, cannot reach a projector segment farther than
          ``_shadow_reach`` from the projector. A geom whose box is nearer than that is tested
          over the whole image.
        - *A separating face.* Every geom lies inside its bounding box (``geom_aabb``, in the
          geom's frame). Where the projector is more than :data:`_CLEAR_MARGIN_M` outside one
          of the box's face planes and the reading's point is outside that plane too, or at
          most :data:`_ON_FACE_M` inside it (a point on the geom's own face), the segment
          projector -> point enters that side at most ``_ON_FACE_M / _CLEAR_MARGIN_M``
          (0.05 %) of its length before the point: a hit there is not "blocked" (which needs
          0.1 % of the length plus ``tolerance_m`` before the point), so the cast's answer,
          lit, is known. Point-to-plane distances are linear in depth along a pixel's ray, so
          each face costs four array operations over the geom's window.

        A reading is clear when, for every geom the rays can hit, one proof holds; the cast of
        the others gives the same answer as casting all.

        None when some geom within reach of the image has no such face (the projector inside or
        within the margin of its box), when the scene has too many faces to test
        (:data:`_MAX_CLEAR_FACES`), or for a camera whose rays are not separable.
        """
        model, data = self.model, self.data
        position = pose.position
        height, width = depth.shape
        tests = []                       # per geom: ([(m, bound), ...], (v0, v1, u0, u1))
        for g in range(model.ngeom):
            if int(model.geom_bodyid[g]) == self.exclude_body:
                continue
            frame = data.geom_xmat[g].reshape(3, 3)
            aabb = model.geom_aabb[g]
            centre = data.geom_xpos[g] + frame @ aabb[:3]
            window = self._shadow_window(frame, centre, aabb[3:], rotation, position,
                                         projector)
            if window is None:
                continue                                 # it shadows no reading
            usable = []
            for axis in range(3):
                for sign in (1.0, -1.0):
                    normal = sign * frame[:, axis]
                    offset = float(normal @ centre) + float(aabb[3 + axis])
                    if float(normal @ projector) - offset > _CLEAR_MARGIN_M:
                        # a face n . y = offset: n . (position + R (d ray)) - offset >=
                        # -_ON_FACE_M  <=>  d (m . ray) >= offset - n . position - _ON_FACE_M,
                        # m = R.T n
                        usable.append((rotation.T @ normal,
                                       offset - float(normal @ position) - _ON_FACE_M))
            if not usable:
                return None
            tests.append((usable, window))
        if sum(len(f) for f, _ in tests) > _MAX_CLEAR_FACES or self._ray_planes is None:
            return None
        ray_x, ray_y = self._ray_planes                # (W,) and (H, 1); the ray's z is -1
        clear = np.ones((height, width), dtype=bool)
        scratch = np.empty((_CLEAR_BAND_ROWS, width), dtype=np.float64)
        outside = np.empty((_CLEAR_BAND_ROWS, width), dtype=bool)
        either = np.empty((_CLEAR_BAND_ROWS, width), dtype=bool)
        for r0 in range(0, height, _CLEAR_BAND_ROWS):
            r1 = min(r0 + _CLEAR_BAND_ROWS, height)
            for geom_tests, (v0, v1, u0, u1) in tests:
                a0, a1 = max(r0, v0), min(r1, v1)
                if a0 >= a1:
                    continue
                n, w = a1 - a0, u1 - u0
                band = depth[a0:a1, u0:u1]
                a, out, any_out = scratch[:n, :w], outside[:n, :w], either[:n, :w]
                xs, ys = ray_x[u0:u1], ray_y[a0:a1]
                for k, (m, bound) in enumerate(geom_tests):
                    np.add(m[0] * xs, m[1] * ys - m[2], out=a)
                    a *= band
                    np.greater_equal(a, bound, out=out if k else any_out)
                    if k:
                        any_out |= out
                clear[a0:a1, u0:u1] &= any_out
        return clear

    def _shadow_window(self, frame, centre, half, rotation, position, projector):
        """``(v0, v1, u0, u1)``: the image rectangle of readings a geom's bounding box (centre,
        frame and half-sizes, world) may shadow from the projector (see
        :meth:`_clear_of_geoms`), the whole image for a box within ``_shadow_reach`` of the
        projector, or None when it can shadow none."""
        spec = self.spec
        local = np.abs(frame.T @ (projector - centre)) - half
        if float(np.linalg.norm(np.maximum(local, 0.0))) <= self._shadow_reach:
            return 0, spec.height, 0, spec.width
        corners = centre + (_BOX_SIGNS * half) @ frame.T                   # (8, 3) world
        cam = (corners - position) @ rotation                              # camera frame
        z = -cam[:, 2]
        za, zb = z[_BOX_EDGES[:, 0]], z[_BOX_EDGES[:, 1]]
        crossing = (za - _NEAR_M) * (zb - _NEAR_M) < 0
        t = np.where(crossing, (_NEAR_M - za) / np.where(crossing, zb - za, 1.0), 0.0)
        a, b = cam[_BOX_EDGES[:, 0]], cam[_BOX_EDGES[:, 1]]
        points = np.concatenate([cam[z >= _NEAR_M], (a + t[:, None] * (b - a))[crossing]])
        if len(points) == 0:
            return None
        d = -points[:, 2]
        u = spec.cx + spec.fx * points[:, 0] / d
        v = spec.cy - spec.fy * points[:, 1] / d
        shift = spec.fx * spec.baseline_m / max(float(d.min()), _NEAR_M)
        u0 = max(0, math.floor(u.min() - shift) - 2)
        u1 = min(spec.width, math.ceil(u.max()) + 2)
        v0 = max(0, math.floor(v.min()) - 2)
        v1 = min(spec.height, math.ceil(v.max()) + 2)
        if u0 >= u1 or v0 >= v1:
            return None
        return v0, v1, u0, u1

    def _multi_ray(self, origin: np.ndarray, vec: np.ndarray, geomid: np.ndarray,
                   dist: np.ndarray, normal: np.ndarray | None, cutoff: float) -> None:
        """``mj_multiRay`` of the unit directions ``vec`` (3n,) into ``geomid``, ``dist`` (n,)
        and ``normal`` (3n,) or None, split over the data copies' threads."""
        def cast(k: int, lo: int, hi: int) -> None:
            mujoco.mj_multiRay(self.model, self._datas[k], origin, vec[3 * lo:3 * hi], None, 1,
                               self.exclude_body, geomid[lo:hi], dist[lo:hi],
                               None if normal is None else normal[3 * lo:3 * hi], hi - lo,
                               cutoff)

        self._in_chunks(dist.shape[0], cast)

    def _in_chunks(self, n: int, work) -> None:
        """``work(k, lo, hi)`` over ``n`` rays split into one chunk per data copy (chunk 0 in
        this thread, the others in the pool), or one chunk for fewer than 1000 rays a copy."""
        chunks = len(self._datas) if n >= 1000 * len(self._datas) else 1
        bounds = [n * k // chunks for k in range(chunks + 1)]
        others = [self._pool.submit(work, k, bounds[k], bounds[k + 1])
                  for k in range(1, chunks)]
        try:
            work(0, bounds[0], bounds[1])
        finally:
            for other in others:
                other.result()


def _rotate_rows(vectors: np.ndarray, rotation: np.ndarray, out: np.ndarray | None = None
                 ) -> np.ndarray:
    """``vectors @ rotation.T`` (each row turned by ``rotation``) without BLAS.

    A tall ``(n, 3) @ (3, 3)`` product goes to the BLAS's threaded GEMM, whose threads spin and
    fight the ray-casting threads and every other process on a small shared machine (84 ms of
    CPU for a 640x480 frame against 6 ms here, 2-core EPYC, issue 18). ``einsum`` (no
    ``optimize``) runs numpy's own loop in the calling thread.

    Parameters
    ----------
    vectors : (n, 3) float64
    rotation : (3, 3) float64
    out : (n, 3) float64, optional
        Where to write the result.

    Returns
    -------
    rotated : (n, 3) float64, C-contiguous (``out`` if given)
    """
    return np.einsum("ij,kj->ik", vectors, rotation, out=out)


def make_renderer(scene: Scene, spec: KinectSpec = KINECT_V1, *,
                  backend: str = "raycast") -> DepthRenderer:
    """A depth renderer of ``scene`` by backend name (see :data:`RENDERERS`).

    Parameters
    ----------
    scene : Scene
    spec : KinectSpec
    backend : {"raycast", "gl"}
        ``raycast``: :class:`DepthRenderer` (``mujoco.mj_multiRay``, no OpenGL); ``gl``:
        :class:`sim.render_gl.GLRenderer` (MuJoCo's offscreen depth rendering; the same depth
        within 1 mm, normals from the depth image, a shadow map for the projector).

    Raises
    ------
    sim.render_gl.GLUnavailableError
        ``backend="gl"`` and no OpenGL context can be made (a FloorbenchError).
    """
    if backend == "raycast":
        return DepthRenderer(scene, spec)
    if backend == "gl":
        from sim.render_gl import GLRenderer

        return GLRenderer(scene, spec)
    raise ValueError(f"backend must be one of {RENDERERS}, got {backend!r}")


class HandheldPose:
    """A sensor pose with any tilt and roll (hand-held or on a rig; issue 18).

    :class:`scenes.model.Pose` is the Kinect on its motor (yaw and a tilt within +-27°, no
    roll); a hand-held sensor (the TUM sequences look 40-50° down, rolled a few degrees) has a
    full rotation. The renderers take either.

    Parameters
    ----------
    position : (3,) float, world metres
        The optical centre (z above the floor, > 0).
    rotation : (3, 3) float
        Kinect camera frame (x right, y up, z backwards) to world, orthonormal, det +1.
    """

    def __init__(self, position, rotation) -> None:
        position = np.asarray(position, dtype=np.float64).reshape(-1)
        rotation = np.asarray(rotation, dtype=np.float64)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise ValueError(f"position must be 3 finite numbers, got {position!r}")
        if (rotation.shape != (3, 3) or not np.all(np.isfinite(rotation))
                or not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6)
                or np.linalg.det(rotation) < 0):
            raise ValueError("rotation must be a 3x3 rotation matrix (orthonormal, det +1)")
        self._position = position
        self._rotation = rotation

    @classmethod
    def from_optical(cls, t, rotation_optical) -> "HandheldPose":
        """From a camera-to-world pose of the optical frame (x right, y down, z forward)."""
        return cls(t, np.asarray(rotation_optical, dtype=np.float64) @ np.diag([1.0, -1.0, -1.0]))

    @property
    def position(self) -> np.ndarray:
        """Optical centre, (3,) float64, world metres (a copy)."""
        return self._position.copy()

    @property
    def height_m(self) -> float:
        return float(self._position[2])

    def camera_to_world(self) -> np.ndarray:
        """Kinect camera frame to world, (3, 3) float64 (a copy)."""
        return self._rotation.copy()

    @property
    def tilt_deg(self) -> float:
        """Elevation of the optical axis, degrees (negative: looking down)."""
        forward = -self._rotation[:, 2]
        return math.degrees(math.asin(float(np.clip(forward[2], -1.0, 1.0))))


def _check_pose(pose: Pose) -> None:
    if isinstance(pose, HandheldPose):          # checked when made; any tilt and roll
        if pose.height_m <= 0:
            raise ValueError(f"pose.height_m must be > 0 (above the floor), got "
                             f"{pose.height_m!r}")
        return
    # A scene pose may be hand-held or on a rig (issue 18): any tilt short of straight up or
    # down and any roll (scenes.model.Pose checks roll_deg); the motor's +-27 deg is the
    # robot's limit (sim.envs.robot), not the renderer's.
    from kinect_model.spec import HANDHELD_TILT_LIMIT_DEG

    values = {"x": pose.x, "y": pose.y, "yaw_deg": pose.yaw_deg, "height_m": pose.height_m,
              "tilt_deg": pose.tilt_deg, "roll_deg": getattr(pose, "roll_deg", 0.0)}
    for name, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f"pose.{name} must be finite, got {value!r}")
    if abs(pose.tilt_deg) > HANDHELD_TILT_LIMIT_DEG:
        raise ValueError(f"pose.tilt_deg must be within +-{HANDHELD_TILT_LIMIT_DEG:g} degrees "
                         f"(short of straight up or down), got {pose.tilt_deg!r}")
    if pose.height_m <= 0:
        raise ValueError(f"pose.height_m must be > 0 (above the floor), got {pose.height_m!r}")
