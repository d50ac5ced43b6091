"""A scene's floor plan as a MuJoCo world (MJCF XML).

Everything is a static geom of the world body: the floor plane at z = 0, one box per outline
edge for the walls, one box per obstacle. Walls are built *outside* the outline, so the outline
is exactly the edge of the floor that a sensor inside the room can see.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from scenes.model import Scene

__all__ = ["scene_to_mjcf"]

_FLOOR_RGBA = "0.55 0.55 0.55 1"
_WALL_RGBA = "0.85 0.82 0.75 1"
_OBSTACLE_RGBA = "0.55 0.35 0.2 1"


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
        and box obstacles; metres, world frame (z up, floor at z = 0).

    Returns
    -------
    xml : str
        MJCF with static geoms named ``floor``, ``wall_<i>`` (the wall on the outline edge
        from point ``i`` to point ``i + 1`` of the counter-clockwise outline) and
        ``obstacle_<i>`` (``scene.obstacles[i]``).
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
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", pos=_fmt(*outline.mean(axis=0), 2 * scene.wall_height_m),
                  dir="0 0 -1", directional="true")

    # A finite plane (MuJoCo's ray test honours its half-sizes) reaching past the walls.
    low, high = outline.min(axis=0), outline.max(axis=0)
    centre, half = (low + high) / 2, (high - low) / 2 + scene.wall_thickness_m + 1.0
    ET.SubElement(world, "geom", name="floor", type="plane", pos=_fmt(*centre, 0.0),
                  size=_fmt(*half, 0.1), rgba=_FLOOR_RGBA)

    for i, (x, y, yaw_deg, half_size) in enumerate(_wall_boxes(outline, scene)):
        ET.SubElement(world, "geom", name=f"wall_{i}", type="box",
                      pos=_fmt(x, y, scene.wall_height_m / 2), euler=_fmt(0, 0, yaw_deg),
                      size=_fmt(*half_size), rgba=_WALL_RGBA)

    for i, obstacle in enumerate(scene.obstacles):
        if min(obstacle.size) <= 0 or obstacle.height_m <= 0:
            raise ValueError(f"scene.obstacles[{i}] ({obstacle.name!r}) must have a positive "
                             f"size and height_m, got {obstacle.size!r}, {obstacle.height_m!r}")
        ET.SubElement(world, "geom", name=f"obstacle_{i}", type="box",
                      pos=_fmt(*obstacle.center, obstacle.height_m / 2),
                      euler=_fmt(0, 0, obstacle.yaw_deg),
                      size=_fmt(obstacle.size[0] / 2, obstacle.size[1] / 2, obstacle.height_m / 2),
                      rgba=_OBSTACLE_RGBA)

    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def _wall_boxes(outline: np.ndarray, scene: Scene):
    """Centre (x, y), yaw (degrees) and half-sizes of the wall box on each outline edge.

    The box lies on the outer side of its edge. At a convex corner both boxes are lengthened by
    the thickness so they overlap and leave no crack for a ray to slip through; at a reflex
    corner lengthening would poke into the room, and the boxes overlap already.
    """
    t, h = scene.wall_thickness_m, scene.wall_height_m
    n = len(outline)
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
        centre = ((start + end) / 2 + outward * t / 2
                  + direction * (extend_end - extend_start) / 2)
        half = ((length + extend_start + extend_end) / 2, t / 2, h / 2)
        yaw_deg = math.degrees(math.atan2(direction[1], direction[0]))
        yield float(centre[0]), float(centre[1]), yaw_deg, half


def _cross(u: np.ndarray, v: np.ndarray) -> float:
    return float(u[0] * v[1] - u[1] * v[0])
