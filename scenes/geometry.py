"""The solid geometry of a floor plan, shared by the MuJoCo model and the ground truth.

Walls are decomposed here, once, into upright boxes (:class:`Block`): the walls on the outline
(outside it, so the outline is exactly the floor's edge) and the pieces of every interior wall
around its openings, plus a lintel above each opening lower than the wall. ``sim.mjcf`` turns the
blocks into box geoms and ``scenes.ground_truth`` casts their shadows, so what is rendered and
what is counted are the same solids.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon

from scenes.model import InteriorWall, Scene

__all__ = ["Block", "outline_wall_blocks", "interior_wall_blocks", "interior_wall_pieces",
           "wall_blocks",
           "convex_pieces", "standing_wall_footprints"]


@dataclass(frozen=True)
class Block:
    """An upright box between heights ``z0`` and ``z1``.

    Parameters
    ----------
    name : str
        The geom name in the MuJoCo model (``wall_<i>``, ``inner_<j>_<k>``).
    center : (2,) float, metres
        Centre of the footprint, world frame.
    size : (2,) float, metres
        Full extents along the block's own x (``yaw_deg``) and y axes.
    yaw_deg : float
    z0, z1 : float, metres
        Bottom and top (``z0 = 0``: standing on the floor; a lintel has ``z0 > 0``).
    """

    name: str
    center: tuple[float, float]
    size: tuple[float, float]
    yaw_deg: float
    z0: float
    z1: float

    def footprint_xy(self) -> np.ndarray:
        """Corners of the footprint, (4, 2) float, counter-clockwise, world metres."""
        hx, hy = self.size[0] / 2.0, self.size[1] / 2.0
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        return local @ np.array([[c, -s], [s, c]]).T + np.asarray(self.center, dtype=float)

    def footprint(self) -> Polygon:
        return Polygon(self.footprint_xy())


def _cross(u: np.ndarray, v: np.ndarray) -> float:
    return float(u[0] * v[1] - u[1] * v[0])


def outline_wall_blocks(scene: Scene) -> list[Block]:
    """One wall block on the outer side of every outline edge, ``wall_<i>``.

    Edge ``i`` runs from point ``i`` to point ``i + 1`` of the counter-clockwise outline. At a
    convex corner both blocks are lengthened by the thickness so they overlap and leave no crack
    for a ray to slip through; at a reflex corner lengthening would poke into the room, and the
    blocks overlap already.

    An edge with openings (``scene.outline_openings``) is split like an interior wall: pieces
    ``wall_<i>_<k>`` around the gaps (the first and last keep the corner lengthening) and a
    lintel above every gap lower than the wall.

    Returns
    -------
    list of Block
        One block per edge without openings, from the floor to ``scene.wall_height_m``.
    """
    outline = np.asarray(scene.outline, dtype=np.float64)
    x, y = outline[:, 0], outline[:, 1]
    if 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:
        outline = outline[::-1]
    t, h = float(scene.wall_thickness_m), float(scene.wall_height_m)
    n = len(outline)
    openings: dict[int, list] = {}
    for opening in scene.outline_openings:
        openings.setdefault(int(opening.edge), []).append(opening)
    blocks = []
    for i in range(n):
        prev_pt, start, end, next_pt = (outline[(i - 1) % n], outline[i], outline[(i + 1) % n],
                                        outline[(i + 2) % n])
        edge = end - start
        length = float(np.hypot(*edge))
        if length == 0:
            raise ValueError(f"scene.outline has a repeated point at index {i}")
        direction = edge / length
        outward = np.array([direction[1], -direction[0]])   # right of a CCW edge
        extend_start = t if _cross(start - prev_pt, edge) > 0 else 0.0
        extend_end = t if _cross(edge, next_pt - end) > 0 else 0.0
        yaw_deg = math.degrees(math.atan2(direction[1], direction[0]))
        if i not in openings:
            centre = ((start + end) / 2 + outward * t / 2
                      + direction * (extend_end - extend_start) / 2)
            blocks.append(Block(f"wall_{i}", (float(centre[0]), float(centre[1])),
                                (length + extend_start + extend_end, t), yaw_deg, 0.0, h))
            continue
        # An edge with openings: pieces along it (from -extend_start to length + extend_end)
        # around the gaps, and a lintel above every gap lower than the wall.
        spans = _spans(openings[i], -extend_start, length + extend_end, h)
        for k, (a, b, z0, z1) in enumerate(spans):
            centre = start + direction * (a + b) / 2 + outward * t / 2
            blocks.append(Block(f"wall_{i}_{k}", (float(centre[0]), float(centre[1])),
                                (b - a, t), yaw_deg, float(z0), float(z1)))
    return blocks


def _spans(openings, begin: float, stop: float, height: float) -> list[tuple]:
    """Along-from, along-to, z0, z1 of the pieces of a wall between ``begin`` and ``stop``
    around its ``openings`` (each with ``offset_m``, ``width_m``, ``height_m``)."""
    spans: list[tuple[float, float, float, float]] = []
    cursor = begin
    for opening in sorted(openings, key=lambda o: o.offset_m):
        a, b = opening.offset_m, opening.offset_m + opening.width_m
        if a > cursor:
            spans.append((cursor, a, 0.0, height))
        if opening.height_m < height:
            spans.append((a, b, opening.height_m, height))
        cursor = b
    if cursor < stop:
        spans.append((cursor, stop, 0.0, height))
    return spans


def interior_wall_blocks(scene: Scene) -> list[Block]:
    """The pieces of every interior wall: full-height blocks around the openings and lintels.

    Wall ``j`` (``scene.walls[j]``) gives blocks ``inner_<j>_<k>``, ``k`` counting along the
    wall: a piece from the floor to the wall's height before, between and after its openings,
    and above every opening lower than the wall a lintel from the opening's height to the top.

    Returns
    -------
    list of Block
    """
    blocks = []
    for j, wall in enumerate(scene.walls):
        height = scene.wall_height_of(wall)
        blocks += interior_wall_pieces(wall, height, f"inner_{j}")
    return blocks


def interior_wall_pieces(wall: InteriorWall, height: float, prefix: str) -> list[Block]:
    """The blocks of one interior wall ``height`` high, named ``<prefix>_<k>`` along it."""
    d = wall.direction
    s = np.asarray(wall.start, dtype=float)
    yaw = math.degrees(math.atan2(d[1], d[0]))
    spans = _spans(wall.openings, 0.0, wall.length_m, height)
    blocks = []
    for k, (a, b, z0, z1) in enumerate(spans):
        centre = s + d * (a + b) / 2.0
        blocks.append(Block(f"{prefix}_{k}", (float(centre[0]), float(centre[1])),
                            (b - a, float(wall.thickness_m)), yaw, float(z0), float(z1)))
    return blocks


def wall_blocks(scene: Scene) -> list[Block]:
    """Every wall block of a scene: the outline's, then the interior walls'."""
    return outline_wall_blocks(scene) + interior_wall_blocks(scene)


def standing_wall_footprints(scene: Scene) -> list[Polygon]:
    """Footprints of the interior wall pieces that stand on the floor (not the lintels)."""
    return [b.footprint() for b in interior_wall_blocks(scene) if b.z0 == 0.0]


def convex_pieces(polygon: Polygon) -> list[Polygon]:
    """A polygon as convex pieces whose union is the polygon.

    A convex polygon is returned as is; any other is split into its constrained Delaunay
    triangles (shapely/GEOS).

    Parameters
    ----------
    polygon : Polygon
        Simple, without holes.

    Returns
    -------
    list of Polygon
    """
    if not isinstance(polygon, Polygon):
        raise TypeError(f"polygon must be a shapely Polygon, got {type(polygon).__name__}")
    hull = polygon.convex_hull
    if hull.area - polygon.area <= 1e-12 * max(hull.area, 1.0):
        return [polygon]
    triangles = shapely.constrained_delaunay_triangles(polygon)
    return [t for t in triangles.geoms if t.area > 0.0]
