"""RANSAC extraction of the planar surfaces of a frame (thesis 2.3).

A plane is ``A x + B y + C z + D = 0``, stored normalised (thesis 2.3.2): ``|[A, B, C]| = 1``
and, as a convention of this project, ``D >= 0`` so that the normal points towards the sensor at
the origin of the camera frame and ``D`` is the sensor's distance to the plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mapping.params import RansacParams

__all__ = ["Plane", "normalise_plane", "fit_plane_lstsq", "point_plane_distance",
           "fit_plane_ransac", "find_planes"]

# Scoring holds at most this many (point, hypothesis) distances in memory at once.
_SCORING_BLOCK = 4_000_000


@dataclass(frozen=True, eq=False)
class Plane:
    """One plane found by RANSAC.

    Attributes
    ----------
    abcd : (4,) float64
        ``[A, B, C, D]`` with ``|[A, B, C]| = 1`` and ``D >= 0`` (normal towards the origin).
    inliers : (k,) int64
        Indices, into the point array given to :func:`find_planes`, of the consensus set.
    centroid : (3,) float64, metres
        Mean of the consensus set.
    """

    abcd: np.ndarray
    inliers: np.ndarray
    centroid: np.ndarray

    @property
    def normal(self) -> np.ndarray:
        """Unit normal ``[A, B, C]``, (3,) float64."""
        return self.abcd[:3]

    @property
    def offset(self) -> float:
        """``D``: distance of the origin (the sensor) to the plane, metres."""
        return float(self.abcd[3])


def normalise_plane(abcd: np.ndarray) -> np.ndarray:
    """Scale ``[A, B, C, D]`` so that ``|[A, B, C]| = 1`` and ``D >= 0`` (thesis 2.3.2).

    Parameters
    ----------
    abcd : (4,) float

    Returns
    -------
    (4,) float64
    """
    abcd = np.asarray(abcd, dtype=np.float64)
    if abcd.shape != (4,):
        raise ValueError(f"abcd must have shape (4,), got {abcd.shape}")
    norm = float(np.linalg.norm(abcd[:3]))
    if not norm > 0 or not math.isfinite(norm):
        raise ValueError(f"abcd must have a non-zero finite normal, got {abcd}")
    abcd = abcd / norm
    return -abcd if abcd[3] < 0 else abcd


def point_plane_distance(points: np.ndarray, abcd: np.ndarray) -> np.ndarray:
    """Unsigned distance of points to a normalised plane (thesis 2.3.1, step 2).

    Parameters
    ----------
    points : (n, 3) float, metres
    abcd : (4,) float, normalised

    Returns
    -------
    (n,) float64, metres
    """
    return np.abs(np.asarray(points, dtype=np.float64) @ abcd[:3] + abcd[3])


def fit_plane_lstsq(points: np.ndarray) -> np.ndarray:
    """Least-squares plane through points (thesis 2.3.1, step 4), by SVD.

    Parameters
    ----------
    points : (n, 3) float, metres, n >= 3 not all collinear

    Returns
    -------
    (4,) float64
        Normalised ``[A, B, C, D]``: the normal is the direction of least variance.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 3:
        raise ValueError(f"points must have shape (n >= 3, 3), got {points.shape}")
    centroid = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centroid, full_matrices=False)
    normal = vt[-1]
    return normalise_plane(np.append(normal, -normal @ centroid))


def _check_points(points: np.ndarray) -> np.ndarray:
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError("points must be finite (found NaN or inf)")
    return points


def _sample_hypotheses(points: np.ndarray, n_samples: int, rng: np.random.Generator
                       ) -> np.ndarray:
    """Planes through random point triples (step 1); degenerate triples dropped. (h, 4)."""
    triples = rng.integers(0, len(points), size=(n_samples, 3))
    p0, p1, p2 = points[triples[:, 0]], points[triples[:, 1]], points[triples[:, 2]]
    normals = np.cross(p1 - p0, p2 - p0)
    norms = np.linalg.norm(normals, axis=1)
    # A triple spanning less than about 1 mm^2 is (nearly) collinear: its normal is noise.
    good = norms > 1e-6
    normals = normals[good] / norms[good, None]
    d = -np.einsum("ij,ij->i", normals, p0[good])
    return np.column_stack([normals, d])


def _count_consensus(points: np.ndarray, hypotheses: np.ndarray, threshold: float
                     ) -> np.ndarray:
    """Consensus-set size of each hypothesis (step 2), vectorised in blocks. (h,) int."""
    counts = np.empty(len(hypotheses), dtype=np.int64)
    block = max(1, _SCORING_BLOCK // max(1, len(points)))
    for start in range(0, len(hypotheses), block):
        h = hypotheses[start:start + block]
        dist = np.abs(points @ h[:, :3].T + h[:, 3])
        counts[start:start + block] = np.count_nonzero(dist < threshold, axis=0)
    return counts


def fit_plane_ransac(points: np.ndarray, params: RansacParams = RansacParams(),
                     rng: np.random.Generator | int | None = None, *,
                     n_reference: int | None = None) -> Plane | None:
    """The best plane of a point set, or None when none is good enough (thesis 2.3.1).

    Steps 1-3: ``params.max_iterations`` random three-point planes are scored by the size of
    their consensus set (points closer than ``params.distance_threshold_m``); the best one is
    *good* when that size reaches ``params.min_consensus_fraction * n_reference``. Steps 4-5:
    the plane is refitted by least squares to its consensus set until the set's size stops
    changing (or ``params.max_refits`` is reached).

    Parameters
    ----------
    points : (n, 3) float, metres
    params : RansacParams
    rng : Generator, int or None
        Passed to ``np.random.default_rng``; the same seed gives the same plane.
    n_reference : int, optional
        Point count the consensus fraction refers to (the whole frame's, when ``points`` is what
        is left after earlier planes were removed). Default ``n``.

    Returns
    -------
    Plane or None
        ``inliers`` index ``points``.
    """
    points = _check_points(points)
    rng = np.random.default_rng(rng)
    n_reference = len(points) if n_reference is None else int(n_reference)
    if n_reference < len(points):
        raise ValueError(f"n_reference must be >= len(points) = {len(points)}, got {n_reference}")
    needed = max(3, math.ceil(params.min_consensus_fraction * n_reference))
    if len(points) < needed:
        return None
    threshold = params.distance_threshold_m

    hypotheses = _sample_hypotheses(points, params.max_iterations, rng)
    if len(hypotheses) == 0:
        return None
    counts = _count_consensus(points, hypotheses, threshold)
    best = int(np.argmax(counts))
    if counts[best] < needed:
        return None

    abcd = normalise_plane(hypotheses[best])
    consensus = np.flatnonzero(point_plane_distance(points, abcd) < threshold)
    for _ in range(params.max_refits):
        refit = fit_plane_lstsq(points[consensus])
        new_consensus = np.flatnonzero(point_plane_distance(points, refit) < threshold)
        if len(new_consensus) < 3:
            break
        abcd = refit
        converged = len(new_consensus) == len(consensus)
        consensus = new_consensus
        if converged:
            break
    if len(consensus) < needed:
        return None
    return Plane(abcd=abcd, inliers=consensus.astype(np.int64),
                 centroid=points[consensus].mean(axis=0))


def find_planes(points: np.ndarray, params: RansacParams = RansacParams(),
                rng: np.random.Generator | int | None = None) -> list[Plane]:
    """All the planes of a frame, largest first (thesis 2.3.2).

    Step 6: the consensus set of each accepted plane is removed from the data set; step 7:
    :func:`fit_plane_ransac` is called again on what is left until no good plane remains, too
    few points remain to make one (``min_consensus_fraction`` of the whole frame), or
    ``params.max_planes`` planes were found.

    Parameters
    ----------
    points : (n, 3) float, metres
        Usually the vertices of a decimated frame, Kinect camera frame.
    params : RansacParams
    rng : Generator, int or None

    Returns
    -------
    list of Plane
        Inlier indices refer to ``points``; the inlier sets are disjoint.
    """
    points = _check_points(points)
    rng = np.random.default_rng(rng)
    remaining = np.arange(len(points))
    planes: list[Plane] = []
    while len(planes) < params.max_planes:
        plane = fit_plane_ransac(points[remaining], params, rng, n_reference=len(points))
        if plane is None:
            break
        inliers = remaining[plane.inliers]
        planes.append(Plane(abcd=plane.abcd, inliers=inliers, centroid=plane.centroid))
        remaining = np.delete(remaining, plane.inliers)
    return planes
