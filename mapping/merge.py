"""Merging frames into the common map frame (thesis 2.5).

The common map frame has its origin at the first frame's sensor, is levelled with z up, and has
the first sensor's forward along -x and its left along -y. A frame's levelled points (own sensor
at the origin, x back, y right, z up) map in as ``R(theta) @ p + [tx, ty, 0]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mapping.ransac import Plane

__all__ = [
    "WallMatch",
    "match_walls",
    "rotation_z",
    "transform_to_map",
    "trim_beyond_walls",
    "wall_extent",
    "wall_mask",
]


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


@dataclass(frozen=True)
class WallMatch:
    """One wall seen in two consecutive frames (thesis 2.5, Tables 4 and 7).

    Attributes
    ----------
    plane_a, plane_b : int
        Indices of the wall in the earlier frame's and the later frame's plane lists.
    angle_deg : float, degrees
        The thesis's ``acos(n1 . n2)`` with the sign of ``(n_b x n_a)_z``: frame b's heading
        minus frame a's, counter-clockwise.
    residual_deg : float, degrees
        ``|angle_deg - prior|`` (wrapped): how far the match is from the odometry's rotation.
    offset_residual_m : float or None, metres
        ``|D_b - D_a - n_a . (T_b - T_a)|``: how far apart the two planes are at frame a's
        sensor once both are put into the map frame by the translations given (the odometry's)
        with frame a's normal (None without translations); separates parallel walls.
    weight : int
        ``min`` of the two planes' consensus sizes (1 when sizes are not given).
    """

    plane_a: int
    plane_b: int
    angle_deg: float
    residual_deg: float
    offset_residual_m: float | None
    weight: int

    def to_dict(self, used: bool = False) -> dict:
        """JSON-ready: ``{"plane_previous", "plane", "angle_deg", "residual_deg", ...}``."""
        return {"plane_previous": self.plane_a, "plane": self.plane_b,
                "angle_deg": self.angle_deg, "residual_deg": self.residual_deg,
                "offset_residual_m": self.offset_residual_m, "used": used}


def _wall_indices(abcd: np.ndarray, max_tilt_deg: float) -> np.ndarray:
    normals = abcd[:, :3] / np.linalg.norm(abcd[:, :3], axis=1, keepdims=True)
    return np.flatnonzero(np.abs(normals[:, 2]) <= math.sin(math.radians(max_tilt_deg)))


def _as_abcd(planes: Sequence[Plane] | np.ndarray) -> np.ndarray:
    if len(planes) == 0:
        return np.zeros((0, 4))
    if isinstance(planes[0], Plane):
        return np.array([p.abcd for p in planes], dtype=np.float64)
    array = np.asarray(planes, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] not in (3, 4):
        raise ValueError(f"planes must have shape (k, 4) or (k, 3), got {array.shape}")
    return array if array.shape[1] == 4 else np.column_stack([array, np.zeros(len(array))])


def _wrap_deg(angle: np.ndarray | float) -> np.ndarray:
    return (np.asarray(angle) + 180.0) % 360.0 - 180.0


def match_walls(planes_a: Sequence[Plane] | np.ndarray, planes_b: Sequence[Plane] | np.ndarray,
                *, prior_deg: float = 0.0, gate_deg: float = 10.0, max_tilt_deg: float = 15.0,
                sizes_a: Sequence[int] | None = None, sizes_b: Sequence[int] | None = None,
                min_wall_fraction: float = 0.0,
                translation_a: Sequence[float] | None = None,
                translation_b: Sequence[float] | None = None,
                rotation_a_deg: float = 0.0,
                max_offset_residual_m: float | None = None,
                assignment: str = "greedy",
                eligible_a: Sequence[bool] | None = None,
                eligible_b: Sequence[bool] | None = None) -> list[WallMatch]:
    """Match the walls of two consecutive frames by nearest normal given the odometry prior.

    Each wall of frame b is paired with the wall of frame a whose normal is nearest to it once
    rotated by ``prior_deg`` (the odometry's heading change); pairs further than ``gate_deg``
    from the prior are not the same wall. Among walls of frame a equally near (parallel walls,
    within 1 deg), the one nearest in offset (both planes put into the map frame by the
    odometry) wins. Each wall of frame a is used at most once.

    With ``assignment="global"`` the pairs are instead one assignment minimising the sum of
    offset and angle misfits (each scaled by its gate; scipy's ``linear_sum_assignment``) over
    the pairs within both gates, so that a small surface just before a wall (a radiator)
    cannot take the wall's partner; it needs the translations and ``max_offset_residual_m``.

    Parameters
    ----------
    planes_a, planes_b : sequence of Plane, or (k, 4) float
        Planes of the earlier (a) and later (b) frame, each in its own levelled frame, normals
        towards its sensor.
    prior_deg : float, degrees
        Frame b's heading minus frame a's, from the odometry.
    gate_deg, max_tilt_deg : float, degrees
    sizes_a, sizes_b : sequence of int, optional
        Consensus sizes; walls below ``min_wall_fraction`` of their frame's largest wall are
        left out.
    min_wall_fraction : float
    translation_a, translation_b : (2,) float, optional, metres
        Odometry translations of the two frames (for the offset tie-break).
    rotation_a_deg : float, degrees
        Heading used for frame a.
    max_offset_residual_m : float, optional, metres
        With the translations: pairs whose offsets differ by more than this are not the same
        wall (a parallel plane further away is another surface), so they take no wall of
        frame a away from a better pair.
    assignment : {"greedy", "global"}
        The thesis's wall-by-wall pairing (default), or one global assignment (the pose from
        planes uses it).
    eligible_a, eligible_b : sequence of bool, optional
        Per plane: may it be a wall at all (:func:`wall_mask`: a pillar's plane may not);
        default every plane.

    Returns
    -------
    list of WallMatch
        Largest weight first.
    """
    if assignment not in ("greedy", "global"):
        raise ValueError(f"assignment must be 'greedy' or 'global', got {assignment!r}")
    if assignment == "global" and (translation_a is None or translation_b is None
                                   or max_offset_residual_m is None):
        raise ValueError("assignment='global' needs translation_a, translation_b and "
                         "max_offset_residual_m")
    abcd_a, abcd_b = _as_abcd(planes_a), _as_abcd(planes_b)
    walls_a = _wall_indices(abcd_a, max_tilt_deg) if len(abcd_a) else np.zeros(0, int)
    walls_b = _wall_indices(abcd_b, max_tilt_deg) if len(abcd_b) else np.zeros(0, int)
    if eligible_a is not None:
        walls_a = walls_a[np.asarray(eligible_a, dtype=bool)[walls_a]]
    if eligible_b is not None:
        walls_b = walls_b[np.asarray(eligible_b, dtype=bool)[walls_b]]
    size_a = np.ones(len(abcd_a), dtype=np.int64) if sizes_a is None else np.asarray(sizes_a)
    size_b = np.ones(len(abcd_b), dtype=np.int64) if sizes_b is None else np.asarray(sizes_b)
    if len(walls_a):
        walls_a = walls_a[size_a[walls_a] >= min_wall_fraction * size_a[walls_a].max()]
    if len(walls_b):
        walls_b = walls_b[size_b[walls_b] >= min_wall_fraction * size_b[walls_b].max()]
    if len(walls_a) == 0 or len(walls_b) == 0:
        return []

    def horizontal(abcd, index):
        xy = abcd[index, :2]
        return xy / np.linalg.norm(xy, axis=1, keepdims=True)

    na, nb = horizontal(abcd_a, walls_a), horizontal(abcd_b, walls_b)
    dot = np.clip(nb @ na.T, -1.0, 1.0)                                   # (b, a)
    cross_z = nb[:, None, 0] * na[None, :, 1] - nb[:, None, 1] * na[None, :, 0]
    angle = np.where(cross_z >= 0, 1.0, -1.0) * np.degrees(np.arccos(dot))
    residual = np.abs(_wrap_deg(angle - prior_deg))

    offsets = None
    if translation_a is not None and translation_b is not None:
        ta = np.asarray(translation_a, dtype=np.float64)
        tb = np.asarray(translation_b, dtype=np.float64)
        na_map = na @ rotation_z(rotation_a_deg)[:2, :2].T
        # D_map = D - n_map . T (the plane n . p + D = 0 after p_map = R p + T), both planes
        # taken with frame a's normal: the misfit is then measured at frame a's sensor, so an
        # error of the prior's rotation moves it by the step's length, not by the distance
        # from the map's origin (issue 19: a 3.9 deg heading error 4 m out put a wall's true
        # partner 0.29 m off).
        d_a = abcd_a[walls_a, 3] / np.linalg.norm(abcd_a[walls_a, :3], axis=1)
        d_b = abcd_b[walls_b, 3] / np.linalg.norm(abcd_b[walls_b, :3], axis=1)
        offsets = np.abs(d_b[:, None] - d_a[None, :] - (na_map @ (tb - ta))[None, :])

    if assignment == "global":
        return _assign_globally(walls_a, walls_b, angle, residual, offsets, gate_deg,
                                max_offset_residual_m)
    matches, taken = [], set()
    order = np.argsort(-size_b[walls_b], kind="stable")
    for jb in order:
        free = [ia for ia in range(len(walls_a)) if ia not in taken and
                residual[jb, ia] <= gate_deg and
                (max_offset_residual_m is None or offsets is None
                 or offsets[jb, ia] <= max_offset_residual_m)]
        if not free:
            continue
        best_residual = min(residual[jb, ia] for ia in free)
        near = [ia for ia in free if residual[jb, ia] <= best_residual + 1.0]
        ia = min(near, key=lambda i: (offsets[jb, i] if offsets is not None else 0.0,
                                      residual[jb, i]))
        taken.add(ia)
        matches.append(WallMatch(
            plane_a=int(walls_a[ia]), plane_b=int(walls_b[jb]),
            angle_deg=float(angle[jb, ia]), residual_deg=float(residual[jb, ia]),
            offset_residual_m=None if offsets is None else float(offsets[jb, ia]),
            weight=int(min(size_a[walls_a[ia]], size_b[walls_b[jb]]))))
    matches.sort(key=lambda m: -m.weight)
    return matches


def wall_extent(points_levelled: np.ndarray, plane_levelled: np.ndarray, sensor_height_m: float,
                *, bin_m: float = 0.05, max_gap_m: float = 0.1,
                min_height_m: float = 0.05,
                min_piece_m: float | None = None) -> tuple[float, int]:
    """How far a vertical plane's inliers reach along it, without bridging gaps.

    Parameters
    ----------
    points_levelled : (n, 3) float, metres
        The plane's inliers in the frame's levelled frame (floor at ``z = -sensor_height_m``).
    plane_levelled : (4,) float
        ``[a, b, c, d]`` in the levelled frame (its horizontal normal gives the direction along
        the plane).
    sensor_height_m : float, metres
    bin_m, max_gap_m, min_height_m : float, metres
        See :class:`mapping.params.WallParams`.
    min_piece_m : float, optional, metres
        Instead of the longest run, the summed length of the runs at least this long: one
        plane in pieces (a wall with a door in it, issue 19: two 0.40 m pieces beside a
        0.75 m door), without the short runs a plane cut across other surfaces picks up.

    Returns
    -------
    extent_m : float
        Length of the longest run of occupied ``bin_m`` bins along the plane's horizontal
        direction, gaps up to ``max_gap_m`` bridged (0 without points high enough); with
        ``min_piece_m``, the sum over the runs at least that long.
    n_points : int
        Inliers in that run (those runs).
    """
    points = np.asarray(points_levelled, dtype=np.float64).reshape(-1, 3)
    points = points[points[:, 2] + float(sensor_height_m) >= min_height_m]
    normal = np.asarray(plane_levelled[:2], dtype=np.float64)
    if len(points) == 0 or not np.hypot(*normal) > 0:
        return 0.0, 0
    along = np.array([-normal[1], normal[0]]) / np.hypot(*normal)
    u = points[:, :2] @ along
    bins = np.floor((u - u.min()) / bin_m).astype(np.int64)
    counts = np.bincount(bins)
    occupied = np.flatnonzero(counts)
    # runs: split where the gap between occupied bins is wider than max_gap_m
    breaks = np.flatnonzero(np.diff(occupied) - 1 > max_gap_m / bin_m + 1e-9)
    starts = np.concatenate([[0], breaks + 1])
    stops = np.concatenate([breaks, [len(occupied) - 1]])
    best_extent, best_points = 0.0, 0
    pieces_extent, pieces_points = 0.0, 0
    for a, b in zip(starts, stops):
        extent = (occupied[b] - occupied[a] + 1) * bin_m
        n = int(counts[occupied[a]:occupied[b] + 1].sum())
        if (extent, n) > (best_extent, best_points):
            best_extent, best_points = float(extent), n
        if min_piece_m is not None and extent >= min_piece_m - 1e-9:
            pieces_extent, pieces_points = pieces_extent + float(extent), pieces_points + n
    if min_piece_m is not None:
        return pieces_extent, pieces_points
    return best_extent, best_points


def wall_mask(points_per_plane: Sequence[np.ndarray], planes_levelled: np.ndarray,
              sensor_height_m: float, params, *,
              min_piece_m: float | None = None) -> np.ndarray:
    """Which planes may be walls for the rotation and the pose (extent and inlier support).

    Parameters
    ----------
    points_per_plane : sequence of (n_k, 3) float
        Each plane's inliers, levelled frame.
    planes_levelled : (p, 4) float
    sensor_height_m : float
    params : mapping.params.WallParams
    min_piece_m : float, optional, metres
        Measure the extent as the summed runs at least this long (:func:`wall_extent`).

    Returns
    -------
    (p,) bool
        True where the plane's extent is at least ``params.min_extent_m`` with at least
        ``params.min_points`` inliers in it (horizontal planes get True: the tilt test of
        :func:`match_walls` decides those).
    """
    planes_levelled = np.asarray(planes_levelled, dtype=np.float64).reshape(-1, 4)
    out = np.ones(len(planes_levelled), dtype=bool)
    for k, plane in enumerate(planes_levelled):
        if k >= len(points_per_plane):
            break
        if np.hypot(*plane[:2]) < 1e-6:
            continue
        extent, n = wall_extent(points_per_plane[k], plane, sensor_height_m, bin_m=params.bin_m,
                                max_gap_m=params.max_gap_m, min_height_m=params.min_height_m,
                                min_piece_m=min_piece_m)
        out[k] = extent >= params.min_extent_m and n >= params.min_points
    return out


def trim_beyond_walls(vertices_levelled: np.ndarray, floor_vertices: np.ndarray,
                      planes_levelled: np.ndarray, eligible: np.ndarray,
                      points_per_plane: Sequence[np.ndarray], sensor_height_m: float, params,
                      *, max_tilt_deg: float = 15.0) -> np.ndarray:
    """Floor vertices just behind a wall that stands on the floor there, moved onto its plane.

    Depth noise puts some floor points at a wall's foot a centimetre or two behind the wall;
    drawn into the raster they are thin strips of false floor beyond the wall (issue 19). A
    floor vertex is moved (horizontally) onto a wall's plane when it lies behind it by less
    than ``params.trim_depth_m`` and the wall's own inliers reach down to the floor at its
    place along the wall (a bin of ``params.bin_m`` with inliers between
    ``params.min_height_m`` and ``params.trim_band_m`` above the floor, or its neighbour):
    floor seen through a door or under a pass-through, where the wall does not stand, is
    left alone.

    Parameters
    ----------
    vertices_levelled : (n, 3) float, metres
    floor_vertices : (m,) int
        Indices of the vertices of the floor's triangles (only these move).
    planes_levelled : (p, 4) float
        The frame's planes, normals towards the sensor.
    eligible : (p,) bool
        :func:`wall_mask`.
    points_per_plane : sequence of (n_k, 3) float
        Each plane's inliers, levelled frame.
    sensor_height_m : float
    params : mapping.params.WallParams
    max_tilt_deg : float
        A plane is vertical when its normal is within this of horizontal.

    Returns
    -------
    (n, 3) float
        ``vertices_levelled`` itself when nothing moves, else a copy.
    """
    if params.trim_depth_m <= 0.0 or len(floor_vertices) == 0:
        return vertices_levelled
    out = vertices_levelled
    index = np.unique(np.asarray(floor_vertices, dtype=np.int64))
    sin_tilt = math.sin(math.radians(max_tilt_deg))
    for k, plane in enumerate(np.asarray(planes_levelled, dtype=np.float64).reshape(-1, 4)):
        if k >= len(points_per_plane) or not eligible[k]:
            continue
        norm = float(np.linalg.norm(plane[:3]))
        horizontal = float(np.hypot(*plane[:2]))
        if norm == 0.0 or abs(plane[2]) / norm > sin_tilt:
            continue
        n = plane[:2] / horizontal
        along = np.array([-n[1], n[0]])
        points = np.asarray(points_per_plane[k], dtype=np.float64).reshape(-1, 3)
        height = points[:, 2] + sensor_height_m
        foot = points[(height >= params.min_height_m) & (height <= params.trim_band_m)]
        if len(foot) == 0:
            continue
        u_foot = foot[:, :2] @ along
        lo = float(u_foot.min())
        occupied = np.zeros(int((u_foot.max() - lo) / params.bin_m) + 3, dtype=bool)
        occupied[np.floor((u_foot - lo) / params.bin_m).astype(np.int64) + 1] = True
        occupied[1:] |= occupied[:-1].copy()
        occupied[:-1] |= occupied[1:].copy()
        xy = out[index, :2]
        behind = (xy @ plane[:2] + plane[3]) / horizontal          # < 0: behind the wall
        cell = np.floor((xy @ along - lo) / params.bin_m).astype(np.int64) + 1
        inside = (cell >= 0) & (cell < len(occupied))
        move = (behind < 0.0) & (behind > -params.trim_depth_m) & inside
        move[inside] &= occupied[cell[inside]]
        if move.any():
            if out is vertices_levelled:
                out = vertices_levelled.copy()
            out[index[move], :2] -= behind[move, None] * n
    return out


def _assign_globally(walls_a: np.ndarray, walls_b: np.ndarray, angle: np.ndarray,
                     residual: np.ndarray, offsets: np.ndarray, gate_deg: float,
                     gate_m: float) -> list[WallMatch]:
    """:func:`match_walls`'s pairs as one assignment over the (b, a) misfit matrices."""
    from scipy.optimize import linear_sum_assignment

    feasible = (residual <= gate_deg) & (offsets <= gate_m)
    cost = np.where(feasible, offsets / gate_m + residual / gate_deg, 1e6)
    rows, cols = linear_sum_assignment(cost)
    return [WallMatch(plane_a=int(walls_a[ia]), plane_b=int(walls_b[jb]),
                      angle_deg=float(angle[jb, ia]), residual_deg=float(residual[jb, ia]),
                      offset_residual_m=float(offsets[jb, ia]), weight=1)
            for jb, ia in zip(rows, cols) if feasible[jb, ia]]
