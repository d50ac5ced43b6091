"""Which plane is the floor, where region growing starts on it, and how to level the frame.

Thesis 2.3.2 (the normal's orientation tells which plane is which surface) and 2.4.1 (the seed
triangle near the centre of mass of the floor's points). Camera frame of the Kinect: x right,
y up, points in front have negative z.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from kinect_model.errors import NoFloorFound
from mapping.params import RegionGrowingParams
from mapping.ransac import Plane

__all__ = ["CAMERA_UP", "CAMERA_TO_LEVELLED_AXES", "identify_floor", "face_normals",
           "choose_seed_face", "levelling_rotation", "rotation_between"]

#: The camera's up axis (+y), the floor normal of an untilted sensor.
CAMERA_UP = np.array([0.0, 1.0, 0.0])

#: Axis permutation of the contract: x_lev = z_cam (back), y_lev = x_cam (right), z_lev = y_cam.
CAMERA_TO_LEVELLED_AXES = np.array([[0.0, 0.0, 1.0],
                                    [1.0, 0.0, 0.0],
                                    [0.0, 1.0, 0.0]])


def identify_floor(planes: Sequence[Plane], *, max_tilt_deg: float = 45.0,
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


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals of triangles, ``e1 x e2`` of thesis 2.1 (zero for degenerate faces).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    (m, 3) float64
        Oriented by the winding (counter-clockwise seen from the side the normal points to).
    """
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1])
    norms = np.linalg.norm(normals, axis=1)
    out = np.zeros_like(normals)
    good = norms > 0
    out[good] = normals[good] / norms[good, None]
    return out


def choose_seed_face(vertices: np.ndarray, faces: np.ndarray, floor: Plane,
                     params: RegionGrowingParams = RegionGrowingParams()) -> int:
    """The seed triangle of region growing, near the centre of the floor's points (thesis 2.4.1).

    Candidates are faces all of whose vertices are floor inliers and whose normal passes the
    region-growing test against the floor normal. Among them, those whose centroid lies within
    ``params.seed_box_m`` (the thesis's *value*) of the inliers' centroid along the two axes the
    plane mostly spans (thesis cases 1-3: drop the axis of the largest normal component) are
    preferred; the chosen face is the preferred (else any) candidate nearest that centroid.

    Parameters
    ----------
    vertices : (n, 3) float, metres
        The points ``floor.inliers`` index.
    faces : (m, 3) int
    floor : Plane
    params : RegionGrowingParams

    Returns
    -------
    int
        Index into ``faces``.

    Raises
    ------
    NoFloorFound
        When no face lies on the floor plane.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    is_inlier = np.zeros(len(vertices), dtype=bool)
    is_inlier[floor.inliers] = True
    normals = face_normals(vertices, faces)
    parallel = 1.0 - np.abs(normals @ floor.normal) < params.normal_threshold
    candidates = np.flatnonzero(is_inlier[faces].all(axis=1) & parallel)
    if len(candidates) == 0:
        raise NoFloorFound("no face has all its vertices on the floor plane")
    centre = vertices[floor.inliers].mean(axis=0)
    centroids = vertices[faces[candidates]].mean(axis=1)
    in_plane_axes = [axis for axis in range(3) if axis != int(np.argmax(np.abs(floor.normal)))]
    in_box = np.all(np.abs(centroids[:, in_plane_axes] - centre[in_plane_axes])
                    < params.seed_box_m, axis=1)
    pool = np.flatnonzero(in_box) if in_box.any() else np.arange(len(candidates))
    distances = np.linalg.norm(centroids[pool] - centre, axis=1)
    return int(candidates[pool[int(np.argmin(distances))]])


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
