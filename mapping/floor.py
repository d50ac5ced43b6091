"""Which plane is the floor, where region growing starts on it, and how to level the frame.

Thesis 2.3.2 (the normal's orientation tells which plane is which surface) and 2.4.1 (the seed
triangle near the centre of mass of the floor's points). Camera frame of the Kinect: x right,
y up, points in front have negative z.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from kinect_model.errors import NoFloorFound
from kinect_model.mesh import face_normals  # thesis 2.1; re-exported for mapping
from mapping.params import RegionGrowingParams
from mapping.ransac import Plane

__all__ = [
    "CAMERA_TO_LEVELLED_AXES",
    "CAMERA_UP",
    "SEED_CASE_AXES",
    "Seed",
    "face_normals",
    "floor_from_tilt",
    "identify_floor",
    "levelling_rotation",
    "rotation_between",
    "seed_case",
    "select_seed",
    "sensor_tilt_deg",
]

#: The camera's up axis (+y), the floor normal of an untilted sensor.
CAMERA_UP = np.array([0.0, 1.0, 0.0])

#: Axis permutation of the contract: x_lev = z_cam (back), y_lev = x_cam (right), z_lev = y_cam.
CAMERA_TO_LEVELLED_AXES = np.array([[0.0, 0.0, 1.0],
                                    [1.0, 0.0, 0.0],
                                    [0.0, 1.0, 0.0]])


def identify_floor(planes: Sequence[Plane], *, max_tilt_deg: float = 60.0,
                   parallel_tolerance_deg: float = 5.0) -> Plane:
    """Pick the floor among a frame's planes by the orientation of their normals (thesis 2.3.2).

    Candidates are planes below the sensor (``D > 0`` with the normal towards the sensor) whose
    normal is within ``max_tilt_deg`` of the camera's up axis ``+y``. The floor is the candidate
    whose normal is closest to ``+y``; a candidate within ``parallel_tolerance_deg`` of that one
    but lower (larger ``D``) wins instead, since a table top is parallel to the floor but higher.

    Parameters
    ----------
    planes : sequence of Plane
        Normalised planes in the Kinect camera frame (``D >= 0``).
    max_tilt_deg : float, degrees
    parallel_tolerance_deg : float, degrees

    Returns
    -------
    Plane

    Raises
    ------
    NoFloorFound
        When no plane qualifies.
    """
    if not 0 < max_tilt_deg < 90:
        raise ValueError(f"max_tilt_deg must be in (0, 90), got {max_tilt_deg!r}")
    if not 0 <= parallel_tolerance_deg < 90:
        raise ValueError(
            f"parallel_tolerance_deg must be in [0, 90), got {parallel_tolerance_deg!r}")
    candidates = []
    for plane in planes:
        cos_up = float(plane.normal @ CAMERA_UP)
        if plane.offset > 0 and cos_up >= math.cos(math.radians(max_tilt_deg)):
            candidates.append((math.degrees(math.acos(min(1.0, cos_up))), plane))
    if not candidates:
        raise NoFloorFound(
            f"no plane of {len(planes)} lies below the sensor with a normal within "
            f"{max_tilt_deg:g} deg of the camera's up axis"
        )
    best_angle = min(angle for angle, _ in candidates)
    near_best = [plane for angle, plane in candidates
                 if angle <= best_angle + parallel_tolerance_deg]
    return max(near_best, key=lambda plane: plane.offset)


@dataclass(frozen=True)
class Seed:
    """Region growing's seed (thesis 2.4.1).

    Attributes
    ----------
    vertex : int
        Index of the seed point (a point of the floor's consensus set).
    face : int
        Index of the seed triangle, one holding ``vertex``.
    case : {1, 2, 3}
        The thesis's case: the plane is defined mostly by axes x and y (``|C|`` largest), x and
        z (``|B|`` largest) or y and z (``|A|`` largest); the box test uses those two axes.
    in_box : bool
        Whether the point lies within *value* of the consensus mean along both axes (False:
        no consensus point on a floor triangle did, and the nearest to the mean was taken).
    """

    vertex: int
    face: int
    case: int
    in_box: bool


#: Thesis 2.4.1: for each case, the two coordinate axes the box test uses.
SEED_CASE_AXES = {1: (0, 1), 2: (0, 2), 3: (1, 2)}


def seed_case(normal: np.ndarray) -> int:
    """The thesis's case (2.4.1) of a plane ``[A, B, C]``: 1 if ``|C|`` is largest, 2 if
    ``|B|``, 3 if ``|A|`` (ties go to the lower case number)."""
    a, b, c = np.abs(np.asarray(normal, dtype=np.float64))
    if c >= a and c >= b:
        return 1
    if b >= a:
        return 2
    return 3


def select_seed(vertices: np.ndarray, faces: np.ndarray, floor: Plane,
                params: RegionGrowingParams = RegionGrowingParams()) -> Seed:
    """The seed point and seed triangle of region growing (thesis 2.4.1).

    With ``(x_mid, y_mid, z_mid)`` the mean of the floor's consensus set and *value* =
    ``params.seed_box_m``, the seed point ``(x0, y0, z0)`` is a consensus point with
    ``|u0 - u_mid| < value`` and ``|v0 - v_mid| < value`` for the two axes ``u, v`` of the
    plane's case (see :func:`seed_case`). Of those, the point nearest the mean that is a vertex
    of a floor triangle (all three vertices in the consensus set, normal passing the region
    growing test against the plane's) is taken, and that triangle (nearest the mean, if several)
    is the seed triangle. When no point of the box lies on such a triangle, the nearest point to
    the mean that does is taken (``in_box=False``).

    Parameters
    ----------
    vertices : (n, 3) float, metres
        The points ``floor.inliers`` index.
    faces : (m, 3) int
    floor : Plane
    params : RegionGrowingParams

    Returns
    -------
    Seed

    Raises
    ------
    NoFloorFound
        When no triangle lies on the floor plane.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    is_inlier = np.zeros(len(vertices), dtype=bool)
    is_inlier[floor.inliers] = True
    normals = face_normals(vertices, faces)
    parallel = 1.0 - np.abs(normals @ floor.normal) < params.normal_threshold
    floor_faces = np.flatnonzero(is_inlier[faces].all(axis=1) & parallel)
    if len(floor_faces) == 0:
        raise NoFloorFound("no face has all its vertices on the floor plane")
    mean = vertices[floor.inliers].mean(axis=0)
    case = seed_case(floor.normal)
    axes = list(SEED_CASE_AXES[case])

    on_floor_face = np.zeros(len(vertices), dtype=bool)
    on_floor_face[faces[floor_faces].ravel()] = True
    points = np.asarray(floor.inliers, dtype=np.int64)
    points = points[on_floor_face[points]]
    in_box = np.all(np.abs(vertices[points][:, axes] - mean[axes]) < params.seed_box_m, axis=1)
    pool = points[in_box] if in_box.any() else points
    vertex = int(pool[int(np.argmin(np.linalg.norm(vertices[pool] - mean, axis=1)))])

    holding = floor_faces[np.any(faces[floor_faces] == vertex, axis=1)]
    centroids = vertices[faces[holding]].mean(axis=1)
    face = int(holding[int(np.argmin(np.linalg.norm(centroids - mean, axis=1)))])
    return Seed(vertex=vertex, face=face, case=case, in_box=bool(in_box.any()))


def floor_from_tilt(vertices: np.ndarray, tilt_deg: float, height_m: float | None,
                    distance_threshold_m: float) -> Plane:
    """The floor plane of a frame whose sensor tilt (and height) are known (no RANSAC floor).

    The levelling fallback for real captures whose manifest gives ``tilt_deg`` (and
    ``height_m``): the floor normal in the camera frame is ``[0, cos t, -sin t]`` (tilt ``t``
    about the camera's right axis, positive up). Without ``height_m``, ``D`` is the most
    common height among the lowest points (the floor is the lowest surface the sensor sees).

    Parameters
    ----------
    vertices : (n, 3) float, metres, camera frame
    tilt_deg : float, degrees
    height_m : float or None, metres
    distance_threshold_m : float, metres
        Points this close to the plane are its consensus set.

    Returns
    -------
    Plane

    Raises
    ------
    NoFloorFound
        When no point lies within the threshold of that plane.
    """
    t = math.radians(float(tilt_deg))
    normal = np.array([0.0, math.cos(t), -math.sin(t)])
    vertices = np.asarray(vertices, dtype=np.float64)
    depth_below = -(vertices @ normal)                     # height of the sensor above a point
    if height_m is None:
        low = depth_below[depth_below >= np.quantile(depth_below, 0.8)]
        bins = np.arange(low.min(), low.max() + 2 * distance_threshold_m, distance_threshold_m)
        counts, edges = np.histogram(low, bins=bins)
        k = int(np.argmax(counts))
        near = low[(low >= edges[k] - distance_threshold_m) &
                   (low <= edges[k + 1] + distance_threshold_m)]
        height_m = float(np.median(near))
    inliers = np.flatnonzero(np.abs(depth_below - height_m) < distance_threshold_m)
    if len(inliers) < 3:
        raise NoFloorFound(f"no point within {distance_threshold_m} m of the floor given by "
                           f"tilt_deg={tilt_deg:g}, height_m={height_m:.3f}")
    return Plane(abcd=np.append(normal, float(height_m)), inliers=inliers.astype(np.int64),
                 centroid=vertices[inliers].mean(axis=0))


def sensor_tilt_deg(floor_normal_cam: np.ndarray) -> float:
    """The sensor's tilt about its right axis from the floor normal, degrees, positive up."""
    n = np.asarray(floor_normal_cam, dtype=np.float64)
    return float(math.degrees(math.atan2(-n[2], n[1])))


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The minimal rotation taking unit vector ``a`` onto unit vector ``b`` (Rodrigues).

    Parameters
    ----------
    a, b : (3,) float, non-zero (normalised here)

    Returns
    -------
    (3, 3) float64
        Proper rotation ``R`` with ``R @ a = b``; about an axis normal to both.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    sin, cos = float(np.linalg.norm(axis)), float(a @ b)
    if sin < 1e-12:
        if cos > 0:
            return np.eye(3)
        # Opposite vectors: half a turn about any axis normal to a.
        helper = np.eye(3)[int(np.argmin(np.abs(a)))]
        axis = np.cross(a, helper)
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    k = axis / sin
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + sin * kx + (1.0 - cos) * (kx @ kx)


def levelling_rotation(floor_normal_cam: np.ndarray) -> np.ndarray:
    """Rotation from the Kinect camera frame to the levelled frame of the sensor (thesis 2.5).

    First the contract's axis change (``x_lev = z_cam`` back, ``y_lev = x_cam`` right,
    ``z_lev = y_cam`` up), then the minimal rotation taking the measured floor normal onto
    ``+z``, which removes the sensor's tilt (and roll) but keeps its heading.

    Parameters
    ----------
    floor_normal_cam : (3,) float
        Floor normal in the camera frame, pointing up (towards the sensor).

    Returns
    -------
    (3, 3) float64
        ``R`` with ``p_lev = R @ p_cam``; floor points then have ``z = -D``, the sensor height.
    """
    normal = np.asarray(floor_normal_cam, dtype=np.float64)
    if normal.shape != (3,) or not np.all(np.isfinite(normal)) or not np.linalg.norm(normal) > 0:
        raise ValueError(f"floor_normal_cam must be a finite non-zero (3,) vector, got {normal}")
    permuted = CAMERA_TO_LEVELLED_AXES @ normal
    return rotation_between(permuted, np.array([0.0, 0.0, 1.0])) @ CAMERA_TO_LEVELLED_AXES
