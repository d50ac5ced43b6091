"""The exact ground-truth floor of a scene, and the part of it a sensor pose observes (shapely 2).

All polygons are in the world frame (x, y on the floor, metres). The observed floor of a frame is

    observed_floor = view_footprint(pose, spec) ∩ free_floor(scene)
                     − shadows(scene, pose) − wall_shadows(scene, pose)

- ``free_floor``: the room outline minus the footprints of the obstacles and of the interior
  wall pieces that stand on the floor (the floor under a door opening is free, and so is the
  floor under an obstacle that does not reach down to it: a table top, a shelf board, an
  overhang, ``z0_m > 0``; a table's legs, a threshold or a low step stand on it and are not
  floor).
- A shadow is the central projection, from the sensor's optical centre, of a solid onto the
  floor: for an upright convex prism between heights ``z0 < h`` and ``z1`` (``h`` the sensor
  height) it is the convex hull of its footprint corners projected from ``z0`` and from ``z1``
  (a point at height ``z`` lands at ``c + (p - c) h / (h - z)``, ``c`` the sensor's floor
  position); where ``z1 >= h`` the shadow is unbounded and is drawn out to
  :data:`FAR_SHADOW_M` (every point of the hull's far side is at least that far from the sensor).
  A prism with ``z0 >= h`` (a lintel or a shelf above the sensor) hides no floor. Every
  obstacle is such a prism between its ``z0_m`` and ``height_m``, so a table top hides the
  floor behind and under it only where the sensor's rays pass through it. Non-convex
  footprints (extruded polygons) are cut into convex pieces whose shadows are united.
- Every wall occludes: the outline's walls (so floor behind a re-entrant corner of an L-shaped
  room is hidden), the interior walls' pieces and the lintels above openings lower than the
  sensor. The solids are the blocks of :mod:`scenes.geometry`, the same ones ``sim.mjcf``
  renders. Beyond an opening in an outline wall there is no floor (the scene ends there), so
  nothing outside the outline is counted.

Limitations (deliberate):

- A cylinder's footprint is the inscribed 64-gon (:data:`scenes.model.CYLINDER_SEGMENTS`): the
  ground truth can count a sliver of 0.12 % of the radius around it as floor, never the reverse.
- The floor is seen wherever the frustum and depth range allow: no grazing-angle or noise
  dropouts (those belong to the sensor model, not to the ground truth).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon, mapping, shape
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from kinect_model.errors import CaptureError
from kinect_model.spec import KinectSpec
from scenes.geometry import convex_pieces, standing_wall_footprints, wall_blocks
from scenes.model import (
    BoxObstacle,
    CylinderObstacle,
    PolygonObstacle,
    Pose,
    Scene,
    stands_on_floor,
)

__all__ = ["free_floor", "view_footprint", "prism_shadow", "box_shadow", "obstacle_shadow",
           "shadows", "wall_shadows", "observed_floor", "ground_truth_geojson",
           "load_ground_truth", "FAR_SHADOW_M"]

#: How far (metres from the sensor) the shadow of an obstacle at least as tall as the sensor
#: reaches; anything beyond a room's size works.
FAR_SHADOW_M = 100.0


# --------------------------------------------------------------------------------------------
# Checks and small helpers
# --------------------------------------------------------------------------------------------

def _check_scene(scene: object) -> Scene:
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a Scene, got {type(scene).__name__}")
    return scene


def _check_pose(pose: object, name: str = "pose") -> Pose:
    if not isinstance(pose, Pose):
        raise TypeError(f"{name} must be a Pose, got {type(pose).__name__}")
    values = (pose.x, pose.y, pose.yaw_deg, pose.height_m, pose.tilt_deg, pose.roll_deg)
    if not all(math.isfinite(float(v)) for v in values):
        raise ValueError(f"{name} must have finite coordinates, got {pose!r}")
    if pose.height_m <= 0.0:
        raise ValueError(f"{name}.height_m must be > 0 (above the floor), got {pose.height_m!r}")
    return pose


def _check_spec(spec: object) -> KinectSpec:
    if not isinstance(spec, KinectSpec):
        raise TypeError(f"spec must be a KinectSpec, got {type(spec).__name__}")
    return spec


def _polygonal(geometry: BaseGeometry) -> Polygon | MultiPolygon:
    """The areal part of a shapely result (drops the points and lines of touching shapes)."""
    if isinstance(geometry, (Polygon, MultiPolygon)):
        return geometry
    parts = [g for g in getattr(geometry, "geoms", []) if isinstance(g, (Polygon, MultiPolygon))]
    if not parts:
        return Polygon()
    merged = unary_union(parts)
    return merged if isinstance(merged, (Polygon, MultiPolygon)) else Polygon()


def _room(scene: Scene) -> Polygon:
    return Polygon(scene.outline)


# --------------------------------------------------------------------------------------------
# The free floor
# --------------------------------------------------------------------------------------------

def free_floor(scene: Scene) -> Polygon | MultiPolygon:
    """The navigable floor: the room outline minus the obstacles and the interior walls.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    Polygon or MultiPolygon
        World frame, metres; obstacles inside the room become holes (or notches where they
        touch a wall); interior walls cut the room, their door openings stay floor.
    """
    scene = _check_scene(scene)
    room = _room(scene)
    solids = [o.footprint() for o in scene.obstacles if stands_on_floor(o)]
    solids += standing_wall_footprints(scene)
    if not solids:
        return room
    return _polygonal(room.difference(unary_union(solids)))


# --------------------------------------------------------------------------------------------
# The view footprint: frustum ∩ floor plane
# --------------------------------------------------------------------------------------------

def _frustum_half_planes(pose: Pose, spec: KinectSpec) -> np.ndarray:
    """The view frustum restricted to the floor z = 0, as half-planes ``a.x + a.y + b <= 0``.

    Every frustum constraint is linear in the world point ``P``: with ``v = P - c`` (``c`` the
    optical centre) the camera coordinates are ``x = right.v``, ``y = up.v`` and the depth is
    ``d = forward.v``. On the floor ``P = (X, Y, 0)`` each constraint ``w.v + k <= 0`` becomes
    the half-plane ``w[0] X + w[1] Y + (k - w.c) <= 0``.

    Returns
    -------
    (6, 3) float
        Rows ``[a_x, a_y, b]``: near depth, far depth, right, left, top and bottom side planes.
    """
    rotation = pose.camera_to_world()
    right, up, forward = rotation[:, 0], rotation[:, 1], -rotation[:, 2]
    centre = pose.position
    tan_h = math.tan(math.radians(spec.hfov_deg) / 2.0)
    tan_v = math.tan(math.radians(spec.vfov_deg) / 2.0)
    constraints = [
        (-forward, spec.min_range_m),       # d >= min  ->  -d + min <= 0
        (forward, -spec.max_range_m),       # d <= max
        (right - tan_h * forward, 0.0),     # x <= tan_h d
        (-right - tan_h * forward, 0.0),    # -x <= tan_h d
        (up - tan_v * forward, 0.0),        # y <= tan_v d
        (-up - tan_v * forward, 0.0),       # -y <= tan_v d
    ]
    return np.array([[w[0], w[1], k - float(w @ centre)] for w, k in constraints])


def _clip_convex(vertices: np.ndarray, half_plane: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman: the part of a convex polygon where ``a.p + b <= 0``.

    Parameters
    ----------
    vertices : (n, 2) float
    half_plane : (3,) float, ``[a_x, a_y, b]``

    Returns
    -------
    (m, 2) float
        The clipped polygon's vertices in the same order (m may be 0).
    """
    if len(vertices) == 0:
        return vertices
    values = vertices @ half_plane[:2] + half_plane[2]
    out = []
    n = len(vertices)
    for i in range(n):
        j = (i + 1) % n
        p, q, vp, vq = vertices[i], vertices[j], values[i], values[j]
        if vp <= 0.0:
            out.append(p)
        if (vp < 0.0 < vq) or (vq < 0.0 < vp):
            t = vp / (vp - vq)
            out.append(p + t * (q - p))
    return np.array(out, dtype=float).reshape(-1, 2)


def view_footprint(pose: Pose, spec: KinectSpec) -> Polygon:
    """The floor region (z = 0) inside the camera's view frustum and depth range.

    The frustum is the pinhole camera of ``spec`` (its horizontal and vertical field of view)
    at the pose's optical centre, yaw and tilt, with the depth along the optical axis within
    ``[spec.min_range_m, spec.max_range_m]``. It is built as the intersection of six half-planes
    on the floor (four side planes, two depth planes), clipping a square that holds the whole
    frustum; so it is exact whatever the tilt, including an axis looking up (then the upper
    side plane never cuts the floor and the region is bounded by the far depth plane or is
    empty).

    Parameters
    ----------
    pose : Pose
        ``height_m > 0``.
    spec : KinectSpec

    Returns
    -------
    Polygon
        Convex, counter-clockwise, world frame, metres; empty if no floor is in view.

    Examples
    --------
    A level sensor at height ``h`` sees the floor from ``max(h / tan(vfov/2), min_range)`` to
    ``max_range`` ahead, a trapezoid of area ``tan(hfov/2) * (far**2 - near**2)``.
    """
    pose = _check_pose(pose)
    spec = _check_spec(spec)
    tan_h = math.tan(math.radians(spec.hfov_deg) / 2.0)
    tan_v = math.tan(math.radians(spec.vfov_deg) / 2.0)
    # Every frustum point lies within max_range * |(tan_h, tan_v, 1)| of the centre.
    half = spec.max_range_m * math.sqrt(1.0 + tan_h ** 2 + tan_v ** 2) * 1.01 + 1.0
    cx, cy = pose.x, pose.y
    polygon = np.array([[cx - half, cy - half], [cx + half, cy - half],
                        [cx + half, cy + half], [cx - half, cy + half]])
    for half_plane in _frustum_half_planes(pose, spec):
        polygon = _clip_convex(polygon, half_plane)
        if len(polygon) < 3:
            return Polygon()
    footprint = Polygon(polygon)
    if footprint.area <= 1e-12:
        return Polygon()
    return footprint  # clipping keeps the start square's counter-clockwise order


# --------------------------------------------------------------------------------------------
# Shadows of obstacles
# --------------------------------------------------------------------------------------------

def prism_shadow(footprint: Polygon | np.ndarray, z0: float, z1: float, pose: Pose) -> Polygon:
    """The floor hidden by an upright convex prism between heights ``z0`` and ``z1``.

    Parameters
    ----------
    footprint : Polygon or (n, 2) float
        Convex footprint, world metres.
    z0, z1 : float, metres
        Bottom and top of the prism, ``0 <= z0 < z1``.
    pose : Pose
        The sensor's optical centre casts the shadow.

    Returns
    -------
    Polygon
        Convex, world frame, metres; empty if ``z0 >= pose.height_m``. Where the top is at or
        above the sensor the shadow reaches at least :data:`FAR_SHADOW_M` from the sensor.
    """
    pose = _check_pose(pose)
    if not (0.0 <= z0 < z1):
        raise ValueError(f"need 0 <= z0 < z1, got z0={z0!r}, z1={z1!r}")
    h = pose.height_m
    if z0 >= h:
        return Polygon()
    if isinstance(footprint, Polygon):
        corners = np.asarray(footprint.exterior.coords)[:-1]
    else:
        corners = np.asarray(footprint, dtype=float).reshape(-1, 2)
    sensor = np.array([pose.x, pose.y])
    offsets = corners - sensor
    near = sensor + offsets * (h / (h - z0))
    if z1 < h:
        far = sensor + offsets * (h / (h - z1))
    else:
        # Scaling about the sensor by FAR / (distance to the footprint) puts the whole far side
        # of the hull at least FAR away (a radial push would bring a wide solid's chord closer).
        distance = shapely.distance(Polygon(corners), shapely.Point(sensor))
        far = sensor + offsets * max(FAR_SHADOW_M / max(distance, 1e-9), h / (h - z0))
    return shapely.MultiPoint(np.vstack([near, far])).convex_hull


def box_shadow(box: BoxObstacle, pose: Pose) -> Polygon:
    """The floor hidden by one box, seen from the sensor's optical centre.

    The box's projection from the centre onto z = 0 is the convex hull of its footprint and its
    top corners projected by similar triangles: a top corner at ``(x, y, t)`` with ``t`` below
    the sensor height ``h`` lands at ``c + (corner - c) * h / (h - t)`` (``c`` the sensor's
    floor position). A box whose top is at or above the sensor hides everything behind it, out
    to at least :data:`FAR_SHADOW_M` from the sensor (see :func:`prism_shadow`).

    Parameters
    ----------
    box : BoxObstacle
    pose : Pose

    Returns
    -------
    Polygon
        Convex, world frame, metres; it includes the box's own footprint.
    """
    pose = _check_pose(pose)
    if not isinstance(box, BoxObstacle):
        raise TypeError(f"box must be a BoxObstacle, got {type(box).__name__}")
    return prism_shadow(box.footprint_xy(), float(box.z0_m), box.height_m, pose)


def obstacle_shadow(obstacle, pose: Pose) -> Polygon | MultiPolygon:
    """The floor hidden by one obstacle of any type (box, cylinder, extruded polygon).

    Parameters
    ----------
    obstacle : BoxObstacle, CylinderObstacle or PolygonObstacle
    pose : Pose

    Returns
    -------
    Polygon or MultiPolygon
        World frame, metres; includes the obstacle's footprint when it stands on the floor
        (``z0_m == 0``); empty when its bottom is at or above the sensor. A non-convex
        extruded polygon is the union of the shadows of its convex pieces.
    """
    pose = _check_pose(pose)
    if not isinstance(obstacle, (BoxObstacle, CylinderObstacle, PolygonObstacle)):
        raise TypeError(f"obstacle must be a BoxObstacle, CylinderObstacle or PolygonObstacle, "
                        f"got {type(obstacle).__name__}")
    pieces = convex_pieces(obstacle.footprint())
    z0 = float(obstacle.z0_m)
    parts = [prism_shadow(piece, z0, obstacle.height_m, pose) for piece in pieces]
    parts = [p for p in parts if not p.is_empty]
    if not parts:
        return Polygon()
    return parts[0] if len(parts) == 1 else _polygonal(unary_union(parts))


def shadows(scene: Scene, pose: Pose) -> Polygon | MultiPolygon:
    """The floor hidden behind the scene's obstacles from ``pose`` (union over obstacles).

    Walls are in :func:`wall_shadows`.

    Parameters
    ----------
    scene : Scene
    pose : Pose
        The sensor's optical centre casts the shadows (see :func:`prism_shadow`).

    Returns
    -------
    Polygon or MultiPolygon
        World frame, metres; empty if the scene has no obstacle. Not clipped to the room or
        the view; far shadows reach :data:`FAR_SHADOW_M` from the sensor.
    """
    scene = _check_scene(scene)
    pose = _check_pose(pose)
    if not scene.obstacles:
        return Polygon()
    return _polygonal(unary_union([obstacle_shadow(o, pose) for o in scene.obstacles]))


def wall_shadows(scene: Scene, pose: Pose) -> Polygon | MultiPolygon:
    """The floor hidden by the walls from ``pose``: outline walls, interior walls and lintels.

    Parameters
    ----------
    scene : Scene
    pose : Pose

    Returns
    -------
    Polygon or MultiPolygon
        World frame, metres; not clipped to the room. In a convex room without interior walls
        it lies outside the room (it only touches the outline).
    """
    scene = _check_scene(scene)
    pose = _check_pose(pose)
    parts = [prism_shadow(b.footprint_xy(), b.z0, b.z1, pose) for b in wall_blocks(scene)]
    return _polygonal(unary_union([p for p in parts if not p.is_empty]))


# --------------------------------------------------------------------------------------------
# Observed floor and the GeoJSON ground truth
# --------------------------------------------------------------------------------------------

def observed_floor(scene: Scene, pose: Pose, spec: KinectSpec) -> Polygon | MultiPolygon:
    """The free floor one frame sees: ``view_footprint ∩ free_floor − shadows − wall_shadows``.

    Parameters
    ----------
    scene : Scene
    pose : Pose
    spec : KinectSpec

    Returns
    -------
    Polygon or MultiPolygon
        World frame, metres; possibly empty. Every obstacle and wall occludes (see the module
        docstring).
    """
    seen = view_footprint(pose, spec).intersection(free_floor(scene))
    if seen.is_empty:
        return _polygonal(seen)
    for hidden in (shadows(scene, pose), wall_shadows(scene, pose)):
        # A shadow that only touches the seen floor (an outline wall of a convex room) is not
        # subtracted: the difference would only add collinear vertices and float dust.
        if not hidden.is_empty and seen.intersection(hidden).area > 1e-12:
            seen = _polygonal(seen.difference(hidden))
    return _polygonal(seen)


def _lists(value):
    """Nested tuples (as ``shapely.geometry.mapping`` returns) to nested lists for JSON."""
    if isinstance(value, dict):
        return {k: _lists(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_lists(v) for v in value]
    return float(value) if isinstance(value, (float, np.floating)) else value


def _feature(geometry: BaseGeometry, **properties) -> dict:
    return {"type": "Feature", "properties": properties, "geometry": _lists(mapping(geometry))}


def ground_truth_geojson(scene: Scene, poses: Sequence[Pose], spec: KinectSpec) -> dict:
    """The ground truth of a capture as a GeoJSON FeatureCollection (world frame, metres).

    Parameters
    ----------
    scene : Scene
    poses : sequence of Pose
        The true pose of every frame, in frame order (frame ``k`` is ``poses[k]``, 0-based,
        matching ``frames/frame_{k:03d}.ply``).
    spec : KinectSpec

    Returns
    -------
    dict
        ``{"type": "FeatureCollection", "features": [...]}`` (plain lists and floats, ready for
        ``json.dump``) with, in order, a feature ``{"name": "free_floor"}``, a feature
        ``{"name": "observed_floor"}`` (the union over all frames) and one feature
        ``{"name": "observed_floor", "frame": k}`` per frame.
    """
    scene = _check_scene(scene)
    spec = _check_spec(spec)
    poses = list(poses)
    if not poses:
        raise ValueError("poses must hold at least one Pose, got none")
    for k, pose in enumerate(poses):
        _check_pose(pose, f"poses[{k}]")
    per_frame = [observed_floor(scene, pose, spec) for pose in poses]
    union = _polygonal(unary_union(per_frame))
    features = [_feature(free_floor(scene), name="free_floor"),
                _feature(union, name="observed_floor")]
    features += [_feature(g, name="observed_floor", frame=k) for k, g in enumerate(per_frame)]
    return {"type": "FeatureCollection", "features": features}


def load_ground_truth(path: str | os.PathLike) -> dict[str, BaseGeometry]:
    """Read a ``ground_truth.geojson`` written from :func:`ground_truth_geojson`.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    dict of str to shapely geometry
        Keys ``"free_floor"``, ``"observed_floor"`` (all frames) and ``"observed_floor/<k>"``
        for every frame ``k``.

    Raises
    ------
    CaptureError
        The file is unreadable, not JSON, not a FeatureCollection, a feature lacks a known
        ``name`` or a valid geometry, a name repeats, or ``free_floor``/``observed_floor``
        is missing. The message names the file and the feature.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise CaptureError(f"{path}: cannot read ground truth ({exc})") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CaptureError(f"{path}: invalid JSON ({exc})") from exc
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection" \
            or not isinstance(data.get("features"), list):
        raise CaptureError(f"{path}: must be a GeoJSON FeatureCollection with a 'features' list")
    out: dict[str, BaseGeometry] = {}
    for i, feature in enumerate(data["features"]):
        where = f"{path}: features[{i}]"
        properties = feature.get("properties") if isinstance(feature, dict) else None
        if not isinstance(properties, dict):
            raise CaptureError(f"{where} must be a Feature with a 'properties' object")
        name = properties.get("name")
        if name not in ("free_floor", "observed_floor"):
            raise CaptureError(f"{where}.properties.name must be 'free_floor' or "
                               f"'observed_floor', got {name!r}")
        key = name
        if "frame" in properties:
            frame = properties["frame"]
            if name != "observed_floor" or isinstance(frame, bool) or not isinstance(frame, int) \
                    or frame < 0:
                raise CaptureError(f"{where}.properties.frame must be an integer >= 0 on an "
                                   f"observed_floor feature, got {frame!r}")
            key = f"{name}/{frame}"
        if key in out:
            raise CaptureError(f"{where} repeats {key!r}")
        try:
            geometry = shape(feature["geometry"])
        except Exception as exc:  # shapely raises several types for bad GeoJSON
            raise CaptureError(f"{where}.geometry is not a valid GeoJSON geometry ({exc})") \
                from exc
        out[key] = geometry
    for required in ("free_floor", "observed_floor"):
        if required not in out:
            raise CaptureError(f"{path}: no feature named {required!r}")
    return out
