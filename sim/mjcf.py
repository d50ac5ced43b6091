"""A scene's floor plan as a MuJoCo world (MJCF XML).

Everything is a static geom of the world body: the floor plane at z = 0, one box per outline
edge for the walls (built *outside* the outline, so the outline is exactly the edge of the floor
that a sensor inside the room can see), one geom per obstacle (a box, a cylinder, or a mesh for
an extruded polygon, each from its ``z0_m`` to its ``height_m``) and one box per piece of an
interior wall (the pieces beside and between its openings, and the lintel above each opening
lower than the wall). The wall boxes come from :mod:`scenes.geometry`, the same solids the
ground truth casts shadows of.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from scenes.geometry import Block, interior_wall_blocks, outline_wall_blocks
from scenes.model import BoxObstacle, CylinderObstacle, PolygonObstacle, Scene

__all__ = ["scene_to_mjcf", "prism_mesh"]

_FLOOR_RGBA = "0.55 0.55 0.55 1"
_WALL_RGBA = "0.85 0.82 0.75 1"
_INNER_WALL_RGBA = "0.8 0.78 0.7 1"
_OBSTACLE_RGBA = "0.55 0.35 0.2 1"
#: Thickness of the floor slab of a scene with outline openings (its top is the floor, z = 0).
FLOOR_SLAB_M = 0.05


def _fmt(*values: float) -> str:
    return " ".join(f"{v:.9g}" for v in values)


def _counter_clockwise(outline: np.ndarray) -> np.ndarray:
    x, y = outline[:, 0], outline[:, 1]
    signed_area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return outline if signed_area > 0 else outline[::-1]


def scene_to_mjcf(scene: Scene) -> str:
    """Build the MJCF model of a scene.

    Parameters
    ----------
    scene : Scene
        Its outline (counter-clockwise; a clockwise one is reversed), wall height and thickness,
        interior walls and obstacles; metres, world frame (z up, floor at z = 0).

    Returns
    -------
    xml : str
        MJCF with static geoms named ``floor`` (a plane reaching past the walls; with outline
        openings a slab mesh of the outline, so nothing beyond an opening is floor),
        ``wall_<i>`` (``wall_<i>_<k>`` for the pieces of an edge with openings) (the wall on the outline edge
        from point ``i`` to point ``i + 1`` of the counter-clockwise outline),
        ``obstacle_<i>`` (``scene.obstacles[i]``: a box, a cylinder or a mesh) and
        ``inner_<j>_<k>`` (piece ``k`` of ``scene.walls[j]``, see
        :func:`scenes.geometry.interior_wall_blocks`).
    """
    outline = np.asarray(scene.outline, dtype=np.float64)
    if outline.ndim != 2 or outline.shape[1] != 2 or len(outline) < 3:
        raise ValueError(f"scene.outline must be at least 3 (x, y) points, got shape "
                         f"{outline.shape}")
    if scene.wall_height_m <= 0 or scene.wall_thickness_m <= 0:
        raise ValueError("scene.wall_height_m and scene.wall_thickness_m must be > 0, got "
                         f"{scene.wall_height_m!r} and {scene.wall_thickness_m!r}")
    outline = _counter_clockwise(outline)

    root = ET.Element("mujoco", model=scene.name)
    ET.SubElement(root, "compiler", angle="degree")
    ET.SubElement(root, "option", gravity="0 0 0")
    asset = ET.SubElement(root, "asset")
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", pos=_fmt(*outline.mean(axis=0), 2 * scene.wall_height_m),
                  dir="0 0 -1", directional="true")

    if scene.outline_openings:
        # The scene ends at an outline opening: the floor is the outline itself, a slab
        # FLOOR_SLAB_M thick whose top is z = 0 (a mesh: MuJoCo ray-casts its own faces).
        vertices, faces = prism_mesh(Polygon(outline), 0.0, z0=-FLOOR_SLAB_M)
        ET.SubElement(asset, "mesh", name="floor_mesh",
                      vertex=" ".join(_fmt(*v) for v in vertices),
                      face=" ".join(f"{a} {b} {c}" for a, b, c in faces))
        ET.SubElement(world, "geom", name="floor", type="mesh", mesh="floor_mesh",
                      rgba=_FLOOR_RGBA)
    else:
        # A finite plane (MuJoCo's ray test honours its half-sizes) reaching past the walls.
        low, high = outline.min(axis=0), outline.max(axis=0)
        centre, half = (low + high) / 2, (high - low) / 2 + scene.wall_thickness_m + 1.0
        ET.SubElement(world, "geom", name="floor", type="plane", pos=_fmt(*centre, 0.0),
                      size=_fmt(*half, 0.1), rgba=_FLOOR_RGBA)

    for block in outline_wall_blocks(scene):
        _block_geom(world, block, _WALL_RGBA)

    for i, obstacle in enumerate(scene.obstacles):
        _obstacle_geom(world, asset, obstacle, i)

    for block in interior_wall_blocks(scene):
        _block_geom(world, block, _INNER_WALL_RGBA)

    if len(asset) == 0:
        root.remove(asset)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def _block_geom(world: ET.Element, block: Block, rgba: str) -> None:
    ET.SubElement(world, "geom", name=block.name, type="box",
                  pos=_fmt(*block.center, (block.z0 + block.z1) / 2),
                  euler=_fmt(0, 0, block.yaw_deg),
                  size=_fmt(block.size[0] / 2, block.size[1] / 2, (block.z1 - block.z0) / 2),
                  rgba=rgba)


def _obstacle_geom(world: ET.Element, asset: ET.Element, obstacle, i: int) -> None:
    name = f"obstacle_{i}"
    if not isinstance(obstacle, (BoxObstacle, CylinderObstacle, PolygonObstacle)):
        raise TypeError(f"scene.obstacles[{i}] must be a BoxObstacle, CylinderObstacle or "
                        f"PolygonObstacle, got {type(obstacle).__name__}")
    z0 = float(obstacle.z0_m)
    if not 0.0 <= z0 < obstacle.height_m:
        raise ValueError(f"scene.obstacles[{i}] ({obstacle.name!r}) must have 0 <= z0_m < "
                         f"height_m, got z0_m={obstacle.z0_m!r}, height_m={obstacle.height_m!r}")
    zc, hz = (z0 + obstacle.height_m) / 2, (obstacle.height_m - z0) / 2
    if isinstance(obstacle, BoxObstacle):
        if min(obstacle.size) <= 0:
            raise ValueError(f"scene.obstacles[{i}] ({obstacle.name!r}) must have a positive "
                             f"size, got {obstacle.size!r}")
        ET.SubElement(world, "geom", name=name, type="box",
                      pos=_fmt(*obstacle.center, zc),
                      euler=_fmt(0, 0, obstacle.yaw_deg),
                      size=_fmt(obstacle.size[0] / 2, obstacle.size[1] / 2, hz),
                      rgba=_OBSTACLE_RGBA)
    elif isinstance(obstacle, CylinderObstacle):
        if obstacle.radius_m <= 0:
            raise ValueError(f"scene.obstacles[{i}] ({obstacle.name!r}) must have a positive "
                             f"radius_m, got {obstacle.radius_m!r}")
        ET.SubElement(world, "geom", name=name, type="cylinder",
                      pos=_fmt(*obstacle.center, zc),
                      size=_fmt(obstacle.radius_m, hz), rgba=_OBSTACLE_RGBA)
    else:  # PolygonObstacle
        vertices, faces = prism_mesh(obstacle.footprint(), obstacle.height_m, z0=z0)
        ET.SubElement(asset, "mesh", name=f"{name}_mesh",
                      vertex=" ".join(_fmt(*v) for v in vertices),
                      face=" ".join(f"{a} {b} {c}" for a, b, c in faces))
        ET.SubElement(world, "geom", name=name, type="mesh", mesh=f"{name}_mesh",
                      rgba=_OBSTACLE_RGBA)


def prism_mesh(footprint: Polygon, height: float, *,
               z0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A closed triangle mesh of a polygon extruded from ``z0`` to ``height``.

    The caps are the footprint's constrained Delaunay triangles (so non-convex footprints are
    exact: MuJoCo ray-casts a mesh's own faces); every face is wound counter-clockwise seen
    from outside.

    Parameters
    ----------
    footprint : Polygon
        Simple, without holes, world metres.
    height : float, metres
        The top, above ``z0``.
    z0 : float, metres
        The bottom (0: on the floor).

    Returns
    -------
    vertices : (2n, 3) float
        The footprint's ``n`` vertices at ``z0``, then the same at ``height``.
    faces : (m, 3) int
        Vertex indices.
    """
    footprint = orient(footprint, sign=1.0)
    ring = np.asarray(footprint.exterior.coords)[:-1]
    n = len(ring)
    vertices = np.vstack([np.column_stack([ring, np.full(n, float(z0))]),
                          np.column_stack([ring, np.full(n, float(height))])])
    index = {tuple(p): k for k, p in enumerate(ring.tolist())}
    faces = []
    for triangle in shapely.constrained_delaunay_triangles(footprint).geoms:
        tri = orient(triangle, sign=1.0)
        a, b, c = (index[tuple(p)] for p in np.asarray(tri.exterior.coords)[:3].tolist())
        faces.append((a + n, b + n, c + n))     # top: counter-clockwise from above
        faces.append((a, c, b))                 # bottom: reversed
    for i in range(n):
        j = (i + 1) % n
        faces.append((i, j, j + n))             # side: outward for a CCW ring
        faces.append((i, j + n, i + n))
    return vertices, np.asarray(faces, dtype=np.int64)

