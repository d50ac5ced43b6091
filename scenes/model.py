"""Floor plans as frozen dataclasses: a room outline, box obstacles and sensor trajectories.

World frame: right-handed, z up, floor at z = 0, metres. Angles are stored in degrees (as the
thesis reports them) and named ``*_deg``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["BoxObstacle", "Pose", "Trajectory", "Scene", "odometry_of"]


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
    """

    name: str
    center: tuple[float, float]
    size: tuple[float, float]
    height_m: float
    yaw_deg: float = 0.0

    def footprint_xy(self) -> np.ndarray:
        """Corners of the footprint, (4, 2) float, counter-clockwise, world metres."""
        hx, hy = self.size[0] / 2.0, self.size[1] / 2.0
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.asarray(self.center, dtype=float)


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
        The Kinect motor's tilt, degrees: positive looks up, negative down (spec: within +-27).
    """

    x: float
    y: float
    yaw_deg: float = 0.0
    height_m: float = 0.64
    tilt_deg: float = 0.0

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
    obstacles : tuple of BoxObstacle
    trajectories : tuple of Trajectory
        The first is the default.
    description : str
    """

    name: str
    outline: tuple[tuple[float, float], ...]
    wall_height_m: float = 2.5
    wall_thickness_m: float = 0.1
    obstacles: tuple[BoxObstacle, ...] = ()
    trajectories: tuple[Trajectory, ...] = field(default_factory=tuple)
    description: str = ""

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
