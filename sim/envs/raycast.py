"""The navigation robot's depth camera: exact ray casts of planes, boxes and upright cylinders.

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
