"""The exact observed floor of a frame, tested point by point (the environment's IoU truth).

:func:`scenes.ground_truth.observed_floor` builds the floor one frame sees as a polygon,
``view_footprint ∩ free_floor − shadows − wall_shadows``, with shapely unions and differences
of every occluder's shadow (4-6 ms a frame in the office). The environment only needs to know
which of its map cells' centres lie in it, and only for the cells no earlier frame has seen, so
:class:`ObservedFloorTest` answers that per point without building any polygon:

- in the view footprint: the point is inside the convex polygon
  :func:`scenes.ground_truth.view_footprint` (its edges as half-planes);
- free floor: the caller's own test (``shapely.contains_xy`` of the free floor, done once per
  episode);
- not in a shadow: the shadow of an upright convex prism between heights ``z0`` and ``z1``
  seen from the optical centre ``(c, h)`` (:func:`scenes.ground_truth.prism_shadow`) is the set
  of floor points ``P`` whose sight line to the centre passes through the prism: at the
  fraction ``s`` of the way from ``c`` to ``P`` (horizontally) the line is at height
  ``h (1 - s)``, so ``P`` is hidden when the segment ``c + s (P - c)`` lies in the prism's
  footprint for some ``s`` in ``[1 - z1 / h, 1 - z0 / h] ∩ [0, 1]``. For a convex footprint
  (the convex hull of the piece, as ``prism_shadow`` takes it) the ``s`` inside it form one
  interval, clipped edge by edge (Cyrus-Beck); all occluders' edges are clipped in one array
  operation. The prisms are the same as ``observed_floor``'s: every obstacle's convex pieces
  (:func:`scenes.geometry.convex_pieces`) between ``z0_m`` and ``height_m``, and every wall
  block (:func:`scenes.geometry.wall_blocks`).

The two agree except for points within rounding of a boundary (the polygon's vertices are
rounded intersections); on the 20 fixed office episodes at 160x120 the cells are the same
(``tests/test_env_observed_truth.py`` checks episodes against ``observed_floor``).
"""

from __future__ import annotations

import numpy as np
import shapely

from kinect_model.spec import KinectSpec
from scenes.geometry import convex_pieces, wall_blocks
from scenes.ground_truth import view_footprint
from scenes.model import Pose, Scene

__all__ = ["ObservedFloorTest"]


def _ccw_hull(points) -> np.ndarray:
    """The convex hull's vertices ``(n, 2)`` of ``points``, counter-clockwise, not closed."""
    hull = shapely.MultiPoint(np.asarray(points, dtype=float).reshape(-1, 2)).convex_hull
    xy = np.asarray(shapely.get_coordinates(hull))
    if len(xy) > 1 and np.allclose(xy[0], xy[-1]):
        xy = xy[:-1]
    x, y = xy[:, 0], xy[:, 1]
    if np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) < 0:   # twice the signed area
        xy = xy[::-1]
    return xy


def _half_planes(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward normals ``(n, 2)`` and offsets ``(n,)`` of a counter-clockwise convex polygon:
    inside is ``normal . x <= offset`` for every edge."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    return normals, np.einsum("ij,ij->i", normals, vertices)


class ObservedFloorTest:
    """Which floor points one frame sees, by the rules of
    :func:`scenes.ground_truth.observed_floor` (the free-floor test left to the caller).

    Parameters
    ----------
    scene : Scene
    spec : KinectSpec
    """

    def __init__(self, scene: Scene, spec: KinectSpec) -> None:
        self.scene, self.spec = scene, spec
        pieces = []                                   # (hull vertices, z0, z1)
        for obstacle in scene.obstacles:
            for piece in convex_pieces(obstacle.footprint()):
                corners = np.asarray(piece.exterior.coords)[:-1]
                pieces.append((_ccw_hull(corners), float(obstacle.z0_m),
                               float(obstacle.height_m)))
        for block in wall_blocks(scene):
            pieces.append((_ccw_hull(block.footprint_xy()), float(block.z0), float(block.z1)))
        pieces = [p for p in pieces if len(p[0]) >= 3]
        self._z = np.array([(p[1], p[2]) for p in pieces], dtype=float).reshape(-1, 2)
        planes = [_half_planes(p[0]) for p in pieces]
        # all pieces' vertices and edges stacked, with the piece each belongs to
        self._counts = np.array([len(p[0]) for p in pieces], dtype=np.int64)
        self._starts = np.concatenate([[0], np.cumsum(self._counts)[:-1]]).astype(np.int64)
        self._vertex_xy = np.vstack([p[0] for p in pieces]) if pieces else np.zeros((0, 2))
        self._edge_piece = np.repeat(np.arange(len(pieces)), self._counts)
        self._normals = np.vstack([n for n, _ in planes]) if pieces else np.zeros((0, 2))
        self._offsets = np.concatenate([b for _, b in planes]) if pieces else np.zeros(0)
        # bounding circles (centre, radius) for the reach test
        self._centres = np.array([p[0].mean(axis=0) for p in pieces]).reshape(-1, 2)
        self._radii = np.array([np.sqrt(((p[0] - p[0].mean(axis=0)) ** 2).sum(axis=1)).max()
                                for p in pieces])

    def footprint(self, pose: Pose):
        """The frame's view footprint (a convex shapely Polygon, possibly empty)."""
        return view_footprint(pose, self.spec)

    def seen(self, pose: Pose, footprint, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Whether each floor point ``(x, y)`` (world metres, (k,) each) is in the frame's
        view ``footprint`` (from :meth:`footprint`) and hidden by no prism.

        Returns
        -------
        (k,) bool
        """
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if footprint.is_empty or x.size == 0:
            return np.zeros(x.shape, dtype=bool)
        # inside the convex footprint (view_footprint is counter-clockwise)
        vertices = np.asarray(footprint.exterior.coords)[:-1]
        normals, offsets = _half_planes(vertices)
        inside = np.all(np.outer(x, normals[:, 0]) + np.outer(y, normals[:, 1]) < offsets,
                        axis=1)
        index = np.flatnonzero(inside)
        if index.size == 0 or len(self._z) == 0:
            return inside
        px, py = x[index], y[index]
        c = np.array([pose.x, pose.y], dtype=float)
        h = float(pose.height_m)
        dx, dy = px - c[0], py - c[1]
        reach = float(np.sqrt((dx * dx + dy * dy).max()))
        # the prisms that can cut a sight line: their bottom below the sensor, their bounding
        # circle within reach, and not wholly beyond one of the two lines through c that bound
        # the footprint's wedge (a sight line from c to a footprint point stays inside it)
        use = self._z[:, 0] < h
        use &= np.sqrt(((self._centres - c) ** 2).sum(axis=1)) - self._radii <= reach
        rel = self._vertex_xy - c
        for w in self._wedge_normals(c, vertices):
            beyond = (rel @ w > 0).astype(np.int8)
            use &= np.minimum.reduceat(beyond, self._starts) == 0
        hidden = np.zeros(index.size, dtype=bool)
        if use.any():
            edges = use[self._edge_piece]
            normals_all = self._normals[edges]                        # (E, 2)
            r = self._offsets[edges] - normals_all @ c                # (E,)
            counts = self._counts[use]
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            q = np.outer(dx, normals_all[:, 0]) + np.outer(dy, normals_all[:, 1])   # (k, E)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = r / q
            lower = np.where(q < 0, ratio, -np.inf)
            upper = np.where(q > 0, ratio, np.inf)
            # a sight line parallel to an edge and outside its half-plane misses the prism
            lower[(q == 0) & (r < 0)] = np.inf
            enter = np.maximum.reduceat(lower, starts, axis=1)        # (k, pieces)
            leave = np.minimum.reduceat(upper, starts, axis=1)
            z = self._z[use]
            s_low = np.maximum(1.0 - z[:, 1] / h, 0.0)
            s_high = np.minimum(1.0 - z[:, 0] / h, 1.0)
            np.maximum(enter, s_low, out=enter)
            np.minimum(leave, s_high, out=leave)
            hidden = np.any(enter <= leave, axis=1)
        inside[index[hidden]] = False
        return inside

    @staticmethod
    def _wedge_normals(c: np.ndarray, vertices: np.ndarray) -> list[np.ndarray]:
        """Normals of the two lines through ``c`` that bound the convex polygon (which does
        not hold ``c``), each pointing away from it; [] when ``c`` is inside it."""
        rel = vertices - c
        angles = np.arctan2(rel[:, 1], rel[:, 0])
        mid = np.arctan2(rel[:, 1].mean(), rel[:, 0].mean())
        spread = (angles - mid + np.pi) % (2 * np.pi) - np.pi
        if np.ptp(spread) >= np.pi - 1e-9:
            return []
        lo, hi = rel[int(np.argmin(spread))], rel[int(np.argmax(spread))]
        # outward: the side away from the polygon (the mean direction is inside)
        out = []
        for edge, sign in ((lo, 1.0), (hi, -1.0)):
            normal = sign * np.array([edge[1], -edge[0]])
            out.append(normal)
        return out
