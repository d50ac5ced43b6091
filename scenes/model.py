"""Floor plans as frozen dataclasses: a room outline, interior walls with openings, obstacles
(boxes, cylinders, extruded polygons) and sensor trajectories.

World frame: right-handed, z up, floor at z = 0, metres. Angles are stored in degrees (as the
thesis reports them) and named ``*_deg``.

Every obstacle is an upright prism from ``z0_m`` (0: standing on the floor; above it: a table
top, a shelf board, an overhang) to ``height_m`` and offers the same interface: ``name``,
``z0_m``, ``height_m`` and ``footprint()`` (a shapely polygon, world frame), so the ground truth
treats them alike. The floor under an obstacle with ``z0_m > 0`` is floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from shapely.geometry import Polygon

__all__ = ["BoxObstacle", "CylinderObstacle", "PolygonObstacle", "Obstacle", "WallOpening",
           "InteriorWall", "OutlineOpening", "stands_on_floor", "Pose", "Trajectory", "Scene",
           "odometry_of", "CYLINDER_SEGMENTS"]

#: Sides of the regular polygon inscribed in a cylinder's circle that stands for its footprint
#: in the ground truth (the MuJoCo model keeps the exact cylinder). The polygon lies inside the
#: circle by at most ``radius * (1 - cos(pi / 64))`` = 0.12 % of the radius, so the ground
#: truth may count a sliver that thin around a cylinder as floor, never the reverse.
CYLINDER_SEGMENTS = 64


@dataclass(frozen=True)
class BoxObstacle:
    """A box standing on the floor.

    Parameters
    ----------
    name : str
    center : (2,) float, metres
        Centre of the footprint in the world frame.
    size : (2,) float, metres
        Full extents of the footprint along the box's own x and y axes.
    height_m : float
        Height of the top face above the floor.
    yaw_deg : float
        Rotation of the footprint about z, degrees, counter-clockwise.
    z0_m : float
        Height of the bottom face above the floor, ``0 <= z0_m < height_m`` (0: on the floor).
    """

    name: str
    center: tuple[float, float]
    size: tuple[float, float]
    height_m: float
    yaw_deg: float = 0.0
    z0_m: float = 0.0

    def footprint_xy(self) -> np.ndarray:
        """Corners of the footprint, (4, 2) float, counter-clockwise, world metres."""
        hx, hy = self.size[0] / 2.0, self.size[1] / 2.0
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.asarray(self.center, dtype=float)

    def footprint(self) -> Polygon:
        """The footprint as a shapely polygon (world metres, counter-clockwise)."""
        return Polygon(self.footprint_xy())


@dataclass(frozen=True)
class CylinderObstacle:
    """An upright cylinder standing on the floor (a pillar, a bin, a plant pot).

    Parameters
    ----------
    name : str
    center : (2,) float, metres
        Axis position in the world frame.
    radius_m : float
    height_m : float
        Height of the top face above the floor.
    z0_m : float
        Height of the bottom face above the floor, ``0 <= z0_m < height_m``.
    """

    name: str
    center: tuple[float, float]
    radius_m: float
    height_m: float
    z0_m: float = 0.0

    def footprint_xy(self) -> np.ndarray:
        """The inscribed regular :data:`CYLINDER_SEGMENTS`-gon, (n, 2) float, counter-clockwise."""
        angles = np.arange(CYLINDER_SEGMENTS) * (2.0 * math.pi / CYLINDER_SEGMENTS)
        circle = np.column_stack([np.cos(angles), np.sin(angles)]) * self.radius_m
        return circle + np.asarray(self.center, dtype=float)

    def footprint(self) -> Polygon:
        """The footprint as a shapely polygon (the inscribed polygon, see :data:`CYLINDER_SEGMENTS`)."""
        return Polygon(self.footprint_xy())


@dataclass(frozen=True)
class PolygonObstacle:
    """A simple polygon extruded upwards from the floor (an L-shaped desk, a triangular shelf).

    Parameters
    ----------
    name : str
    vertices : tuple of (x, y), metres
        The footprint, world frame, a simple polygon (convex or not), counter-clockwise.
    height_m : float
        Height of the top face above the floor.
    z0_m : float
        Height of the bottom face above the floor, ``0 <= z0_m < height_m``.
    """

    name: str
    vertices: tuple[tuple[float, float], ...]
    height_m: float
    z0_m: float = 0.0

    def footprint_xy(self) -> np.ndarray:
        """The vertices, (n, 2) float, world metres."""
        return np.asarray(self.vertices, dtype=float)

    def footprint(self) -> Polygon:
        """The footprint as a shapely polygon."""
        return Polygon(self.vertices)


#: Any obstacle type: each has ``name``, ``z0_m``, ``height_m``, ``footprint_xy()`` and
#: ``footprint()``.
Obstacle = BoxObstacle | CylinderObstacle | PolygonObstacle


def stands_on_floor(obstacle: Obstacle) -> bool:
    """Whether an obstacle's footprint is taken from the floor (``z0_m == 0``)."""
    return float(obstacle.z0_m) == 0.0


@dataclass(frozen=True)
class WallOpening:
    """A door opening in an interior wall: a gap from the floor up, with a lintel above it.

    Parameters
    ----------
    offset_m : float
        Distance along the wall from its ``start`` to the near edge of the opening.
    width_m : float
        Width of the gap along the wall.
    height_m : float
        Height of the gap; the wall above it (up to the wall's height) is the lintel. Equal to
        the wall's height: no lintel.
    """

    offset_m: float
    width_m: float
    height_m: float = 2.0


@dataclass(frozen=True)
class OutlineOpening:
    """A gap in the wall on one edge of the room outline (a door out of the scene).

    Beyond an outline opening the scene ends: there is no floor outside the outline (the
    MuJoCo floor of a scene with outline openings is the outline itself), so nothing beyond
    the opening is seen or counted.

    Parameters
    ----------
    edge : int
        The outline edge from point ``edge`` to point ``edge + 1`` of the counter-clockwise
        outline (:attr:`Scene.outline`).
    offset_m, width_m, height_m : float
        As :class:`WallOpening`, measured along the edge from its first point.
    """

    edge: int
    offset_m: float
    width_m: float
    height_m: float = 2.0


@dataclass(frozen=True)
class InteriorWall:
    """A straight wall inside the room, centred on the segment ``start`` -> ``end``.

    Parameters
    ----------
    name : str
    start, end : (2,) float, metres
        End points of the wall's centre line, world frame.
    thickness_m : float
        The wall's footprint is the rectangle ``thickness_m`` wide around the centre line.
    height_m : float or None
        Height of the wall's top; ``None``: the scene's ``wall_height_m`` (a scene file always
        stores the number).
    openings : tuple of WallOpening
        Door openings, not overlapping, within the wall's length.
    """

    name: str
    start: tuple[float, float]
    end: tuple[float, float]
    thickness_m: float = 0.1
    height_m: float | None = None
    openings: tuple[WallOpening, ...] = ()

    @property
    def length_m(self) -> float:
        """Length of the centre line, metres."""
        return float(math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1]))

    @property
    def direction(self) -> np.ndarray:
        """Unit vector from ``start`` to ``end``, (2,) float."""
        d = np.asarray(self.end, dtype=float) - np.asarray(self.start, dtype=float)
        return d / np.hypot(*d)

    def footprint(self) -> Polygon:
        """The whole wall's footprint (openings included), a rectangle, world metres."""
        return _strip(self, 0.0, self.length_m)

    def opening_footprint(self, opening: WallOpening) -> Polygon:
        """The floor under one opening (the wall's width across, the opening's width along)."""
        return _strip(self, opening.offset_m, opening.offset_m + opening.width_m)


def _strip(wall: InteriorWall, a: float, b: float) -> Polygon:
    """The part of a wall's footprint between distances ``a`` and ``b`` along it."""
    d = wall.direction
    n = np.array([-d[1], d[0]]) * (wall.thickness_m / 2.0)
    s = np.asarray(wall.start, dtype=float)
    p, q = s + d * a, s + d * b
    return Polygon([p - n, q - n, q + n, p + n])


@dataclass(frozen=True)
class Pose:
    """Where the sensor is and where it looks.

    Parameters
    ----------
    x, y : float, metres
        Sensor position on the floor plan (world frame).
    yaw_deg : float
        Heading of the optical axis, degrees counter-clockwise from world +x.
    height_m : float
        Height of the sensor's optical centre above the floor.
    tilt_deg : float
        Elevation of the optical axis, degrees: positive looks up, negative down. The Kinect's
        motor gives +-27; a hand-held or rig-mounted sensor looks 40-50 down (the TUM
        sequences). Scene files and the renderers take any tilt within +-89 (short of straight
        up or down, :data:`kinect_model.spec.HANDHELD_TILT_LIMIT_DEG`); ``camera_to_world`` and
        the ground truth take any tilt.
    roll_deg : float
        Rotation about the optical axis, degrees, after yaw and tilt: positive turns the
        camera's right side up (the image turns clockwise). 0 (the default) is the Kinect on
        its motor, and gives the same rotation, bit for bit, as before roll existed. A
        hand-held sensor is rolled a few degrees (issue 18); :func:`scenes.ground_truth.
        view_footprint` and the renderers use :meth:`camera_to_world`, so both follow it.
        Scene files take ``roll_deg`` within +-180; a capture records it in
        ``frames[k].true_pose.roll_deg`` (written only when it is not 0).
    """

    x: float
    y: float
    yaw_deg: float = 0.0
    height_m: float = 0.64
    tilt_deg: float = 0.0
    roll_deg: float = 0.0

    def __post_init__(self) -> None:
        roll = self.roll_deg
        if isinstance(roll, bool) or not isinstance(roll, (int, float, np.integer, np.floating)) \
                or not math.isfinite(roll):
            raise ValueError(f"roll_deg must be a finite number of degrees, got {roll!r}")

    @property
    def position(self) -> np.ndarray:
        """Optical centre, (3,) float, world metres."""
        return np.array([self.x, self.y, self.height_m], dtype=float)

    def camera_to_world(self) -> np.ndarray:
        """Rotation from the Kinect camera frame to the world, (3, 3) float.

        Columns are the camera's x (right), y (up) and z (backwards) axes in world coordinates,
        so ``p_world = R @ p_cam + position``.
        """
        yaw, tilt = math.radians(self.yaw_deg), math.radians(self.tilt_deg)
        forward = np.array([math.cos(tilt) * math.cos(yaw), math.cos(tilt) * math.sin(yaw),
                            math.sin(tilt)])
        right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
        up = np.cross(right, forward)
        if self.roll_deg != 0.0:
            # turn right and up about the optical axis (right towards up for positive roll)
            c, s = math.cos(math.radians(self.roll_deg)), math.sin(math.radians(self.roll_deg))
            right, up = c * right + s * up, c * up - s * right
        return np.column_stack([right, up, -forward])


@dataclass(frozen=True)
class Trajectory:
    """A named sequence of sensor poses, one per frame."""

    name: str
    poses: tuple[Pose, ...]

    def __post_init__(self) -> None:
        if len(self.poses) == 0:
            raise ValueError(f"trajectory {self.name!r} has no poses")


@dataclass(frozen=True)
class Scene:
    """A room: its interior outline, walls standing on that outline, and obstacles.

    Parameters
    ----------
    name : str
        Identifier with a version suffix, e.g. ``classroom-v1``.
    outline : tuple of (x, y), metres
        The room's interior (the wall faces), a simple polygon, counter-clockwise.
    wall_height_m, wall_thickness_m : float
        Walls are built outside the outline, so the outline is exactly the floor's edge.
    obstacles : tuple of Obstacle
        Boxes, cylinders and extruded polygons standing on the floor.
    trajectories : tuple of Trajectory
        The first is the default.
    description : str
    walls : tuple of InteriorWall
        Walls inside the outline (between rooms), with door openings.
    outline_openings : tuple of OutlineOpening
        Gaps in the outline's walls (doors out of the scene, see :class:`OutlineOpening`).
    """

    name: str
    outline: tuple[tuple[float, float], ...]
    wall_height_m: float = 2.5
    wall_thickness_m: float = 0.1
    obstacles: tuple[Obstacle, ...] = ()
    trajectories: tuple[Trajectory, ...] = field(default_factory=tuple)
    description: str = ""
    walls: tuple[InteriorWall, ...] = ()
    outline_openings: tuple[OutlineOpening, ...] = ()

    def wall_height_of(self, wall: InteriorWall) -> float:
        """The height of an interior wall (its own, or the scene's ``wall_height_m``)."""
        return float(self.wall_height_m if wall.height_m is None else wall.height_m)

    def trajectory(self, name: str | None = None) -> Trajectory:
        """The trajectory called ``name``, or the first (default) one."""
        if not self.trajectories:
            raise ValueError(f"scene {self.name!r} has no trajectory")
        if name is None:
            return self.trajectories[0]
        for trajectory in self.trajectories:
            if trajectory.name == name:
                return trajectory
        known = ", ".join(t.name for t in self.trajectories)
        raise ValueError(f"scene {self.name!r} has no trajectory {name!r} (known: {known})")


def odometry_of(poses: tuple[Pose, ...] | list[Pose]) -> list[dict]:
    """Odometry of every pose relative to the first, in the common map frame (thesis 2.5).

    The common map frame has its origin at the first sensor position, z up, the first sensor's
    forward along -x and its left along -y. Frame k's levelled points ``p`` map into it as
    ``R(rotation) @ p + [tx, ty, 0]``.

    Returns
    -------
    list of dict
        ``{"translation_m": [tx, ty], "rotation_deg": theta}`` per pose; the first is zero.
    """
    first = poses[0]
    yaw0 = math.radians(first.yaw_deg)
    forward0 = np.array([math.cos(yaw0), math.sin(yaw0)])
    left0 = np.array([-math.sin(yaw0), math.cos(yaw0)])
    out = []
    for pose in poses:
        d = np.array([pose.x - first.x, pose.y - first.y])
        out.append({
            "translation_m": [float(-d @ forward0), float(-d @ left0)],
            "rotation_deg": float(pose.yaw_deg - first.yaw_deg),
        })
    return out
