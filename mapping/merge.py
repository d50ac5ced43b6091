"""Merging frames into the common map frame (thesis 2.5).

The common map frame has its origin at the first frame's sensor, is levelled with z up, and has
the first sensor's forward along -x and its left along -y. A frame's levelled points (own sensor
at the origin, x back, y right, z up) map in as ``R(theta) @ p + [tx, ty, 0]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mapping.ransac import Plane

__all__ = ["rotation_z", "transform_to_map", "vertical_normals", "estimate_rotation_deg"]


def rotation_z(theta_deg: float) -> np.ndarray:
    """The thesis's rotation matrix about z (2.5, type 2), counter-clockwise.

    Parameters
    ----------
    theta_deg : float, degrees

    Returns
    -------
    (3, 3) float64
    """
    t = math.radians(float(theta_deg))
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def transform_to_map(points_levelled: np.ndarray, translation_m: Sequence[float],
                     rotation_deg: float) -> np.ndarray:
    """Bring a frame's levelled points into the map frame: ``R(theta) p + [tx, ty, 0]`` (2.5).

    Parameters
    ----------
    points_levelled : (..., 3) float, metres
        Levelled frame of the sensor that took them.
    translation_m : (2,) float, metres
        ``[tx, ty]`` of that sensor in the map frame.
    rotation_deg : float, degrees
        Its heading relative to the first frame, counter-clockwise about z.

    Returns
    -------
    (..., 3) float64, metres, map frame
    """
    points = np.asarray(points_levelled, dtype=np.float64)
    if points.shape[-1:] != (3,):
        raise ValueError(f"points_levelled must have shape (..., 3), got {points.shape}")
    translation = np.asarray(translation_m, dtype=np.float64)
    if translation.shape != (2,) or not np.all(np.isfinite(translation)):
        raise ValueError(f"translation_m must be 2 finite numbers, got {translation_m!r}")
    if not math.isfinite(float(rotation_deg)):
        raise ValueError(f"rotation_deg must be finite, got {rotation_deg!r}")
    return points @ rotation_z(rotation_deg).T + np.append(translation, 0.0)


def vertical_normals(planes: Sequence[Plane] | np.ndarray, *, max_tilt_deg: float = 15.0
                     ) -> np.ndarray:
    """Horizontal unit directions of the near-vertical planes (walls) of a levelled frame.

    Parameters
    ----------
    planes : sequence of Plane, or (k, 4) / (k, 3) float
        Planes (or normals) in a levelled frame.
    max_tilt_deg : float, degrees
        A plane is a wall when its normal is within this of horizontal.

    Returns
    -------
    (w, 2) float64
        The walls' normals projected on the xy plane and normalised.
    """
    if len(planes) == 0:
        return np.zeros((0, 2))
    if isinstance(planes[0], Plane):
        normals = np.array([p.normal for p in planes])
    else:
        normals = np.asarray(planes, dtype=np.float64)[:, :3]
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    walls = np.abs(normals[:, 2]) <= math.sin(math.radians(max_tilt_deg))
    xy = normals[walls, :2]
    return xy / np.linalg.norm(xy, axis=1, keepdims=True)


def estimate_rotation_deg(planes_a: Sequence[Plane] | np.ndarray,
                          planes_b: Sequence[Plane] | np.ndarray, *,
                          max_tilt_deg: float = 15.0,
                          max_rotation_deg: float = 90.0) -> float | None:
    """Rotation between two frames from the normals of the same wall in both (thesis 2.5).

    The thesis's ``angle = acos(n1 . n2)`` for one wall seen in both frames. The wall is matched
    as the pair of near-vertical planes, one per frame, with the smallest angle between their
    normals (the normals point towards each sensor, so the same wall keeps its orientation);
    the sign comes from the z component of ``n_b x n_a``.

    Parameters
    ----------
    planes_a, planes_b : sequence of Plane, or (k, 4) float
        Planes of the earlier frame (a) and the later frame (b), each in its own levelled frame.
    max_tilt_deg : float, degrees
        See :func:`vertical_normals`.
    max_rotation_deg : float, degrees
        Matches further apart than this are not the same wall.

    Returns
    -------
    float or None
        ``theta`` in degrees, counter-clockwise, such that ``R(theta) @ n_b = n_a``: frame b's
        heading minus frame a's. None when no wall pair matches.
    """
    walls_a = vertical_normals(planes_a, max_tilt_deg=max_tilt_deg)
    walls_b = vertical_normals(planes_b, max_tilt_deg=max_tilt_deg)
    if len(walls_a) == 0 or len(walls_b) == 0:
        return None
    dot = np.clip(walls_b @ walls_a.T, -1.0, 1.0)             # (b, a)
    cross_z = walls_b[:, None, 0] * walls_a[None, :, 1] - walls_b[:, None, 1] * walls_a[None, :, 0]
    angle = np.degrees(np.arccos(dot))
    j, i = np.unravel_index(int(np.argmin(angle)), angle.shape)
    if angle[j, i] > max_rotation_deg:
        return None
    return float(angle[j, i]) if cross_z[j, i] >= 0 else -float(angle[j, i])
