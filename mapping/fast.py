"""The ``fast`` mode of the pipeline: the same floor as the thesis's method, at the sensor's rate.

Where the ``faithful`` pipeline decimates every frame to a few thousand triangles and grows the
floor triangle by triangle (thesis 2.2-2.4), this mode keeps the full-resolution frame and works
on whole arrays:

1. RANSAC for the floor only, with hypotheses scored in one batch on a random subsample of the
   vertices and restricted to floor-like planes (normal within ``max_tilt_deg`` of the camera's
   up axis, below the sensor); the best is refit by least squares on all of its inliers.
2. Floor faces: the faces whose three vertices lie within the plane distance of the floor
   plane (such a face's normal is the floor's, up to the threshold); the floor points are the
   vertices on the plane.
3. Levelling and merging (thesis 2.5) of the floor points into the common map frame.
4. The floor raster of the frame, and the connected component of it that holds the seed (the
   pixel of the floor point nearest the consensus centroid, as in 2.4.1): the region growing of
   2.4 done on the raster. A pixel is floor when its centre lies in a floor face (the rule the
   faithful pipeline's triangle fill follows, so both modes draw the same floor), or, with
   ``raster_rule="points"``, when a floor point falls in it (thesis 2.6 read literally; it
   widens the floor by up to a pixel along its edge). Under the face-centre rule a pixel
   amid floor points (all 3 x 3 around it hold some) is floor without a test; the others are
   found exactly, from the few floor faces whose corners lie on both sides of a pixel-centre
   line along x and along y (:func:`_floor_faces_over_centres`, one integer code per floor
   point gathered once per face corner).

The per-vertex work is float32 (the frame's own precision) with no float64 copy of the frame:
plane distances, the refit's moments around a point near the floor's centroid, map positions
relative to the frame's translation in whole pixels; the exact face test is float64.
5. An incremental map (:class:`IncrementalFloorMap`): each frame's component is OR-ed into one
   raster that grows as needed, so a capture costs linearly in its frames (the thesis's step 2.8
   recomputes the contour over all earlier frames and grows quadratically).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy import ndimage

from kinect_model.errors import NoFloorFound
from mapping.contour import Raster
from mapping.floor import levelling_rotation
from mapping.merge import rotation_z

__all__ = ["FastParams", "FastFrameResult", "IncrementalFloorMap", "fit_floor_fast",
           "map_frame_fast"]


#: Index offsets of the second and third points of a local RANSAC triple (in a 640-wide
#: organised frame: from the same row a few pixels on to a few rows down).
LOCAL_STEP = (20, 3000)


@dataclass(frozen=True)
class FastParams:
    """Parameters of the fast mode.

    Parameters
    ----------
    distance_threshold_m : float
        RANSAC inlier distance and floor-face distance (the thesis's RANSAC threshold).
    subsample : int
        Vertices the hypotheses are scored on.
    hypotheses : int
        RANSAC hypotheses drawn, scored in one batch.
    refits : int
        Least-squares refits of the best hypothesis on all of its inliers.
    max_tilt_deg : float
        A floor's normal lies within this angle of the camera's up axis (+y).
    min_floor_fraction : float
        The floor's consensus on the subsample must be at least this share.
    pixel_size_m : float
        Raster pixel (thesis 2.6).
    connectivity : {4, 8}
        Pixel connectivity of the region kept around the seed.
    raster_rule : {"face_centres", "points"}
        Which pixels a frame's floor marks: those whose centre lies in a floor face, or those
        holding a floor point.
    min_island_area_m2 : float, square metres
        The other connected regions of the frame's floor raster at least this large are floor
        too (0: only the seed's, the thesis's one region). :func:`fast_params_from` takes the
        faithful mode's ``RegionGrowingParams.min_island_area_m2`` when its ``noise_band`` is
        on, so both modes keep the same patches of floor cut off from the seed's (issue 19).
    """

    distance_threshold_m: float = 0.015
    subsample: int = 3000
    hypotheses: int = 128
    refits: int = 1
    max_tilt_deg: float = 45.0
    min_floor_fraction: float = 0.02
    pixel_size_m: float = 0.05
    connectivity: int = 8
    raster_rule: str = "face_centres"
    min_island_area_m2: float = 0.0

    def __post_init__(self) -> None:
        positive = ("distance_threshold_m", "pixel_size_m", "max_tilt_deg")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"FastParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("subsample", "hypotheses"):
            if int(getattr(self, name)) < 3:
                raise ValueError(f"FastParams.{name} must be >= 3, got {getattr(self, name)!r}")
        if not 0 <= self.min_floor_fraction < 1:
            raise ValueError("FastParams.min_floor_fraction must be in [0, 1), got "
                             f"{self.min_floor_fraction!r}")
        if self.raster_rule not in ("face_centres", "points"):
            raise ValueError("FastParams.raster_rule must be 'face_centres' or 'points', got "
                             f"{self.raster_rule!r}")
        if self.connectivity not in (4, 8):
            raise ValueError(f"FastParams.connectivity must be 4 or 8, got {self.connectivity!r}")
        if not (isinstance(self.min_island_area_m2, (int, float))
                and not isinstance(self.min_island_area_m2, bool)
                and math.isfinite(self.min_island_area_m2) and self.min_island_area_m2 >= 0):
            raise ValueError("FastParams.min_island_area_m2 must be a finite number >= 0, got "
                             f"{self.min_island_area_m2!r}")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True, eq=False)
class FastFrameResult:
    """One frame mapped in fast mode.

    Attributes
    ----------
    floor_plane : (4,) float
        ``[A, B, C, D]`` in the camera frame, unit normal towards the sensor (D > 0).
    n_floor_faces : int
    floor_xy : (k, 2) float32 or None, metres
        The floor points of the kept region, map frame (``keep_points=True`` only).
    cells : (c, 2) int64
        ``(ix, iy)`` map cells of the kept region: ``x in [ix p, (ix + 1) p)``.
    """

    floor_plane: np.ndarray
    n_floor_faces: int
    floor_xy: np.ndarray | None
    cells: np.ndarray


def _plane_from_triples(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals ``(k, 3)`` and offsets ``(k,)`` of the planes through point triples."""
    normals = np.cross(points[:, 1] - points[:, 0], points[:, 2] - points[:, 0])
    norms = np.linalg.norm(normals, axis=1)
    norms[norms == 0] = np.inf  # degenerate triples get a zero normal and never win
    normals /= norms[:, None]
    offsets = -np.einsum("ij,ij->i", normals, points[:, 0])
    flip = offsets < 0  # normal towards the sensor at the origin: D >= 0
    normals[flip] *= -1
    offsets[flip] *= -1
    return normals, offsets


def _as_points(vertices: np.ndarray) -> np.ndarray:
    """The vertices as a C-contiguous ``(n, 3)`` float32 array (no copy when they are one)."""
    vertices = np.asarray(vertices)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must be (n, 3), got shape {vertices.shape}")
    return np.ascontiguousarray(vertices, dtype=np.float32)


#: How close to a pixel-centre line (in pixels) a floor point counts as on it
#: (:func:`_floor_faces_over_centres`): well above the float32 rounding of its map position.
_ON_LINE = 1e-4

#: Rows per block of the blocked float32 sums (:func:`_column_sums`, :func:`_minus`).
_BLOCK = 256


def _column_sums(points: np.ndarray) -> np.ndarray:
    """``(3,)`` float64 column sums of C-contiguous ``(n, 3)`` float32 ``points``.

    Blocked: each of ``3 * _BLOCK`` float32 accumulators sums one column over every
    ``_BLOCK``-th row (a reduction over the rows of an ``(n / _BLOCK, 3 * _BLOCK)`` view, fast
    in numpy), then the accumulators are added in float64; far more accurate than one float32
    accumulator per column, as fast, and without a float64 copy.
    """
    whole = len(points) // _BLOCK * _BLOCK
    sums = points[:whole].reshape(-1, 3 * _BLOCK).sum(axis=0).reshape(_BLOCK, 3)
    return sums.sum(axis=0, dtype=np.float64) + points[whole:].sum(axis=0, dtype=np.float64)


def _minus(points: np.ndarray, point: np.ndarray) -> np.ndarray:
    """``points - point`` for C-contiguous ``(n, 3)`` float32 ``points`` and a ``(3,)`` point,
    on rows of ``3 * _BLOCK`` values (numpy's broadcasting over rows of 3 is slow)."""
    point = point.astype(points.dtype)
    out = np.empty_like(points)
    whole = len(points) // _BLOCK * _BLOCK
    np.subtract(points[:whole].reshape(-1, 3 * _BLOCK), np.tile(point, _BLOCK),
                out=out[:whole].reshape(-1, 3 * _BLOCK))
    np.subtract(points[whole:], point, out=out[whole:])
    return out


def _refit(points: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane of ``points`` (n, 3) float32: the normal of least variance.

    The points are first moved by ``reference`` (3,), a point near their centroid, so that the
    float32 sums for their mean (:func:`_column_sums`) and scatter matrix (one BLAS product)
    add small numbers and lose nothing that matters here (no float64 copy of the points).
    """
    n = len(points)
    reference = reference.astype(np.float32).astype(np.float64)
    centred = _minus(points, reference)
    mean = _column_sums(centred) / n
    moments = (centred.T @ centred).astype(np.float64) / n
    _, vectors = np.linalg.eigh(moments - np.outer(mean, mean))
    normal = vectors[:, 0]
    offset = -float(normal @ (mean + reference))
    if offset < 0:
        normal, offset = -normal, -offset
    return normal, offset


def _signed_distance(points: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """``points @ normal + offset`` in float32, ``(n,)`` metres (points float32)."""
    distance = points @ normal.astype(np.float32)
    distance += np.float32(offset)
    return distance


def _near_plane(points: np.ndarray, normal: np.ndarray, offset: float,
                threshold_m: float) -> np.ndarray:
    """``(n,)`` bool: the points within ``threshold_m`` of the plane."""
    distance = _signed_distance(points, normal, offset)
    np.abs(distance, out=distance)
    return distance < np.float32(threshold_m)


def _fit_plane(vertices: np.ndarray, points: np.ndarray, params: FastParams, rng
               ) -> tuple[np.ndarray, float]:
    """The floor plane ``(normal (3,) float64, offset)`` by batched RANSAC and refits.

    ``vertices`` are the caller's array (the hypotheses' triples are read from it in its own
    precision), ``points`` the same coordinates as float32 (:func:`_as_points`).
    """
    rng = np.random.default_rng(rng)
    n = len(points)
    if n < 3:
        raise NoFloorFound(f"a frame of {n} points has no floor")
    sample = points.take(rng.integers(0, n, size=min(params.subsample, n)), axis=0)
    # Half the hypotheses from three random points anywhere (the thesis's 2.3.1), half from
    # three points close in the file's vertex order, which in a mesh means close in space:
    # such a triple lies on the floor about as often as one point does, where three random
    # points all do only (floor share)^3 of the time, so a frame with little floor in view
    # still gets floor hypotheses.
    n_global = params.hypotheses // 2
    anywhere = vertices[rng.integers(0, n, size=(n_global, 3))]
    first = rng.integers(0, n, size=params.hypotheses - n_global)
    steps = rng.integers(LOCAL_STEP[0], LOCAL_STEP[1], size=(len(first), 2))
    local = vertices[np.column_stack([first, (first[:, None] + steps) % n])]
    triples = np.concatenate([anywhere, local]).astype(np.float64)
    normals, offsets = _plane_from_triples(triples)
    # floor-like: the normal close to the camera's up axis (+y) and the plane below the sensor
    floor_like = normals[:, 1] >= math.cos(math.radians(params.max_tilt_deg))
    if not floor_like.any():
        raise NoFloorFound("no floor-like plane among the RANSAC hypotheses")
    normals, offsets = normals[floor_like], offsets[floor_like]
    # (h, s): one row per hypothesis, so the support is a reduction along contiguous rows
    distances = normals.astype(np.float32) @ sample.T
    distances += offsets.astype(np.float32)[:, None]
    np.abs(distances, out=distances)
    support = np.count_nonzero(distances < np.float32(params.distance_threshold_m), axis=1)
    best = int(np.argmax(support))
    if support[best] < max(1.0, params.min_floor_fraction * len(sample)):
        raise NoFloorFound(f"the best floor-like plane holds {support[best]} of {len(sample)} "
                           "sampled points")
    normal, offset = normals[best], float(offsets[best])
    # near the inliers' centroid: the centroid of the best hypothesis's sampled inliers
    reference = sample[distances[best] < params.distance_threshold_m].mean(axis=0,
                                                                           dtype=np.float64)
    for _ in range(params.refits):
        inliers = np.compress(_near_plane(points, normal, offset, params.distance_threshold_m),
                              points, axis=0)
        if len(inliers) < 3:  # (float32 rounding could move the sample's last few out)
            break
        normal, offset = _refit(inliers, reference)
    return normal, offset


def fit_floor_fast(vertices: np.ndarray, params: FastParams, rng) -> tuple[np.ndarray, np.ndarray]:
    """The floor plane of a frame by batched RANSAC over floor-like hypotheses.

    The hypotheses are scored on a random subsample of ``params.subsample`` vertices; the
    best is refit by least squares on all of its inliers (``params.refits`` times). Distances
    are computed in float32.

    Parameters
    ----------
    vertices : (n, 3) float, camera frame, metres
    params : FastParams
    rng : Generator or int

    Returns
    -------
    plane : (4,) float64
        ``[A, B, C, D]``, unit normal towards the sensor.
    inliers : (n,) bool
        Vertices within ``distance_threshold_m`` of the plane.

    Raises
    ------
    NoFloorFound
        When no floor-like plane gathers ``min_floor_fraction`` of the subsample.
    """
    vertices = np.asarray(vertices)
    points = _as_points(vertices)
    normal, offset = _fit_plane(vertices, points, params, rng)
    inliers = _near_plane(points, normal, offset, params.distance_threshold_m)
    return np.append(normal, offset), inliers


def map_frame_fast(vertices: np.ndarray, faces: np.ndarray, translation_m, rotation_deg: float,
                   params: FastParams, rng, *, keep_points: bool = False) -> FastFrameResult:
    """Map one frame in fast mode: its floor region in the common map frame.

    Parameters
    ----------
    vertices : (n, 3) float, camera frame, metres
    faces : (m, 3) int
    translation_m : (2,) float
        The frame's odometry translation into the map frame (thesis 2.5).
    rotation_deg : float
        The frame's rotation about z into the map frame.
    params : FastParams
    rng : Generator or int
    keep_points : bool
        Also return the region's floor points (``floor_xy``); off by default, the map needs
        only the cells.

    Raises
    ------
    NoFloorFound
    """
    vertices = np.asarray(vertices)
    points = _as_points(vertices)
    normal, offset = _fit_plane(vertices, points, params, rng)
    faces = np.asarray(faces)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must be (m, 3), got shape {faces.shape}")
    plane = np.append(normal, offset)
    to_map = rotation_z(rotation_deg) @ levelling_rotation(normal)
    shift = np.asarray(translation_m, dtype=np.float64)
    inliers = _near_plane(points, normal, offset, params.distance_threshold_m)
    # the floor points: every vertex on the floor plane (each is a corner of some face; those
    # whose faces all reach off the plane sit on the floor's edge, still floor), in the
    # levelled and turned frame: rows x, y and height, one float32 BLAS product (the exact
    # face test below redoes its few corners in float64)
    floor_cam = np.compress(inliers, points, axis=0)
    if len(floor_cam) == 0:
        raise NoFloorFound("no face lies on the floor plane")
    floor_x, floor_y, floor_z = to_map.astype(np.float32) @ floor_cam.T   # before the shift
    p = params.pixel_size_m
    # in pixels; the translation split into whole pixels and a fraction, so that the float32
    # values stay small (and precise) wherever the frame sits in the map
    whole = np.floor(shift / p)
    fraction = (shift / p - whole).astype(np.float32)
    scaled = [floor_x / np.float32(p), floor_y / np.float32(p)]
    scaled[0] += fraction[0]
    scaled[1] += fraction[1]
    cell = [np.floor(values) for values in scaled]     # + whole: the floor points' cells
    # the frame's own raster, one pixel of margin around the cells of its floor points
    low = [float(values.min()) - 1 for values in cell]
    x0, y0 = int(low[0] + whole[0]), int(low[1] + whole[1])
    shape = (int(cell[0].max() - low[0]) + 2, int(cell[1].max() - low[1]) + 2)
    at = (cell[0] - np.float32(low[0])).astype(np.intp)
    at *= shape[1]
    at += (cell[1] - np.float32(low[1])).astype(np.intp)   # (k,) flat raster index per point
    holds_point = np.zeros(shape, dtype=bool)
    holds_point.reshape(-1)[at] = True
    corners = [faces[:, 0], faces[:, 1], faces[:, 2]]
    if params.raster_rule == "points":
        n_floor_faces = _floor_faces(inliers, corners)
        local = holds_point
    else:
        n_floor_faces, local = _face_centre_raster(holds_point, inliers, corners, points,
                                                   scaled, to_map, shift, p, (x0, y0))
    if n_floor_faces == 0:
        raise NoFloorFound("no face lies on the floor plane")
    if not local.any():
        raise NoFloorFound(f"no pixel centre lies in any of the {n_floor_faces} floor faces")

    # the region of 2.4 on the raster: the connected component holding the seed, the floor
    # point nearest the centroid of the consensus (2.4.1)
    structure = ndimage.generate_binary_structure(2, 1 if params.connectivity == 4 else 2)
    labels, _ = ndimage.label(local, structure=structure)
    # nearest of a strided sample of the floor points: the seed only picks the region
    # ((x, y, z) is an orthonormal frame: the nearest in the camera frame too)
    stride = max(1, len(floor_x) // 2000)
    near = [values[::stride] - values.mean() for values in (floor_x, floor_y, floor_z)]
    seed = stride * int(np.argmin(near[0] * near[0] + near[1] * near[1] + near[2] * near[2]))
    sx, sy = divmod(int(at[seed]), shape[1])
    seed_label = labels[sx, sy]
    if seed_label == 0:  # the seed point's pixel centre is off the floor: its nearest region
        _, (nx, ny) = ndimage.distance_transform_edt(labels == 0, return_indices=True)
        seed_label = labels[nx[sx, sy], ny[sx, sy]]
    region = labels == seed_label
    if params.min_island_area_m2 > 0:
        sizes = np.bincount(labels.ravel())
        large = sizes * (p * p) >= params.min_island_area_m2 - 1e-12
        large[0] = False
        region |= large[labels]
    kept_cells = np.argwhere(region) + np.array([x0, y0])
    floor_xy = None
    if keep_points:
        # the region's floor points: those in its pixels or in pixels at its edge (whose centre
        # the floor does not reach)
        near_region = ndimage.binary_dilation(region, structure=np.ones((3, 3), bool))
        keep = near_region.reshape(-1)[at]                      # (k,) per floor point
        floor_xy = np.column_stack([floor_x[keep] + np.float32(shift[0]),
                                    floor_y[keep] + np.float32(shift[1])])
    return FastFrameResult(plane, n_floor_faces, floor_xy, kept_cells)


def _floor_faces(inliers: np.ndarray, corners: list) -> int:
    """How many faces have their three corners on the floor plane."""
    on = inliers.take(corners[0])
    on &= inliers.take(corners[1])
    on &= inliers.take(corners[2])
    return int(np.count_nonzero(on))


def _face_centre_raster(holds_point: np.ndarray, inliers: np.ndarray, corners: list,
                        points: np.ndarray, scaled: list, to_map: np.ndarray,
                        shift: np.ndarray, pixel_size_m: float, origin: tuple[int, int]
                        ) -> tuple[int, np.ndarray]:
    """The frame's raster under the face-centre rule: a pixel is floor when its centre lies in
    a floor face.

    A pixel whose 3 x 3 neighbourhood all holds floor points sits inside the dense floor mesh
    of a full-resolution frame: it is floor without a test (a centre that falls in a hole of a
    vertex or two pushed off the plane by noise is still floor, as in the faithful pipeline's
    decimated mesh). Every other pixel is floor when its centre lies in a floor face, found
    exactly (in float64) from the few faces that can hold a centre
    (:func:`_floor_faces_over_centres`).

    Parameters
    ----------
    holds_point : (X, Y) bool
        The frame's raster under the points rule, cell ``(ix - x0, iy - y0)``.
    inliers : (n,) bool
        The vertices on the floor plane.
    corners : three (m,) int
        The faces' corner indices.
    points : (n, 3) float32, camera frame, metres
    scaled : two (k,) float32, pixels
        ``x / p`` and ``y / p`` of the floor points up to a whole number of pixels (their
        fraction of a pixel is right); overwritten.
    to_map : (3, 3) float64
        Camera frame to the map frame's axes.
    shift : (2,) float64, metres
        The frame's translation in the map.
    pixel_size_m : float
    origin : (int, int)
        ``(x0, y0)``: the map cell of raster pixel ``(0, 0)``.

    Returns
    -------
    n_floor_faces : int
    raster : (X, Y) bool
    """
    for values in scaled:
        values -= np.float32(0.5)                # the centre lines at whole numbers
    n_floor_faces, candidates = _floor_faces_over_centres(inliers, corners, *scaled)
    raster = ndimage.binary_erosion(holds_point, structure=np.ones((3, 3), bool))
    if len(candidates):
        # (indexing, not take: take would first copy the whole strided corner column)
        xy = [to_map[:2] @ points.take(corner[candidates], axis=0).astype(np.float64).T
              + shift[:, None] for corner in corners]             # (2, c) each
        cx, cy = _cells_with_centre_inside([c[0] for c in xy], [c[1] for c in xy],
                                           pixel_size_m)
        cx, cy = cx - origin[0], cy - origin[1]
        ok = (cx >= 0) & (cx < raster.shape[0]) & (cy >= 0) & (cy < raster.shape[1])
        raster[cx[ok], cy[ok]] = True
    return n_floor_faces, raster


def _floor_faces_over_centres(inliers: np.ndarray, corners: list, line_x: np.ndarray,
                              line_y: np.ndarray) -> tuple[int, np.ndarray]:
    """The floor faces, and those of them that may hold a pixel centre.

    A floor face has its three corners on the floor plane. A face can hold the centre of a
    pixel only if its corners lie on both sides of the centre's line ``x = (i + 1/2) p`` (or
    on it) and on both sides of its line along y: the index of the centre line below a
    corner, ``floor(x / p - 1/2)``, differs between its corners along both axes. The small
    faces of a full-resolution frame rarely do (a few thousand of a few hundred thousand), so
    only those go to the exact test. A corner within ``_ON_LINE`` pixel of a centre line (the
    float32 values here may put it on the wrong side) gets an index of its own, so that every
    face reaching it from either side is tested (a face whose three corners all lie that
    close to one line is a sliver narrower than a float32 rounding of the map, and skipped).

    Each floor point gets one integer code, its two centre-line indices side by side in its
    bits (the vertices off the plane get -1, all bits set); a face's three codes, gathered
    once, tell both whether it is a floor face (no -1 among them) and whether it straddles
    centre lines (the bits in which its corners' codes differ).

    Parameters
    ----------
    inliers : (n,) bool
        The vertices on the floor plane.
    corners : three (m,) int
        The faces' first, second and third corner indices.
    line_x, line_y : (k,) float32, pixels
        ``x / p - 1/2`` and the same for y, of the floor points (the inliers, in vertex
        order), up to a whole number of pixels: the centre lines are at whole numbers.

    Returns
    -------
    n_floor_faces : int
    candidates : (c,) int64
        Indices of the floor faces that straddle a centre line along x and one along y.
    """
    fields = []
    for values in (line_x, line_y):
        below = np.floor(values)
        on_line = values - below
        on_line = (on_line < _ON_LINE) | (on_line > 1 - _ON_LINE)
        below -= below.min()                   # from 0 up: a frame's floor spans a few metres
        fields.append((below, on_line))
    span = max(float(fields[0][0].max()), float(fields[1][0].max())) + 2
    bits, dtype = (15, np.int32) if span < 2 ** 15 else (31, np.int64)
    own = (1 << bits) - 1                      # the index of a corner on a line
    packed = []
    for below, on_line in fields:
        below[on_line] = own
        packed.append(below.astype(dtype))
    packed[0] <<= bits
    packed[0] |= packed[1]
    code = np.full(len(inliers), -1, dtype=dtype)
    code[inliers] = packed[0]
    c0, c1, c2 = (code.take(corner) for corner in corners)
    off_plane = c0 | c1
    off_plane |= c2                            # negative: a corner off the plane
    on_floor = off_plane >= 0
    n_floor_faces = int(np.count_nonzero(on_floor))
    c1 ^= c0
    c2 ^= c0
    c1 |= c2                                   # the bits in which the corners' codes differ
    straddles = c1 >= (1 << bits)              # along x
    straddles &= on_floor
    c1 &= own
    straddles &= c1 != 0                       # along y
    return n_floor_faces, np.flatnonzero(straddles)


def _cells_with_centre_inside(xs: list[np.ndarray], ys: list[np.ndarray], pixel_size_m: float
                              ) -> tuple[np.ndarray, np.ndarray]:
    """Cells ``(ix, iy)`` whose centre ``((i + 1/2) p)`` lies in one of the triangles.

    Vectorised for the small faces of a full-resolution frame: each triangle is tested against
    the pixel centres inside its bounding box, faces grouped by how many there are per axis
    (usually 1), so a face spanning several pixels is still filled.

    Parameters
    ----------
    xs, ys : three (f,) float arrays each, metres
        The x and y of the triangles' first, second and third corners.
    pixel_size_m : float
    """
    p = pixel_size_m
    lo = [np.minimum(np.minimum(v[0], v[1]), v[2]) for v in (xs, ys)]
    hi = [np.maximum(np.maximum(v[0], v[1]), v[2]) for v in (xs, ys)]
    first = [np.ceil(lo_ / p - 0.5).astype(np.int64) for lo_ in lo]     # first centre inside
    count = np.maximum(np.floor(hi[0] / p - 0.5).astype(np.int64) - first[0],
                       np.floor(hi[1] / p - 0.5).astype(np.int64) - first[1]) + 1
    found_x, found_y = [], []
    if count.size and count.min() == count.max() == 1:            # the usual case
        groups = [(1, slice(None))]
    else:
        groups = [(k, np.flatnonzero(count == k)) for k in np.unique(count[count > 0])]
    for k, group in groups:
        ax, ay = xs[0][group], ys[0][group]
        e1x, e1y = xs[1][group] - ax, ys[1][group] - ay
        e2x, e2y = xs[2][group] - ax, ys[2][group] - ay
        det = e1x * e2y - e1y * e2x
        det[det == 0] = np.nan                                    # degenerate: never inside
        fx, fy = first[0][group], first[1][group]
        if k > 1:
            # every (dx, dy) of the k x k centres at once, one column each (a low-resolution
            # frame's faces span several pixels; a Python loop over them cost more than the test)
            dx, dy = np.divmod(np.arange(int(k) * int(k)), int(k))
            fx, fy = fx[:, None] + dx, fy[:, None] + dy
            ax, ay, e1x, e1y, e2x, e2y, det = (a[:, None] for a in (ax, ay, e1x, e1y, e2x, e2y,
                                                                    det))
        cx = (fx + 0.5) * p - ax
        cy = (fy + 0.5) * p - ay
        u = (cx * e2y - cy * e2x) / det
        v = (e1x * cy - e1y * cx) / det
        inside = (u >= 0) & (v >= 0) & (u + v <= 1)
        found_x.append(fx[inside])
        found_y.append(fy[inside])
    if not found_x:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(found_x), np.concatenate(found_y)


class IncrementalFloorMap:
    """A floor raster in the map frame that grows as frames are added.

    Cell ``(ix, iy)`` covers ``x in [ix p, (ix + 1) p)``, ``y in [iy p, (iy + 1) p)``. Adding a
    frame costs in proportion to its own cells (plus an amortised reallocation when the map
    grows), not to the frames before it.

    Parameters
    ----------
    pixel_size_m : float
    """

    def __init__(self, pixel_size_m: float) -> None:
        if not pixel_size_m > 0:
            raise ValueError(f"pixel_size_m must be > 0, got {pixel_size_m!r}")
        self.pixel_size_m = float(pixel_size_m)
        self._grid = np.zeros((0, 0), dtype=bool)   # indexed [ix - x0, iy - y0]
        self._lo = np.zeros(2, dtype=np.int64)
        self.n_frames = 0

    def add(self, cells: np.ndarray) -> None:
        """Mark ``cells`` ``(c, 2)`` int ``(ix, iy)`` as floor."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        self.n_frames += 1
        if len(cells) == 0:
            return
        self._ensure(cells.min(axis=0), cells.max(axis=0))
        self._grid[cells[:, 0] - self._lo[0], cells[:, 1] - self._lo[1]] = True

    def _ensure(self, lo: np.ndarray, hi: np.ndarray) -> None:
        size = np.array(self._grid.shape, dtype=np.int64)
        if self._grid.size and np.all(lo >= self._lo) and np.all(hi < self._lo + size):
            return
        if self._grid.size:
            new_lo = np.minimum(lo, self._lo)
            new_hi = np.maximum(hi, self._lo + size - 1)
        else:
            new_lo, new_hi = lo, hi
        margin = np.maximum((new_hi - new_lo + 1) // 2, 8)     # grow by half: amortised O(1)
        new_lo, new_hi = new_lo - margin, new_hi + margin
        grid = np.zeros(new_hi - new_lo + 1, dtype=bool)
        if self._grid.size:
            offset = self._lo - new_lo
            grid[offset[0]:offset[0] + size[0], offset[1]:offset[1] + size[1]] = self._grid
        self._grid, self._lo = grid, new_lo

    @property
    def area_m2(self) -> float:
        return float(self._grid.sum()) * self.pixel_size_m ** 2

    def to_raster(self) -> Raster:
        """The map as a :class:`~mapping.contour.Raster` (row 0 at the largest y), cropped."""
        if not self._grid.any():
            raise NoFloorFound("the map holds no floor")
        xs, ys = np.nonzero(self._grid)
        x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
        crop = self._grid[x0:x1 + 1, y0:y1 + 1]
        mask = np.ascontiguousarray(crop.T[::-1])               # rows: y descending; cols: x
        p = self.pixel_size_m
        origin = (float((self._lo[0] + x0) * p), float((self._lo[1] + y1 + 1) * p))
        return Raster(mask, origin, p)


def fast_params_from(params) -> FastParams:
    """The fast mode's parameters from a :class:`~mapping.params.PipelineParams`: the same
    RANSAC distance, floor tilt limit and pixel size as the faithful pipeline."""
    growing = params.region_growing
    return FastParams(distance_threshold_m=params.ransac.distance_threshold_m,
                      max_tilt_deg=params.floor.max_tilt_deg,
                      pixel_size_m=params.raster.pixel_size_m,
                      min_island_area_m2=growing.min_island_area_m2 if growing.noise_band
                      else 0.0)


_FREED_MEMORY_KEPT = False


def _keep_freed_memory() -> bool:
    """Ask glibc to keep freed arrays for reuse instead of handing them back to the OS.

    A capture allocates arrays of the same sizes frame after frame (a 640x480 PLY is a 9 MB
    buffer, its 300k vertices several 3-7 MB copies). glibc serves blocks above its mmap
    threshold (128 KB in a new process, raised only as such blocks are freed) with fresh
    mappings and trims the top of its heap beyond the trim threshold, so in a new
    ``floorbench map`` process most frames fault their arrays in again page by page: 2,000-
    10,000 minor page faults a frame, measured 33-57 ms of CPU per frame against 27 ms with
    the thresholds raised (the benchmark's process, warmed by the capture it had just made,
    never paid them). Raising both once (mmap threshold to glibc's 32 MB maximum, trim
    threshold to 256 MB) lets every later frame reuse the memory; peak memory is unchanged.

    Returns
    -------
    bool
        Whether the thresholds were set (False off glibc); later calls do nothing.
    """
    global _FREED_MEMORY_KEPT
    if _FREED_MEMORY_KEPT:
        return True
    try:
        import ctypes

        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3       # glibc's <malloc.h>
    _FREED_MEMORY_KEPT = bool(mallopt(m_mmap_threshold, 32 << 20)
                              and mallopt(m_trim_threshold, 256 << 20))
    return _FREED_MEMORY_KEPT


def map_capture_fast(capture_dir, params=None, progress=None):
    """Map a capture folder in fast mode: the same outputs as :func:`mapping.map_capture`.

    Each frame is read, its floor found and merged (:func:`map_frame_fast`) and OR-ed into an
    :class:`IncrementalFloorMap`; the contour is traced once, at the end, as in the faithful
    pipeline (thesis 2.6). No decimation, no removal of common points (the raster union makes
    it unnecessary), rotation from the odometry (``params.rotation_source="planes"`` or a
    ``pose_source`` other than ``"odometry"`` raises ValueError: this mode finds no walls).
    The result's ``params`` have ``mode="fast"``.

    Parameters
    ----------
    capture_dir : path
    params : PipelineParams, optional
        Its RANSAC threshold, floor tilt, raster pixel and contour settings are used.
    progress : callable(frame_index, n_frames), optional

    Returns
    -------
    MapResult

    Raises
    ------
    CaptureError, PlyFormatError, NoFloorFound
    ValueError
        For a rotation or pose source other than the odometry.
    """
    import time

    from kinect_model.ply import read_ply_arrays
    from mapping.capture_io import read_capture
    from mapping.contour import floor_geometry
    from mapping.params import PipelineParams
    from mapping.pipeline import trace_map_contours
    from mapping.results import FrameResult, MapResult

    import dataclasses

    from mapping.fingerprints import with_fingerprint

    _keep_freed_memory()     # frames of one size: no page faults for the same arrays again
    params = PipelineParams() if params is None else params
    # what map.json records is what ran: this mode, with the odometry's rotation (a
    # rotation_source="planes" is refused here, by PipelineParams, with one clear line)
    params = dataclasses.replace(params, mode="fast")
    fast = fast_params_from(params)
    frames_in = read_capture(capture_dir)
    floor_map = IncrementalFloorMap(fast.pixel_size_m)
    results, warnings = [], []
    for index, frame in enumerate(frames_in):
        clock = time.perf_counter()
        vertices, faces = read_ply_arrays(frame.path)
        vertices = frame.unroll(vertices)   # a hand-held frame's recorded roll turned out first
        read_s = time.perf_counter() - clock
        clock = time.perf_counter()
        try:
            mapped = map_frame_fast(vertices, faces, frame.translation_m,
                                    frame.rotation_deg, fast, np.random.default_rng(
                                        [params.seed, index]))
        except NoFloorFound as exc:
            warnings.append(f"frame {index} ({frame.file}) skipped: {exc}")
            mapped = None
        map_s = time.perf_counter() - clock
        clock = time.perf_counter()
        if mapped is not None:
            floor_map.add(mapped.cells)
        add_s = time.perf_counter() - clock
        plane = None if mapped is None else [float(v) for v in mapped.floor_plane]
        results.append(FrameResult(
            file=frame.file, n_vertices=len(vertices), n_faces=len(faces),
            n_faces_decimated=len(faces), planes=[] if plane is None else [plane],
            floor_plane=plane, n_floor_faces=0 if mapped is None else mapped.n_floor_faces,
            sensor_height_m=None if plane is None else plane[3],
            rotation_deg=None if mapped is None else float(frame.rotation_deg),
            estimated_rotation_deg=None, translation_m=[float(t) for t in frame.translation_m],
            skipped=None if mapped is not None else warnings[-1],
            timings_s={"read": read_s, "ransac_and_floor": map_s, "merge": add_s},
            levelling=None if mapped is None else "floor_plane",
            rotation_from=None if mapped is None else "odometry"))
        results[-1] = with_fingerprint(results[-1], floor_index=None if mapped is None else 0,
                                       raster_cells=None if mapped is None else len(mapped.cells))
        if progress is not None:
            progress(index, len(frames_in))
    if floor_map.area_m2 == 0:
        raise NoFloorFound(f"{capture_dir}: no floor found in any of {len(results)} frames")
    clock = time.perf_counter()
    raster = floor_map.to_raster()
    contours = trace_map_contours(raster, params)
    geometry = floor_geometry(raster)
    contour_s = time.perf_counter() - clock
    per_frame = [r.timings_s for r in results]
    total = {stage: float(sum(t.get(stage, 0.0) for t in per_frame))
             for stage in ("read", "ransac_and_floor", "merge")}
    total["contour"] = contour_s
    total["all"] = float(sum(total.values()))
    return MapResult(contour_m=contours.outer_m, floor_geometry=geometry,
                     floor_area_m2=float(geometry.area), raster=raster, frames=results,
                     timings_s={"per_frame": per_frame, "total": total}, warnings=warnings,
                     params=params, contour_holes_m=contours.holes_m, contour_subpixel_m=None,
                     notes=["fast mode: full-resolution frames, no decimation, rotation from "
                            "the odometry"])
