"""Exact ray casts of planes, boxes and cylinders, cheaper than ``mj_multiRay`` (issues 18, 20).

Two casters:

- :class:`FaceCaster` (:func:`face_caster_for`): the capture's depth camera,
  :class:`sim.render.DepthRenderer`, for scenes of boxes, planes and cylinders in any
  orientation: depth, normals and hit geoms bit for bit as ``mj_multiRay`` gives them
  (``tests/test_render_faces.py``), about a ninth of its CPU at 640x480;
- :class:`PrimitiveRayCaster` (:func:`primitive_caster_for`): the navigation robot's depth camera,
  depth and hit geoms only, described below.

The robot's world (:func:`sim.envs.robot.robot_mjcf`) is a finite floor plane, walls and
obstacles as boxes, upright cylinders and, for non-convex footprints that are not rectilinear,
triangular prisms (mesh geoms). :class:`sim.render.RayCaster` tests every ray against every geom
with ``mujoco.mj_multiRay`` (about 70 ns per ray even when every geom is filtered out, and
100-150 ns per ray and box it tests). :class:`PrimitiveRayCaster` gives the same depth (within
1e-9 m on the benchmark path, see ``tests/test_env_raycast.py``) for worlds made only of planes,
boxes and upright cylinders, cheaper:

- each static geom is tested only against the rays of the image rectangle its bounding box
  projects to (the box clipped to the half-space in front of the camera; geoms behind the
  camera or beyond the depth cut-off are skipped);
- the tests are the closed forms MuJoCo uses (``mj_rayPlane``, ``mj_rayBox``,
  ``mj_rayCylinder``), vectorised with numpy over the rays of that rectangle, in the geom's
  frame.

Geoms of the excluded body (the robot's own), of other moving bodies, and transparent geoms
(``rgba`` alpha 0, which ``mj_multiRay`` skips too) are not cast. :func:`primitive_caster_for`
returns None for a world it cannot cast (a mesh geom, a tilted cylinder, a second moving body),
and the robot then keeps :class:`sim.render.RayCaster`. Only depth and the hit geom are given:
normals (for the noise models that need them) come from :class:`sim.render.RayCaster`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from kinect_model.spec import KinectSpec
from scenes.model import Pose

__all__ = ["PrimitiveRayCaster", "primitive_caster_for"]

_PLANE, _BOX, _CYLINDER = (int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_BOX),
                           int(mujoco.mjtGeom.mjGEOM_CYLINDER))
#: A geom is culled against the part of its bounding box at least this far in front of the
#: camera (metres of depth): only a surface within a millimetre of the lens could be missed.
_NEAR_M = 1e-3
#: MuJoCo's ``mjMINVAL``: a ray this close to parallel to a plane does not hit it.
_MINVAL = 1e-15
#: The 12 edges of a box, as pairs of indices into its corners ``(+-x, +-y, +-z)`` (bit 0: x).
_EDGES = np.array([(a, a | bit) for bit in (1, 2, 4) for a in range(8) if not a & bit])
_SIGNS = np.array([[1 if k & bit else -1 for bit in (1, 2, 4)] for k in range(8)], dtype=float)


def primitive_caster_for(model, data, spec: KinectSpec, *, exclude_body: int = -1):
    """A :class:`PrimitiveRayCaster` of the model, or None when it has a geom it cannot cast.

    Castable: static geoms (body 0) that are boxes, upright cylinders or planes facing up,
    each turned by a multiple of 90 degrees (its rotation a signed permutation), which is how
    :func:`sim.envs.robot.robot_mjcf` builds the built-in scenes. ``data`` must be forwarded
    (the geoms' poses are read once, here).
    """
    boxes, cylinders, planes = [], [], []
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g])
        if body == exclude_body or model.geom_rgba[g, 3] == 0:
            continue
        if body != 0:                      # a moving body other than the excluded one
            return None
        kind = int(model.geom_type[g])
        rotation = data.geom_xmat[g].reshape(3, 3)
        turned = np.abs(rotation)
        if not np.all(np.abs(turned - np.round(turned)) < 1e-9):
            return None                    # not a multiple of 90 degrees
        position, size = data.geom_xpos[g].copy(), model.geom_size[g]
        if kind == _BOX:
            half = np.round(turned) @ size[:3]
            boxes.append((g, position - half, position + half))
        elif kind == _CYLINDER and abs(rotation[2, 2]) > 0.5:
            cylinders.append((g, position, float(size[0]), float(size[1])))
        elif kind == _PLANE and rotation[2, 2] > 0.5:
            extent = np.round(turned[:2, :2]) @ size[:2]
            planes.append((g, position, extent))
        else:
            return None
    return PrimitiveRayCaster(spec, boxes, cylinders, planes)


class PrimitiveRayCaster:
    """Depth by exact ray casts of static boxes, upright cylinders and floor planes.

    Made by :func:`primitive_caster_for`; all geoms are axis-aligned in the world.

    Parameters
    ----------
    spec : KinectSpec
    boxes : list of (geom id, low corner (3,), high corner (3,))
    cylinders : list of (geom id, centre (3,), radius, half-height)
    planes : list of (geom id, point (3,), half-extent (2,) along x and y; 0: unbounded)
        Facing up (+z).
    """

    def __init__(self, spec: KinectSpec, boxes, cylinders, planes) -> None:
        self.spec = spec
        rays = spec.pixel_rays()                                   # (H, W, 3), depth 1
        self._ray_length = np.linalg.norm(rays, axis=2)            # (H, W)
        self._unit_rays_t = np.ascontiguousarray(
            (rays / self._ray_length[..., None]).reshape(-1, 3).T)  # (3, N)
        self._cutoff = float(spec.max_range_m * self._ray_length.max() * 1.01)
        self._boxes = [(int(g), np.asarray(lo, float), np.asarray(hi, float))
                       for g, lo, hi in boxes]
        self._cylinders = [(int(g), np.asarray(c, float), float(r), float(h))
                           for g, c, r, h in cylinders]
        self._planes = [(int(g), np.asarray(p, float), np.asarray(e, float))
                        for g, p, e in planes]
        # every geom's bounding box, for the windows: (G, 2, 3) low and high corners
        bounds = [(lo, hi) for _, lo, hi in self._boxes]
        bounds += [(c - (r, r, h), c + (r, r, h)) for _, c, r, h in self._cylinders]
        bounds += [(p - (e[0], e[1], 0.0), p + (e[0], e[1], 0.0)) for _, p, e in self._planes]
        self._bounds = np.array(bounds, dtype=float).reshape(-1, 2, 3)
        lo, hi = self._bounds[:, 0], self._bounds[:, 1]
        self._corners = np.where(_SIGNS[None] > 0, hi[:, None], lo[:, None])   # (G, 8, 3)
        height, width = spec.height, spec.width
        self._dirs = np.empty((3, height, width))
        self._inverse = np.empty((3, height, width))
        self._dist = np.empty((height, width))
        self._geomid = np.empty((height, width), dtype=np.int32)

    def cast(self, pose: Pose, *, with_normals: bool = False):
        """Depth from ``pose`` (as :meth:`sim.render.RayCaster.cast`, without normals).

        Returns
        -------
        depth : (H, W) float32, metres along the optical axis, 0 = no reading
        normals : None
        geomid : (H, W) int32
            The geom each reading hit, ``-1`` where there is no reading.
        """
        if with_normals:
            raise ValueError("PrimitiveRayCaster gives no normals; use sim.render.RayCaster")
        rotation = pose.camera_to_world()
        origin = pose.position
        height, width = self._dist.shape
        dirs, inverse = self._dirs, self._inverse
        np.matmul(rotation, self._unit_rays_t, out=dirs.reshape(3, -1))   # world, unit
        dist, geomid = self._dist, self._geomid
        dist.fill(np.inf)
        geomid.fill(-1)
        windows = self._windows(origin, rotation)
        n_boxes, n_cylinders = len(self._boxes), len(self._cylinders)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            np.divide(1.0, dirs, out=inverse)
            for k, window in enumerate(windows):
                if window is None:
                    continue
                rows, cols = window
                if k < n_boxes:
                    g, lo, hi = self._boxes[k]
                    t = _ray_box(origin, inverse[:, rows, cols], lo, hi)
                elif k < n_boxes + n_cylinders:
                    g, centre, radius, half = self._cylinders[k - n_boxes]
                    t = _ray_cylinder(origin - centre, dirs[:, rows, cols], radius, half)
                else:
                    g, point, extent = self._planes[k - n_boxes - n_cylinders]
                    t = _ray_plane(origin - point, dirs[:, rows, cols], extent)
                best = dist[rows, cols]
                closer = t < best
                best[closer] = t[closer]
                geomid[rows, cols][closer] = g
        depth = dist / self._ray_length
        valid = ((dist <= self._cutoff) & (depth >= self.spec.min_range_m)
                 & (depth <= self.spec.max_range_m))
        return (np.where(valid, depth, 0.0).astype(np.float32), None,
                np.where(valid, geomid, -1))

    def _windows(self, origin, rotation) -> list:
        """Per geom, the image ``(rows, cols)`` slices whose rays may hit its bounding box
        (the part at least ``_NEAR_M`` in front of the camera), or None."""
        lo, hi = self._bounds[:, 0], self._bounds[:, 1]
        # nearest point of the box to the camera beyond the cut-off: nothing to see
        far = np.linalg.norm(origin - np.clip(origin, lo, hi), axis=1) > self._cutoff
        cam = (self._corners - origin) @ rotation            # (G, 8, 3) camera (z backwards)
        depth = -cam[..., 2]                                 # (G, 8)
        da, db = depth[:, _EDGES[:, 0]], depth[:, _EDGES[:, 1]]           # (G, 12)
        crossing = (da - _NEAR_M) * (db - _NEAR_M) < 0
        s = np.where(crossing, (_NEAR_M - da) / np.where(crossing, db - da, 1.0), 0.0)
        a, b = cam[:, _EDGES[:, 0]], cam[:, _EDGES[:, 1]]                 # (G, 12, 3)
        cut = a + s[..., None] * (b - a)
        points = np.concatenate([cam, cut], axis=1)                        # (G, 20, 3)
        use = np.concatenate([depth >= _NEAR_M, crossing], axis=1)        # (G, 20)
        d = np.where(use, -points[..., 2], 1.0)
        spec = self.spec
        u = spec.cx + spec.fx * points[..., 0] / d
        v = spec.cy - spec.fy * points[..., 1] / d
        u_lo = np.floor(np.where(use, u, np.inf).min(axis=1)) - 1
        u_hi = np.ceil(np.where(use, u, -np.inf).max(axis=1)) + 2
        v_lo = np.floor(np.where(use, v, np.inf).min(axis=1)) - 1
        v_hi = np.ceil(np.where(use, v, -np.inf).max(axis=1)) + 2
        seen = use.any(axis=1) & ~far
        out = []
        for k in range(len(lo)):
            if not seen[k]:
                out.append(None)
                continue
            u0, u1 = max(0, int(u_lo[k])), int(min(spec.width, u_hi[k]))
            v0, v1 = max(0, int(v_lo[k])), int(min(spec.height, v_hi[k]))
            out.append((slice(v0, v1), slice(u0, u1)) if u0 < u1 and v0 < v1 else None)
        return out


def _ray_plane(origin, dirs, extent):
    """Distances ``(h, w)`` to a plane facing up through the origin (``mj_rayPlane``: its
    front face, within ``|x| <= extent[0]``, ``|y| <= extent[1]`` where those are > 0), from
    ``origin`` (3,) relative to its point, along unit ``dirs`` (3, h, w); inf: no hit."""
    dz = dirs[2]
    t = -origin[2] / dz
    hit = (dz < -_MINVAL) & (t >= 0)
    if extent[0] > 0:
        hit &= np.abs(origin[0] + t * dirs[0]) <= extent[0]
    if extent[1] > 0:
        hit &= np.abs(origin[1] + t * dirs[1]) <= extent[1]
    return np.where(hit, t, np.inf)


def _ray_box(origin, inverse, lo, hi):
    """Distances ``(h, w)`` to the box ``[lo, hi]`` along rays of inverse directions
    ``inverse`` (3, h, w) from ``origin`` (the slab test; from inside, the exit); inf: no hit."""
    ta = (lo - origin)[:, None, None] * inverse
    tb = (hi - origin)[:, None, None] * inverse
    near = np.minimum(ta, tb)
    farther = np.maximum(ta, tb, out=ta)
    enter = np.maximum(np.maximum(near[0], near[1]), near[2])
    leave = np.minimum(np.minimum(farther[0], farther[1]), farther[2])
    t = np.where(enter >= 0, enter, leave)
    return np.where((enter <= leave) & (leave >= 0), t, np.inf)


def _ray_cylinder(origin, dirs, radius, half):
    """Distances ``(h, w)`` to an upright cylinder (``radius``, ``half``-height) centred at
    the origin, from ``origin`` (3,) relative to its centre along unit ``dirs`` (3, h, w):
    its side and its caps; inf: no hit."""
    dx, dy, dz = dirs
    ox, oy, oz = origin
    best = np.full(dx.shape, np.inf)
    # caps z = +-half, within the radius
    for z in (half, -half):
        t = (z - oz) / dz
        px, py = ox + t * dx, oy + t * dy
        ok = (np.abs(dz) > _MINVAL) & (t >= 0) & (px * px + py * py <= radius * radius)
        np.minimum(best, np.where(ok, t, np.inf), out=best)
    # side: |(o + t d)_xy| = radius, the nearer root at or after the origin
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy
    c = ox * ox + oy * oy - radius * radius
    disc = b * b - a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    for t in ((-b - root) / a, (-b + root) / a):
        ok = (disc >= 0) & (a > _MINVAL) & (t >= 0) & (np.abs(oz + t * dz) <= half)
        np.minimum(best, np.where(ok, t, np.inf), out=best)
    return best


# --------------------------------------------------------------------------------------------
# The capture's depth camera: exact planar faces (issue 18)

_MESH = int(mujoco.mjtGeom.mjGEOM_MESH)
#: More of the image than this under meshes' bounding boxes, and the frame is cast by
#: mj_multiRay alone (its threads; the faces would save little).
_MESH_SHARE_LIMIT = 0.5


def face_caster_for(model, data, spec: KinectSpec, *, ray_caster=None):
    """A :class:`FaceCaster` of a scene's compiled model, or None when it cannot cast it.

    Castable: static geoms (body 0) that are boxes and finite or infinite planes, in any
    orientation, cylinders, and meshes (whose bounding box's image rectangle is left to
    ``mj_multiRay``); geoms ``mj_multiRay`` skips (alpha 0) are skipped. None for any other geom
    type, a moving body, or a camera whose pixel rays are not separable
    (``rays[v, u] = (x[u], y[v], -1)``, the pinhole's). ``data`` must be forwarded.
    ``ray_caster`` (a :class:`sim.render.RayCaster` of the same model and spec) lends its unit
    rays and ray lengths (the same arrays; computing them costs tens of milliseconds).
    """
    rays = spec.pixel_rays()
    ray_x, ray_y = rays[0, :, 0], rays[:, 0, 1]
    if not (np.array_equal(rays[..., 0], np.broadcast_to(ray_x, rays.shape[:2]))
            and np.array_equal(rays[..., 1], np.broadcast_to(ray_y[:, None], rays.shape[:2]))
            and np.all(rays[..., 2] == -1.0)):
        return None
    faces, boxes, cylinders, meshes = [], [], [], []
    for g in range(model.ngeom):
        matid = int(model.geom_matid[g])
        alpha = model.mat_rgba[matid, 3] if matid >= 0 else model.geom_rgba[g, 3]
        if alpha == 0:
            continue                                    # mj_multiRay skips it too
        if int(model.geom_bodyid[g]) != 0:
            return None
        kind = int(model.geom_type[g])
        mat = np.array(data.geom_xmat[g], dtype=np.float64).reshape(3, 3)
        pos = np.array(data.geom_xpos[g], dtype=np.float64)
        size = np.array(model.geom_size[g], dtype=np.float64)
        if kind == _BOX:
            boxes.append((pos, mat, size))
            for axis in range(3):
                j, k = [a for a in range(3) if a != axis]
                for side in (-1.0, 1.0):
                    local = [0.0, 0.0, 0.0]
                    local[axis] = side
                    faces.append((g, _mat_vec(mat, local), pos + side * size[axis] * mat[:, axis],
                                  mat[:, j].copy(), size[j], mat[:, k].copy(), size[k]))
        elif kind == _PLANE:
            faces.append((g, mat[:, 2].copy(), pos, mat[:, 0].copy(), size[0],
                          mat[:, 1].copy(), size[1]))
        elif kind == _CYLINDER:
            cylinders.append((g, pos, mat, size[:2].copy()))
        elif kind == _MESH:
            # inside its bounding box (geom_aabb, in the geom's frame): the rays of that box's
            # image rectangle are cast by mj_multiRay against every geom
            aabb = np.array(model.geom_aabb[g], dtype=np.float64)
            meshes.append((pos + mat @ aabb[:3], mat, aabb[3:].copy()))
        else:
            return None
    rays = None
    if ray_caster is not None:
        rays = (ray_caster._ray_length.reshape(spec.height, spec.width),
                ray_caster._unit_rays.reshape(spec.height, spec.width, 3))
    return FaceCaster(spec, faces, boxes, cylinders, model=model, data=data, meshes=meshes,
                      rays=rays)


def _mat_vec(mat: np.ndarray, vec) -> np.ndarray:
    """``mat @ vec`` summed as MuJoCo's ``mju_mulMatVec3`` does (row by row, left to right)."""
    return np.array([(mat[r, 0] * vec[0] + mat[r, 1] * vec[1]) + mat[r, 2] * vec[2]
                     for r in range(3)])


class FaceCaster:
    """Depth, normals and hit geoms by exact ray casts of planar faces and cylinders.

    What :class:`sim.render.DepthRenderer` casts for a scene made of boxes, planes and
    cylinders (every built-in scene without a polygon obstacle or an outline opening), the same
    readings as ``mujoco.mj_multiRay`` (see ``tests/test_render_faces.py``: float32 depth equal,
    normals within 1e-9), cheaper:

    - a box is its six faces and a plane its one; a face can be hit only from its front
      (the camera outside its plane), and only by the rays of the image rectangle its
      rectangle projects to (clipped in front of the camera);
    - for the pinhole's separable rays ``(x[u], y[v], -1)`` a face ``n . p = c`` is met at the
      depth ``(c - n . o) / (m . (x[u], y[v], -1))`` with ``m = R^T n``, and the point's
      coordinates along the face's two edges are likewise the depth times an outer sum of a
      row and a column vector, so each face costs a few array operations over its rectangle;
    - a face's normal is its geom's axis (as ``mj_multiRay`` gives it, turned into the camera
      frame as :class:`sim.render.RayCaster` turns it); cylinders are cast with MuJoCo's
      closed form (``ray_cylinder``) over the rays of their bounding box's rectangle.

    Two kinds of rays are left to ``mj_multiRay`` (cast against every geom, so their readings
    are its own): where a face is met at the depth of an earlier geom's face in the same plane
    (which of the two it keeps depends on its rounding), and the rays of a mesh's bounding
    box's image rectangle (a polygon obstacle, an outline opening's floor slab). :meth:`cast`
    returns None for a pose inside or on a box, or with more than :data:`_MESH_SHARE_LIMIT` of
    the image under meshes' boxes (the caller then casts every ray with ``mj_multiRay``).

    Parameters
    ----------
    spec : KinectSpec
    faces : list of (geom id, normal (3,), centre (3,), edge axis 1 (3,), half-length 1,
        edge axis 2 (3,), half-length 2)
        World frame; a half-length of 0 is unbounded (a plane's ``size`` 0). In geom order.
    boxes : list of (centre (3,), rotation (3, 3), half-sizes (3,))
    cylinders : list of (geom id, centre (3,), rotation (3, 3), (radius, half-height))
    model, data : mujoco.MjModel, mujoco.MjData, optional
        For the rays left to ``mj_multiRay`` (without them, ties are not resolved as
        ``mj_multiRay`` resolves them, and meshes are not allowed).
    meshes : list of (centre (3,), rotation (3, 3), half-sizes (3,))
        The meshes' bounding boxes, world.
    rays : ((H, W) ray lengths, (H, W, 3) unit rays), optional
        As :class:`sim.render.RayCaster` computes them (computed here if not given).
    """

    def __init__(self, spec: KinectSpec, faces, boxes, cylinders, *, model=None,
                 data=None, meshes=(), rays=None) -> None:
        self.spec = spec
        self._model, self._data = model, data
        given_rays = rays
        if meshes and model is None:
            raise ValueError("a FaceCaster with meshes needs the model and data")
        # (centre, rotation, half-sizes) of each mesh's bounding box, world: its corners
        self._mesh_corners = [np.asarray(c, float) + (_SIGNS * np.asarray(h, float))
                              @ np.asarray(m, float).T for c, m, h in meshes]
        rays = spec.pixel_rays()
        self._ray_x = np.ascontiguousarray(rays[0, :, 0])           # (W,)
        self._ray_y = np.ascontiguousarray(rays[:, 0, 1])           # (H,)
        self._faces = [(int(g), np.asarray(n, float), np.asarray(c, float),
                        np.asarray(t1, float), float(h1), np.asarray(t2, float), float(h2))
                       for g, n, c, t1, h1, t2, h2 in faces]
        self._boxes = [(np.asarray(p, float), np.asarray(m, float), np.asarray(s, float))
                       for p, m, s in boxes]
        self._cylinders = [(int(g), np.asarray(p, float), np.asarray(m, float),
                            np.asarray(s, float)) for g, p, m, s in cylinders]
        self._geoms = [g for g, *_ in self._faces] + [g for g, *_ in self._cylinders]
        # faces in the plane of an earlier geom's face (touching boxes, wall pieces in line):
        # where both are met at the same depth, which one mj_multiRay keeps depends on its
        # rounding, so those rays are cast by mj_multiRay (with model and data given)
        self._shares_plane = set()
        if self._faces:
            geom = np.array([g for g, *_ in self._faces])
            normal = np.array([n for _, n, *_ in self._faces])               # (F, 3)
            centre = np.array([c for _, _, c, *_ in self._faces])
            same = np.all(np.abs(normal[:, None] - normal[None]) <= 1e-9, axis=2)
            same &= np.abs(np.einsum("fk,fgk->fg", normal, centre[:, None] - centre[None])
                           ) < 1e-9                       # |n_f . (c_f - c_g)| < 1e-9
            same &= geom[:, None] != geom[None]
            same &= np.tri(len(geom), k=-1, dtype=bool)   # an earlier face
            self._shares_plane = set(np.flatnonzero(same.any(axis=1)).tolist())
        # world normals of the faces; the last row (index -1 = nothing hit) is zero
        self._face_normals = np.zeros((len(self._faces) + 1, 3))
        for f, (_, normal, *_rest) in enumerate(self._faces):
            self._face_normals[f] = normal
        if given_rays is None:          # as sim.render.RayCaster has them
            self._ray_length = np.linalg.norm(rays, axis=2)         # (H, W)
            self._unit_rays = rays / self._ray_length[..., None]    # (H, W, 3)
        else:
            self._ray_length, self._unit_rays = given_rays
        self._cutoff = float(spec.max_range_m * self._ray_length.max() * 1.01)
        # cylinders' bounding boxes' corners, world (C, 8, 3)
        self._cylinder_corners = [
            pos + (_SIGNS * (size[0], size[0], size[1])) @ mat.T
            for _, pos, mat, size in self._cylinders]

    def cast(self, pose, *, with_normals: bool = False):
        """Depth from ``pose`` (as :meth:`sim.render.RayCaster.cast`), or None for a pose
        inside or on a box or a frame mostly under meshes' boxes (see the class docstring).

        Returns
        -------
        depth : (H, W) float32, metres along the optical axis, 0 = no reading
        normals : (H, W, 3) float64 unit vectors, camera frame (zero where no reading), or None
        geomid : (H, W) int32
            The geom each reading hit, ``-1`` where there is no reading.
        """
        from sim.render import _rotate_rows

        rotation = pose.camera_to_world()
        origin = pose.position
        for pos, mat, size in self._boxes:               # inside or on a box: not handled
            local = (origin - pos) @ mat
            if np.all(np.abs(local) <= size):
                return None
        spec = self.spec
        height, width = spec.height, spec.width
        best = np.full((height, width), np.inf)
        label = np.full((height, width), -1, dtype=np.int32)   # face index, cylinders after
        tied = np.zeros((height, width), dtype=bool) if self._model is not None else None
        for corners in self._mesh_corners:      # left to mj_multiRay (the mesh's faces)
            window = self._box_window(corners, rotation, origin)
            if window is not None:
                v0, v1, u0, u1 = window
                tied[v0:v1, u0:u1] = True
        if self._mesh_corners and np.count_nonzero(tied) > _MESH_SHARE_LIMIT * tied.size:
            return None                 # mostly mesh (a floor slab): mj_multiRay casts it all
        ray_x, ray_y = self._ray_x, self._ray_y
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for f, (_, normal, centre, edge1, half1, edge2, half2) in enumerate(self._faces):
                rel = origin - centre
                front = float(normal @ rel)              # > 0: the camera is in front of it
                if not front > 0:
                    continue
                window = self._face_window(rotation, origin, centre, edge1, half1, edge2,
                                           half2)
                if window is None:
                    continue
                v0, v1, u0, u1 = window
                xs, ys = ray_x[u0:u1], ray_y[v0:v1, None]
                m = rotation.T @ normal
                depth = m[0] * xs + (m[1] * ys - m[2])          # m . ray, (h, w)
                np.divide(-front, depth, out=depth)             # depth where the ray meets it
                hit = depth > 0
                best_window = best[v0:v1, u0:u1]
                for edge, half in ((edge1, half1), (edge2, half2)):
                    if half <= 0:                                # unbounded (a plane)
                        continue
                    q = rotation.T @ edge
                    offset = float(edge @ rel)
                    along = q[0] * xs + (q[1] * ys - q[2])
                    along *= depth                               # edge coordinate - offset
                    hit &= along <= half - offset
                    hit &= along >= -half - offset
                if tied is not None and f in self._shares_plane:
                    tied[v0:v1, u0:u1] |= hit & (np.abs(depth - best_window) <= 1e-9 * depth)
                hit &= depth < best_window
                np.copyto(best_window, depth, where=hit)
                np.copyto(label[v0:v1, u0:u1], f, where=hit)
            cylinder_normals = []
            for c, (_, pos, mat, size) in enumerate(self._cylinders):
                found = self._cast_cylinder(c, pos, mat, size, rotation, origin, best, label,
                                            with_normals)
                if found is not None:
                    cylinder_normals.append((c, found))
        low, high = spec.min_range_m, spec.max_range_m
        valid = (best >= low) & (best <= high)
        depth = np.where(valid, best, 0.0).astype(np.float32)
        label[~valid] = -1
        geoms = np.array(self._geoms + [-1], dtype=np.int32)
        geomid = geoms.take(label)
        normals = None
        if with_normals:
            table = np.zeros((len(self._geoms) + 1, 3))
            n_faces = len(self._faces)
            table[:n_faces] = _rotate_rows(self._face_normals[:n_faces], rotation.T)
            face_label = np.where(label < n_faces, label, -1)
            normals = table.take(np.where(face_label < 0, len(table) - 1, face_label), axis=0)
            for c, (where, world) in cylinder_normals:
                pick = where & (label == n_faces + c)
                normals[pick] = _rotate_rows(world[pick[where]], rotation.T)
        if tied is not None and tied.any():
            self._cast_exactly(np.flatnonzero(tied), rotation, origin, depth, normals, geomid)
        return depth, normals, geomid

    def _cast_exactly(self, index, rotation, origin, depth, normals, geomid) -> None:
        """Cast the pixels ``index`` (flat) with ``mj_multiRay`` as
        :meth:`sim.render.RayCaster.cast` does and write its readings into the outputs."""
        from sim.render import _rotate_rows

        n = index.size
        unit = self._unit_rays.reshape(-1, 3).take(index, axis=0)
        vec = _rotate_rows(unit, rotation).reshape(-1)
        hit = np.empty(n, dtype=np.int32)
        dist = np.empty(n)
        normal = np.empty(3 * n) if normals is not None else None
        mujoco.mj_multiRay(self._model, self._data, origin, vec, None, 1, -1, hit, dist, normal,
                           n, self._cutoff)
        along = dist / self._ray_length.reshape(-1).take(index)
        valid = (hit >= 0) & (along >= self.spec.min_range_m) & (along <= self.spec.max_range_m)
        depth.reshape(-1)[index] = np.where(valid, along, 0.0)
        geomid.reshape(-1)[index] = np.where(valid, hit, -1)
        if normals is not None:
            turned = _rotate_rows(normal.reshape(-1, 3), rotation.T)
            turned[~valid] = 0.0
            normals.reshape(-1, 3)[index] = turned

    def _face_window(self, rotation, origin, centre, edge1, half1, edge2, half2):
        """``(v0, v1, u0, u1)``: the image rectangle whose rays may meet the face (its
        rectangle clipped to ``_NEAR_M`` in front of the camera), or None."""
        spec = self.spec
        if half1 <= 0 or half2 <= 0:                     # an unbounded plane: every pixel
            return 0, spec.height, 0, spec.width
        corners = [centre + s1 * half1 * edge1 + s2 * half2 * edge2
                   for s1, s2 in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
        cam = [(p - origin) @ rotation for p in corners]  # camera frame (z backwards)
        points = []
        for a, b in zip(cam, cam[1:] + cam[:1]):           # the polygon clipped to depth >= near
            da, db = -a[2], -b[2]
            if da >= _NEAR_M:
                points.append(a)
            if (da - _NEAR_M) * (db - _NEAR_M) < 0:
                s = (_NEAR_M - da) / (db - da)
                points.append(a + s * (b - a))
        return self._image_window(np.array(points).reshape(-1, 3))

    def _box_window(self, corners, rotation, origin):
        """``(v0, v1, u0, u1)``: the image rectangle of a box's corners (8, 3), world (its part
        at least ``_NEAR_M`` in front of the camera), or None."""
        cam = (corners - origin) @ rotation
        depth = -cam[:, 2]
        da, db = depth[_EDGES[:, 0]], depth[_EDGES[:, 1]]
        crossing = (da - _NEAR_M) * (db - _NEAR_M) < 0
        s = np.where(crossing, (_NEAR_M - da) / np.where(crossing, db - da, 1.0), 0.0)
        a, b = cam[_EDGES[:, 0]], cam[_EDGES[:, 1]]
        points = np.concatenate([cam[depth >= _NEAR_M], (a + s[:, None] * (b - a))[crossing]])
        return self._image_window(points)

    def _image_window(self, points):
        """``(v0, v1, u0, u1)``: the image rectangle, a pixel wider on each side, of camera-frame
        points (k, 3) at least ``_NEAR_M`` in front of the camera, or None (none, or all
        outside the image)."""
        if len(points) == 0:
            return None
        spec = self.spec
        d = -points[:, 2]
        u = spec.cx + spec.fx * points[:, 0] / d
        v = spec.cy - spec.fy * points[:, 1] / d
        u0, u1 = max(0, math.floor(u.min()) - 1), min(spec.width, math.ceil(u.max()) + 2)
        v0, v1 = max(0, math.floor(v.min()) - 1), min(spec.height, math.ceil(v.max()) + 2)
        if u0 >= u1 or v0 >= v1:
            return None
        return v0, v1, u0, u1

    def _cast_cylinder(self, c, pos, mat, size, rotation, origin, best, label, with_normals):
        """MuJoCo's ``ray_cylinder`` over the rays of the cylinder's window; updates ``best``
        and ``label`` in place; returns ``(window mask (H, W), world normals (n, 3))`` of
        the rays it hit, or None."""
        from sim.render import _rotate_rows

        window = self._box_window(self._cylinder_corners[c], rotation, origin)
        if window is None:
            return None
        v0, v1, u0, u1 = window
        shape = (v1 - v0, u1 - u0)
        vec = _rotate_rows(self._unit_rays[v0:v1, u0:u1].reshape(-1, 3), rotation)
        # ray_map: the origin and the directions in the cylinder's frame
        dif = origin - pos
        lp = [mat[0, i] * dif[0] + mat[1, i] * dif[1] + mat[2, i] * dif[2] for i in range(3)]
        lv = [mat[0, i] * vec[:, 0] + mat[1, i] * vec[:, 1] + mat[2, i] * vec[:, 2]
              for i in range(3)]
        radius, half = size
        x = np.full(lv[0].shape, -1.0)
        kind = np.zeros(lv[0].shape, dtype=np.int8)          # -1 bottom, 0 round, 1 top
        flat = np.abs(lv[2]) > _MINVAL
        for side in (-1, 1):
            sol = (side * half - lp[2]) / lv[2]
            p0 = lp[0] + sol * lv[0]
            p1 = lp[1] + sol * lv[1]
            ok = flat & (sol >= 0) & (p0 * p0 + p1 * p1 <= radius * radius)
            ok &= (x < 0) | (sol < x)
            x = np.where(ok, sol, x)
            kind = np.where(ok, side, kind)
        qa = lv[0] * lv[0] + lv[1] * lv[1]
        qb = lv[0] * lp[0] + lv[1] * lp[1]
        qc = lp[0] * lp[0] + lp[1] * lp[1] - radius * radius
        det = qb * qb - qa * qc
        real = (det >= 0) & (qa >= _MINVAL)
        root = np.sqrt(np.where(real, det, 0.0))
        x0, x1 = (-qb - root) / qa, (-qb + root) / qa
        sol = np.where(x0 >= 0, x0, np.where(x1 >= 0, x1, -1.0))
        ok = real & (sol >= 0) & (np.abs(lp[2] + sol * lv[2]) <= half)
        ok &= (x < 0) | (sol < x)
        x = np.where(ok, sol, x)
        kind = np.where(ok, 0, kind)
        along = x / self._ray_length[v0:v1, u0:u1].reshape(-1)
        best_window = best[v0:v1, u0:u1].reshape(-1)
        hit = (x >= 0) & (along < best_window)
        if not hit.any():
            return None
        best[v0:v1, u0:u1] = np.where(hit, along, best_window).reshape(shape)
        label_window = label[v0:v1, u0:u1]
        label_window[hit.reshape(shape)] = len(self._faces) + c
        if not with_normals:
            return None
        where = np.zeros(best.shape, dtype=bool)
        where[v0:v1, u0:u1] = hit.reshape(shape)
        xs, k = x[hit], kind[hit]
        local = np.zeros((xs.size, 3))
        local[:, 0] = lp[0] + lv[0][hit] * xs
        local[:, 1] = lp[1] + lv[1][hit] * xs
        norm = np.sqrt(local[:, 0] * local[:, 0] + local[:, 1] * local[:, 1])
        local[:, 0] *= 1.0 / norm
        local[:, 1] *= 1.0 / norm
        caps = k != 0
        local[caps] = 0.0
        local[caps, 2] = k[caps]
        world = np.empty_like(local)
        for r in range(3):
            world[:, r] = (mat[r, 0] * local[:, 0] + mat[r, 1] * local[:, 1]) + mat[r, 2] * local[:, 2]
        return where, world
