"""The pose between two frames from the planes they share (the thesis's future work, ch. 4).

A plane ``n . p + d = 0`` seen in frame b is ``n_a = R n_b``, ``d_a = d_b - n_a . t`` in frame a
when ``p_a = R p_b + t``. So the matched planes' normals give the rotation (Kabsch: the SVD of
their cross-covariance; two non-parallel normals fix all three axes) and their offsets give the
translation by least squares, ``n_a,i . t = d_b,i - d_a,i``: the floor fixes the vertical, two
non-parallel walls the horizontal. Components the planes do not fix (one plane: the rotation
about its normal; parallel walls: the translation along them) are taken from a prior, the
odometry. :func:`refine_icp` optionally refines the result by point-to-plane ICP on the plane
points.

Parallel walls leave the translation along them open, but a wall segment's *end* (a desk's
edge, a corner, a door jamb) fixes it when both frames see that end. :func:`wall_segment_ends`
finds each wall plane's segment ends in a frame and tells the physical ones from the ends the
image border or a nearer object makes; :func:`along_wall_offset` matches the physical ends of
matched walls between two frames and gives the translation along the walls. With no such end in
both frames that component stays the prior's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mapping.floor import rotation_between
from mapping.params import WallParams, _check_positive

__all__ = [
    "RelativePose",
    "SegmentEnd",
    "SegmentEndParams",
    "along_wall_offset",
    "estimate_relative_pose",
    "kabsch",
    "refine_icp",
    "rotation_angle_deg",
    "wall_segment_ends",
    "yaw_deg_of",
]


def _check_rotation(name: str, value) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != (3, 3) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be a finite (3, 3) rotation, got shape {array.shape}")
    return array


def _check_vector(name: str, value) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    return array


def rotation_angle_deg(rotation: np.ndarray) -> float:
    """The angle of a rotation matrix (its geodesic distance from identity), degrees.

    Parameters
    ----------
    rotation : (3, 3) float

    Returns
    -------
    float in [0, 180]
    """
    rotation = _check_rotation("rotation", rotation)
    return math.degrees(math.acos(float(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0))))


def yaw_deg_of(rotation: np.ndarray) -> float:
    """Heading of a rotation about z (counter-clockwise), degrees: ``atan2(R10, R00)``."""
    rotation = _check_rotation("rotation", rotation)
    return math.degrees(math.atan2(rotation[1, 0], rotation[0, 0]))


def kabsch(a: np.ndarray, b: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """The rotation ``R`` minimising ``sum_i w_i |a_i - R b_i|^2`` (Kabsch / Umeyama, no scale).

    Parameters
    ----------
    a, b : (k, 3) float
        Corresponding directions (here unit plane normals), ``k >= 2`` and not all parallel
        for a unique answer.
    weights : (k,) float, optional
        Non-negative; equal by default.

    Returns
    -------
    (3, 3) float64
        A proper rotation (``det = +1``).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape != b.shape or len(a) < 1:
        raise ValueError(f"a and b must have the same shape (k, 3), got {a.shape} and {b.shape}")
    w = np.ones(len(a)) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (len(a),) or np.any(w < 0) or not np.all(np.isfinite(w)):
        raise ValueError(f"weights must be {len(a)} finite numbers >= 0, got {weights!r}")
    covariance = (a * w[:, None]).T @ b                   # sum w a b^T
    u, _, vt = np.linalg.svd(covariance)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


@dataclass(frozen=True)
class RelativePose:
    """Frame b's pose in frame a: ``p_a = rotation @ p_b + translation``.

    Attributes
    ----------
    rotation : (3, 3) float64
    translation : (3,) float64, metres
    rotation_axes_from_planes : int
        3 (two or more non-parallel normals fixed the rotation), 2 (one plane: its normal's
        tilt from the planes, the turn about it from the prior) or 0 (no plane: the prior).
    translation_axes_from_planes : int
        Rank of the matched normals (0-3): how many translation components the offsets fixed;
        the others are the prior's.
    n_planes : int
        Plane pairs used.
    normal_residual_deg : float or None
        Largest angle between ``n_a`` and ``R n_b`` over the pairs, degrees.
    offset_residual_m : float or None
        Largest ``|d_b - d_a - n_a . t|`` over the pairs, metres.
    """

    rotation: np.ndarray
    translation: np.ndarray
    rotation_axes_from_planes: int
    translation_axes_from_planes: int
    n_planes: int
    normal_residual_deg: float | None = None
    offset_residual_m: float | None = None

    def to_dict(self) -> dict:
        """JSON-ready (rotation as a nested list)."""
        return {"rotation": self.rotation.tolist(),
                "translation_m": [float(v) for v in self.translation],
                "rotation_axes_from_planes": self.rotation_axes_from_planes,
                "translation_axes_from_planes": self.translation_axes_from_planes,
                "n_planes": self.n_planes, "normal_residual_deg": self.normal_residual_deg,
                "offset_residual_m": self.offset_residual_m}


def _as_planes(name: str, value) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64).reshape(-1, 4) if np.size(value) else \
        np.zeros((0, 4))
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite [A, B, C, D] rows")
    norms = np.linalg.norm(array[:, :3], axis=1)
    if np.any(norms < 1e-9):
        raise ValueError(f"{name} has a plane with a zero normal")
    return array / norms[:, None]


def estimate_relative_pose(planes_a: np.ndarray, planes_b: np.ndarray, *,
                           prior_rotation: np.ndarray | None = None,
                           prior_translation: np.ndarray | None = None,
                           weights: np.ndarray | None = None,
                           min_angle_deg: float = 20.0) -> RelativePose:
    """Frame b's pose in frame a from planes matched between the two (module docstring).

    Parameters
    ----------
    planes_a, planes_b : (k, 4) float
        Row ``i`` of both is the same surface: ``[A, B, C, D]`` with ``A x + B y + C z + D = 0``
        in frame a and in frame b (normalised here; the normals must point the same way
        relative to the surface in both, e.g. towards the sensors).
    prior_rotation : (3, 3) float, optional
        The rotation to fall back on for what the normals do not fix (identity by default).
    prior_translation : (3,) float, optional, metres
        The same for the translation (zero by default).
    weights : (k,) float, optional
        Per pair, for Kabsch and the least squares (equal by default).
    min_angle_deg : float, degrees
        Normals closer than this to parallel do not count as fixing a further axis.

    Returns
    -------
    RelativePose
    """
    a, b = _as_planes("planes_a", planes_a), _as_planes("planes_b", planes_b)
    if a.shape != b.shape:
        raise ValueError(f"planes_a and planes_b must pair up row by row, got {len(a)} and "
                         f"{len(b)} planes")
    if not 0 < min_angle_deg < 90:
        raise ValueError(f"min_angle_deg must be in (0, 90), got {min_angle_deg!r}")
    r0 = np.eye(3) if prior_rotation is None else _check_rotation("prior_rotation",
                                                                  prior_rotation)
    t0 = np.zeros(3) if prior_translation is None else _check_vector("prior_translation",
                                                                     prior_translation)
    w = np.ones(len(a)) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (len(a),) or np.any(w <= 0) or not np.all(np.isfinite(w)):
        raise ValueError(f"weights must be {len(a)} finite numbers > 0, got {weights!r}")
    if len(a) == 0:
        return RelativePose(r0, t0, 0, 0, 0)

    na, nb = a[:, :3], b[:, :3]
    # Rank of the normals: singular values of unit rows; two rows alpha apart have
    # s_min = sqrt(1 - cos alpha).
    threshold = math.sqrt(1.0 - math.cos(math.radians(min_angle_deg)))
    singular = np.linalg.svd(na, compute_uv=False)
    rank = int(np.sum(singular >= threshold))
    if rank >= 2:
        rotation, rotation_axes = kabsch(na, nb, w), 3
    else:
        # One direction: tilt the prior so that the (mean) normal matches; keep its turn.
        mean_b = (r0 @ (nb * w[:, None]).sum(axis=0))
        mean_a = (na * w[:, None]).sum(axis=0)
        rotation = rotation_between(mean_b / np.linalg.norm(mean_b),
                                    mean_a / np.linalg.norm(mean_a)) @ r0
        rotation_axes = 2

    # n_a . t = d_b - d_a, solved in the subspace the normals span; the prior elsewhere.
    sw = np.sqrt(w / w.max())
    design = na * sw[:, None]
    target = (b[:, 3] - a[:, 3] - na @ t0) * sw
    u, s, vt = np.linalg.svd(design, full_matrices=False)
    keep = s >= threshold * sw.max()
    translation = t0 + vt[keep].T @ ((u[:, keep].T @ target) / s[keep])

    turned = nb @ rotation.T
    normal_residual = float(np.degrees(np.arccos(np.clip(np.sum(turned * na, axis=1),
                                                         -1, 1))).max())
    offset_residual = float(np.abs(b[:, 3] - a[:, 3] - na @ translation).max())
    return RelativePose(rotation, translation, rotation_axes, int(keep.sum()), len(a),
                        normal_residual, offset_residual)


def refine_icp(points_b: np.ndarray, points_a: np.ndarray, normals_a: np.ndarray,
               rotation: np.ndarray, translation: np.ndarray, *, iterations: int = 15,
               max_distance_m: float = 0.10, trim_fraction: float = 0.8,
               free: tuple[bool, bool, bool, bool, bool, bool] = (True,) * 6,
               min_eigen_ratio: float = 1e-2) -> tuple[np.ndarray, np.ndarray]:
    """Refine ``p_a = R p_b + t`` by point-to-plane ICP (Chen and Medioni), numpy + scipy.

    Each iteration pairs every point of b (moved by the current pose) with its nearest point
    of a (a k-d tree), keeps the pairs nearer than ``max_distance_m`` and, of those, the
    ``trim_fraction`` nearest (the frames overlap only in part), and solves the linearised
    ``sum ((R p + t - q) . n_q)^2`` for a small rotation and translation.

    Parameters
    ----------
    points_b : (m, 3) float, metres, frame b
    points_a : (n, 3) float, metres, frame a
    normals_a : (n, 3) float
        Unit normal at each point of a (its plane's).
    rotation, translation : (3, 3) and (3,) float
        The starting pose (from :func:`estimate_relative_pose`).
    iterations : int
    max_distance_m : float, metres
    trim_fraction : float in (0, 1]
    free : 6 bools
        Which of (rotation about x, y, z, translation along x, y, z) may change; e.g. only
        ``(False, False, True, True, True, True)`` in levelled frames, whose tilt is fixed.
    min_eigen_ratio : float
        Directions of the normal equations with an eigenvalue below this share of the largest
        are left where the starting pose put them (the points do not constrain them).

    Returns
    -------
    rotation : (3, 3) float64
    translation : (3,) float64, metres
        Unchanged when fewer than 6 pairs are found.
    """
    from scipy.spatial import cKDTree

    pb = np.asarray(points_b, dtype=np.float64).reshape(-1, 3)
    pa = np.asarray(points_a, dtype=np.float64).reshape(-1, 3)
    na = np.asarray(normals_a, dtype=np.float64).reshape(-1, 3)
    if len(na) != len(pa):
        raise ValueError(f"normals_a must have one row per point of points_a ({len(pa)}), "
                         f"got {len(na)}")
    rotation = _check_rotation("rotation", rotation).copy()
    translation = _check_vector("translation", translation).copy()
    if not 0 < trim_fraction <= 1:
        raise ValueError(f"trim_fraction must be in (0, 1], got {trim_fraction!r}")
    if not max_distance_m > 0:
        raise ValueError(f"max_distance_m must be > 0, got {max_distance_m!r}")
    mask = np.asarray(free, dtype=bool)
    if mask.shape != (6,):
        raise ValueError(f"free must be 6 bools, got {free!r}")
    if len(pb) < 6 or len(pa) < 6 or not mask.any():
        return rotation, translation
    tree = cKDTree(pa)
    for _ in range(iterations):
        moved = pb @ rotation.T + translation
        distance, index = tree.query(moved, distance_upper_bound=max_distance_m)
        ok = np.isfinite(distance)
        if ok.sum() < 6:
            break
        p, q, n = moved[ok], pa[index[ok]], na[index[ok]]
        residual = np.sum((p - q) * n, axis=1)
        order = np.argsort(np.abs(residual))[:max(6, int(trim_fraction * len(residual)))]
        p, n, residual = p[order], n[order], residual[order]
        jacobian = np.column_stack([np.cross(p, n), n])[:, mask]
        # Directions the surfaces do not constrain (along parallel walls, across a floor) have
        # near-zero curvature: no step there, rather than one driven by the overlap's edges.
        eigenvalues, eigenvectors = np.linalg.eigh(jacobian.T @ jacobian)
        good = eigenvalues > min_eigen_ratio * eigenvalues.max()
        gradient = eigenvectors.T @ (jacobian.T @ -residual)
        step = eigenvectors[:, good] @ (gradient[good] / eigenvalues[good])
        full = np.zeros(6)
        full[mask] = step
        omega, delta = full[:3], full[3:]
        angle = float(np.linalg.norm(omega))
        if angle > 0:
            k = omega / angle
            kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
            increment = np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * (kx @ kx)
        else:
            increment = np.eye(3)
        rotation = increment @ rotation
        translation = increment @ translation + delta
        if angle < 1e-6 and np.linalg.norm(delta) < 1e-6:
            break
    return rotation, translation


# ------------------------------------------------------------------ wall segment ends

@dataclass(frozen=True)
class SegmentEnd:
    """One end of a wall plane's segment in a frame's levelled frame.

    Attributes
    ----------
    plane : int
        Index of the plane (in the list given to :func:`wall_segment_ends`).
    point : (2,) float64, metres
        The end on the wall's line, levelled frame (x, y).
    outward : (2,) float64
        Unit vector along the wall pointing away from the segment.
    kind : str
        ``"end"`` (the surface ends there: an edge, a corner), ``"border"`` (the image border
        cuts it), ``"range"`` (the sensor's range does), ``"occluded"`` (a nearer object
        hides what follows) or ``"missing"`` (no data beside it, within range: had the
        surface gone on, the sensor would have seen it). ``"end"`` and ``"missing"`` are used
        for the pose (:attr:`real`).
    n_points : int
        Points of the segment.
    """

    plane: int
    point: np.ndarray
    outward: np.ndarray
    kind: str
    n_points: int

    @property
    def real(self) -> bool:
        """Whether the end is the surface's own (``kind`` ``"end"`` or ``"missing"``)."""
        return self.kind in ("end", "missing")

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {"plane": self.plane, "point_m": [float(v) for v in self.point],
                "outward": [float(v) for v in self.outward], "kind": self.kind,
                "n_points": self.n_points}


@dataclass(frozen=True)
class SegmentEndParams:
    """How :func:`wall_segment_ends` finds a wall plane's segments and classifies their ends.

    Parameters
    ----------
    distance_m : float, metres
        A vertex within this of the plane is on it (and within this of the floor, on the floor).
    gap_m : float, metres
        A wider gap along the wall between its points splits it into segments.
    min_points : int
        Points a segment needs.
    end_rank : int
        A segment's ends are its ``end_rank``-th extreme points (robust to a stray point).
    band_m : float, metres
        The points within this of an end are its edge; the border test looks this far beyond.
    border_margin : float, image units (tangent of the angle)
        Beyond the edge, within this of the frame's image border counts as outside the image.
    border_fraction : float in (0, 1)
        The end is ``"border"`` when more than this share of the edge is outside.
    range_margin_m : float, metres
        The end is ``"range"`` when an edge point's depth is within this of the frame's
        largest.
    occlusion_radius : float, image units
        What the image shows beside an edge point: the vertices within this in the image.
    occluder_margin_m : float, metres
        An occluder is nearer to the sensor than the wall along its ray by more than this, and
        more than twice this from the edge point.
    occluded_fraction : float in (0, 1)
        The end is ``"occluded"`` when more than this share of the (up to 64) edge points
        examined has an occluder beside it.
    """

    distance_m: float = 0.03
    gap_m: float = 0.08
    min_points: int = 200
    end_rank: int = 10
    band_m: float = 0.03
    border_margin: float = 0.015
    border_fraction: float = 0.25
    range_margin_m: float = 0.1
    occlusion_radius: float = 0.03
    occluder_margin_m: float = 0.05
    occluded_fraction: float = 0.3

    def __post_init__(self) -> None:
        for name in ("distance_m", "gap_m", "band_m", "border_margin", "occlusion_radius"):
            _check_positive(self, name)
        if self.end_rank < 1 or self.min_points < self.end_rank:
            raise ValueError(f"SegmentEndParams needs 1 <= end_rank <= min_points, got "
                             f"{self.end_rank} and {self.min_points}")


@dataclass
class _FrameView:
    """What every end's test reads of one frame: its vertices in front of the sensor, their
    image coordinates (``x / -z``, ``y / -z``) and that image's extent, the largest depth,
    each vertex's height above the floor, and a k-d tree of the image (built when first
    needed)."""

    vertices: np.ndarray
    image: np.ndarray
    lo_image: np.ndarray
    hi_image: np.ndarray
    max_depth: float
    height: np.ndarray
    off_floor: np.ndarray
    _tree: object = None

    @classmethod
    def of(cls, vertices: np.ndarray, floor: np.ndarray, distance_m: float) -> _FrameView:
        image = vertices[:, :2] / -vertices[:, 2:3]
        height = vertices @ floor[:3] + floor[3]                # above the floor, metres
        return cls(vertices, image, image.min(axis=0), image.max(axis=0),
                   float(-vertices[:, 2].min()), height, np.abs(height) > distance_m)

    @property
    def tree(self):
        if self._tree is None:
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.image)
        return self._tree


def _wall_points(view: _FrameView, planes: np.ndarray, j: int, min_height_m: float,
                 distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The vertices near plane ``j`` (``(n,) bool``) and the indices of those that are its
    wall's: above the floor and nearer to it than to any crossing plane."""
    normal, offset = planes[j, :3], planes[j, 3]
    distance = np.abs(view.vertices @ normal + offset)
    near_plane = distance < distance_m
    on_plane = near_plane & (view.height > min_height_m)
    for other in planes:
        # a crossing surface's strip along this plane (at a corner) is not this wall:
        # each point goes to the nearer of the two
        if abs(other[:3] @ normal) < math.cos(math.radians(20.0)):
            on_plane &= np.abs(view.vertices @ other[:3] + other[3]) >= distance
    return near_plane, np.flatnonzero(on_plane)


def _segments(index: np.ndarray, t: np.ndarray, params: SegmentEndParams):
    """The runs of a wall's points along it (``t``, metres) split at gaps over ``gap_m``,
    those of at least ``min_points``: ``(indices, t)`` each, sorted along the wall."""
    order = np.argsort(t)
    index, t = index[order], t[order]
    cuts = np.flatnonzero(np.diff(t) > params.gap_m) + 1
    for run_index, run_t in zip(np.split(index, cuts), np.split(t, cuts)):
        if len(run_t) >= params.min_points:
            yield run_index, run_t


def _beyond_border(view: _FrameView, edge: np.ndarray, outward_cam: np.ndarray,
                   params: SegmentEndParams) -> bool:
    """Does the image border cut the wall at this end? A step of ``band_m`` beyond the edge,
    seen in the image: outside it (or behind the sensor) for more than ``border_fraction`` of
    the edge (a vertical edge may still reach the top row)."""
    beyond = view.vertices[edge] + params.band_m * outward_cam
    with np.errstate(divide="ignore", invalid="ignore"):
        beyond_image = beyond[:, :2] / -beyond[:, 2:3]
    outside = (beyond[:, 2] >= 0) | np.any(
        (beyond_image < view.lo_image + params.border_margin)
        | (beyond_image > view.hi_image - params.border_margin), axis=1)
    return bool(outside.mean() > params.border_fraction)


def _beside_edge(view: _FrameView, edge: np.ndarray, near_plane: np.ndarray,
                 normal: np.ndarray, offset: float, params: SegmentEndParams
                 ) -> tuple[int, int, int]:
    """What the image shows right beside (up to 64 of) the edge points: for each, the nearest
    vertex on neither this wall nor the floor. Returns ``(examined, seen, nearer)``: edge
    points examined, with such a vertex, and with one nearer to the sensor than the wall
    along its ray by over ``occluder_margin_m`` and apart from the edge (not a crossing wall's
    continuation at a corner)."""
    vertices = view.vertices
    pick = np.linspace(0, len(edge) - 1, min(len(edge), 64)).astype(np.int64)
    _, near = view.tree.query(view.image[edge][pick], k=min(len(vertices), 1024),
                              distance_upper_bound=params.occlusion_radius)
    valid = near < len(vertices)
    near = np.where(valid, near, 0)
    valid &= ~near_plane[near] & view.off_floor[near]
    first = np.argmax(valid, axis=1)
    seen = valid[np.arange(len(pick)), first]
    q = vertices[near[np.arange(len(pick)), first][seen]]
    denominator = q @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = -offset / denominator     # the wall at scale * q
    nearer = (denominator * offset < 0) & \
        ((scale - 1.0) * np.linalg.norm(q, axis=1) > params.occluder_margin_m) & \
        (np.linalg.norm(q - vertices[edge[pick][seen]], axis=1) > 2.0 * params.occluder_margin_m)
    return len(pick), len(q), int(nearer.sum())


def _end_kind(view: _FrameView, edge: np.ndarray, outward_cam: np.ndarray,
              near_plane: np.ndarray, normal: np.ndarray, offset: float,
              params: SegmentEndParams) -> str:
    """``SegmentEnd.kind`` of one end from its edge points (see :func:`wall_segment_ends`)."""
    if _beyond_border(view, edge, outward_cam, params):
        return "border"
    examined, seen, nearer = _beside_edge(view, edge, near_plane, normal, offset, params)
    if nearer > params.occluded_fraction * examined:
        return "occluded"
    if -view.vertices[edge, 2].min() > view.max_depth - params.range_margin_m:
        return "range"
    return "missing" if seen < 0.5 * examined else "end"


def wall_segment_ends(vertices_cam: np.ndarray, planes_cam: np.ndarray,
                      rotation_cam_to_lev: np.ndarray, floor_cam: np.ndarray, *,
                      indices: list[int] | None = None,
                      params: SegmentEndParams | None = None,
                      walls: WallParams | None = None) -> list[SegmentEnd]:
    """The segment ends of a frame's wall planes, each classified as physical or not.

    A wall plane's points (the frame's vertices within ``params.distance_m`` of it, at least
    ``walls.min_height_m`` above the floor, nearer to it than to a crossing plane) are
    projected on the wall's horizontal line and split where they leave a gap of more than
    ``gap_m``; each run of at least ``min_points`` points is a segment, its ends the
    ``end_rank``-th extreme points (robust to a stray point). The points within ``band_m`` of
    an end are the end's edge. The end is

    * ``"border"`` when, of the edge points moved ``band_m`` further along the wall, more than
      ``border_fraction`` fall within ``border_margin`` (in ``x / -z``, ``y / -z`` image units)
      of the frame's image border (the extent of all its vertices) or beyond;
    * ``"occluded"`` when, for more than ``occluded_fraction`` of (up to 64 of) the edge
      points, the vertex nearest in the image (within ``occlusion_radius``) on neither the
      wall nor the floor is nearer to the sensor than the wall along its ray by more than
      ``occluder_margin_m`` and more than twice that from the edge point (a depth jump towards
      the sensor: something in front hides the rest of the wall, rather than a crossing wall
      going on from it);
    * else ``"range"`` when an edge point's depth is within ``range_margin_m`` of the frame's
      largest depth (the sensor's range cut the wall);
    * else ``"missing"`` when beside most edge points the image shows nothing within
      ``occlusion_radius`` but this wall and the floor (what lies behind the end is out of
      range; had the wall gone on, it would have been seen: a physical end too);
    * ``"end"`` otherwise: what lies beyond is farther away (the surface's edge) or continues
      from it (a corner).

    Parameters
    ----------
    vertices_cam : (n, 3) float, metres
        The frame's vertices, Kinect camera frame (``-z`` forward); the full-resolution frame
        for sharp ends.
    planes_cam : (p, 4) float
        Planes ``[A, B, C, D]``, camera frame, unit normals.
    rotation_cam_to_lev : (3, 3) float
        The frame's levelling rotation (``p_lev = R p_cam``; floor normal to +z).
    floor_cam : (4,) float
        The floor plane, camera frame, unit normal pointing up (towards the sensor).
    indices : list of int, optional
        Which planes to look at (all by default); planes more than 20 deg from vertical are
        skipped anyway.
    params : SegmentEndParams, optional
        The segment and end tests (defaults by default).
    walls : mapping.params.WallParams, optional
        Its ``min_height_m``: a wall's points lower than this above the floor are left out
        (the floor's strip along its foot), as for the wall test.

    Returns
    -------
    list of SegmentEnd
        Two per segment, in plane order.
    """
    params = SegmentEndParams() if params is None else params
    min_height_m = (WallParams() if walls is None else walls).min_height_m
    vertices = np.asarray(vertices_cam, dtype=np.float64).reshape(-1, 3)
    planes = np.asarray(planes_cam, dtype=np.float64).reshape(-1, 4)
    rotation = _check_rotation("rotation_cam_to_lev", rotation_cam_to_lev)
    floor = np.asarray(floor_cam, dtype=np.float64)
    if floor.shape != (4,) or not np.all(np.isfinite(floor)):
        raise ValueError(f"floor_cam must be 4 finite numbers, got {floor_cam!r}")
    vertices = vertices[vertices[:, 2] < -1e-6]            # in front of the sensor
    if len(vertices) == 0 or len(planes) == 0:
        return []
    view = _FrameView.of(vertices, floor, params.distance_m)
    ends: list[SegmentEnd] = []
    for j in range(len(planes)) if indices is None else indices:
        normal, offset = planes[j, :3], planes[j, 3]
        normal_lev = rotation @ normal
        horizontal = np.hypot(normal_lev[0], normal_lev[1])
        if horizontal < math.cos(math.radians(20.0)):
            continue
        n2 = normal_lev[:2] / horizontal
        along = np.array([-n2[1], n2[0]])
        near_plane, index = _wall_points(view, planes, j, min_height_m, params.distance_m)
        if len(index) < params.min_points:
            continue
        t = (vertices[index] @ rotation.T)[:, :2] @ along
        for run_index, run_t in _segments(index, t, params):
            rank = params.end_rank
            for side, value in ((-1.0, run_t[rank - 1]), (1.0, run_t[-rank])):
                edge = run_index[np.abs(run_t - value) <= params.band_m]
                outward_cam = rotation.T @ np.append(side * along, 0.0)
                kind = _end_kind(view, edge, outward_cam, near_plane, normal, offset, params)
                # the wall's line at the sensor's height: n2 . p + offset / horizontal = 0
                point = value * along - (offset / horizontal) * n2
                ends.append(SegmentEnd(int(j), point, side * along, kind, len(run_t)))
    return ends


def along_wall_offset(ends_a: list[SegmentEnd], ends_b: list[SegmentEnd],
                      pairs: list[tuple[int, int]], rotation: np.ndarray,
                      translation: np.ndarray, direction: np.ndarray, *,
                      gate_m: float = 0.3, line_gate_m: float = 0.1,
                      min_cos: float = 0.7) -> tuple[float | None, int]:
    """The translation along ``direction`` that brings b's physical segment ends onto a's.

    An end of b (moved into frame a by ``rotation``, ``translation``) pairs with the nearest
    physical end of a on the matched plane (``pairs``) that points the same way, lies within
    ``line_gate_m`` across the wall and ``gate_m`` along it; each pair gives the shift along
    ``direction`` that closes its gap along the wall, and the answer is their median.

    Parameters
    ----------
    ends_a, ends_b : list of SegmentEnd
        From :func:`wall_segment_ends` on frames a and b (levelled frames).
    pairs : list of (int, int)
        Matched planes: (plane index in a, plane index in b).
    rotation : (2, 2) or (3, 3) float
        b to a, about z (the upper-left 2 x 2 is used).
    translation : (2,) or (3,) float, metres
        b to a (x and y used).
    direction : (2,) or (3,) float
        The direction left open (unit after normalising its x, y).
    gate_m, line_gate_m : float, metres
    min_cos : float
        Ends on walls whose direction is further than this cosine from ``direction`` do not
        count.

    Returns
    -------
    offset : float or None, metres
        None when no pair of physical ends was found.
    n_pairs : int
    """
    r = np.asarray(rotation, dtype=np.float64)[:2, :2]
    t = np.asarray(translation, dtype=np.float64)[:2]
    f = np.asarray(direction, dtype=np.float64)[:2]
    if not np.all(np.isfinite(f)) or np.linalg.norm(f) < 1e-9:
        raise ValueError(f"direction must be a finite non-zero vector, got {direction!r}")
    f = f / np.linalg.norm(f)
    shifts = []
    for plane_a, plane_b in pairs:
        real_a = [e for e in ends_a if e.plane == plane_a and e.real]
        for end_b in (e for e in ends_b if e.plane == plane_b and e.real):
            point = r @ end_b.point + t
            outward = r @ end_b.outward
            best = None
            for end_a in real_a:
                if end_a.outward @ outward < 0.9:
                    continue
                gap = end_a.point - point
                along = float(gap @ end_a.outward)
                across = float(abs(gap @ np.array([-end_a.outward[1], end_a.outward[0]])))
                cos = float(end_a.outward @ f)
                if abs(along) > gate_m or across > line_gate_m or abs(cos) < min_cos:
                    continue
                if best is None or abs(along) < abs(best[0]):
                    best = (along, cos)
            if best is not None:
                shifts.append(best[0] / best[1])
    if not shifts:
        return None, 0
    return float(np.median(shifts)), len(shifts)
