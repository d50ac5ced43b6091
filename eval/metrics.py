"""Scoring a mapped floor against exact ground truth.

Pure computation on arrays and shapely geometries: no file I/O, no plotting, no CLI. Every metric
leaves its inputs unchanged. :func:`score_map` bundles them into one :class:`MapScore`, which is
what ``metrics.json`` holds.

All geometries here are in one frame (``floorbench score`` uses the map's), metres; errors
are reported in centimetres because the thesis reports them so (Table 8).

The primary accuracy score is :func:`boundary_error_cm`: a continuous, symmetric boundary
distance over every ring of every piece of map and truth, with no raster in it. The thesis's
own metric (2.7, :func:`contour_error_cm`) draws both contours into a 3 cm grid and so moves
with where that grid falls; here it is the mean over placements of the grid, its spread
reported beside it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
import shapely
from scipy import ndimage
from scipy.spatial import cKDTree
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

__all__ = [
    "BOUNDARY_SPACING_M",
    "THESIS_GT_PHASES",
    "THESIS_GT_PIXEL_SIZE_M",
    "MapScore",
    "area_scores",
    "boundary_distances",
    "boundary_error_cm",
    "contour_error_cm",
    "contour_error_exact_cm",
    "contour_error_imresize_cm",
    "contour_error_phases",
    "geometry_rings",
    "pieces_geometry",
    "thesis_rules_scores",
    "coverage",
    "map_to_world",
    "rotation_errors_deg",
    "score_map",
    "summarise_scores",
    "world_to_map",
]

#: Pixel size of the rasterised ground-truth contour in the thesis (2.7: "3cm pixel size").
THESIS_GT_PIXEL_SIZE_M = 0.03

#: Placements per axis of that grid over which :func:`contour_error_cm` averages (4 x 4).
THESIS_GT_PHASES = 4

#: Longest part of the midpoint rule along a boundary (:func:`boundary_distances`), metres.
BOUNDARY_SPACING_M = 0.001


def map_to_world(xy_map: np.ndarray, first_pose: dict) -> np.ndarray:
    """Bring map-frame points into the world frame.

    The common map frame (thesis 2.5, DESIGN.md) has its origin at the first sensor, its -x along
    that sensor's forward and its -y along its left.

    Parameters
    ----------
    xy_map : (n, 2) float, metres
    first_pose : dict
        The first frame's ``true_pose`` from ``capture.json`` (keys ``x``, ``y``, ``yaw_deg``).

    Returns
    -------
    xy_world : (n, 2) float, metres
    """
    xy_map = np.asarray(xy_map, dtype=float).reshape(-1, 2)
    yaw = math.radians(float(first_pose["yaw_deg"]))
    forward = np.array([math.cos(yaw), math.sin(yaw)])
    left = np.array([-math.sin(yaw), math.cos(yaw)])
    origin = np.array([float(first_pose["x"]), float(first_pose["y"])])
    return origin - xy_map[:, :1] * forward - xy_map[:, 1:2] * left


def world_to_map(xy_world: np.ndarray, first_pose: dict) -> np.ndarray:
    """Bring world-frame points into the map frame (the inverse of :func:`map_to_world`).

    Parameters
    ----------
    xy_world : (n, 2) float, metres
    first_pose : dict
        The first frame's ``true_pose`` (keys ``x``, ``y``, ``yaw_deg``).

    Returns
    -------
    xy_map : (n, 2) float, metres
    """
    xy_world = np.asarray(xy_world, dtype=float).reshape(-1, 2)
    yaw = math.radians(float(first_pose["yaw_deg"]))
    forward = np.array([math.cos(yaw), math.sin(yaw)])
    left = np.array([-math.sin(yaw), math.cos(yaw)])
    relative = xy_world - np.array([float(first_pose["x"]), float(first_pose["y"])])
    return np.column_stack([-(relative @ forward), -(relative @ left)])


def _closed_ring(ring: np.ndarray) -> np.ndarray:
    ring = np.asarray(ring, dtype=float).reshape(-1, 2)
    return ring if len(ring) > 1 and np.array_equal(ring[0], ring[-1]) else \
        np.vstack([ring, ring[:1]])


def _check_contour(contour_xy: np.ndarray) -> np.ndarray:
    contour_xy = np.asarray(contour_xy, dtype=float)
    if contour_xy.ndim != 2 or contour_xy.shape[1] != 2 or len(contour_xy) < 3:
        raise ValueError(f"contour_xy must be (n >= 3, 2), got shape {contour_xy.shape}")
    if not np.all(np.isfinite(contour_xy)):
        raise ValueError("contour_xy holds non-finite coordinates")
    return contour_xy


def _flat_parts(geometry: BaseGeometry) -> list:
    """The single parts of a geometry, collections and multi-parts opened all the way down."""
    if geometry.is_empty:
        return []
    if hasattr(geometry, "geoms"):
        return [part for g in geometry.geoms for part in _flat_parts(g)]
    return [geometry]


def _polygons(geometry: BaseGeometry) -> list:
    """The polygon parts of a geometry as given (an invalid ring is still a ring to compare)."""
    return [g for g in _flat_parts(geometry) if g.geom_type == "Polygon"]


def geometry_rings(geometry, *, which: str = "all", name: str = "geometry") -> list[np.ndarray]:
    """The rings a boundary metric compares, each a closed ``(k, 2)`` float array, metres.

    Parameters
    ----------
    geometry : shapely geometry, (n, 2) array or list of (n, 2) arrays
        A Polygon / MultiPolygon (its rings: every part's exterior, and its interiors with
        ``which="all"``), a linear geometry (its lines, closed), one contour as an array, or
        several contours as a list of arrays (each closed implicitly).
    which : {"all", "outer"}
        ``"outer"`` keeps the exterior rings only (the thesis compares an outer contour).
    name : str
        Named in error messages.

    Returns
    -------
    list of (k, 2) float64
        Closed (first point repeated); at least one.
    """
    if which not in ("all", "outer"):
        raise ValueError(f"which must be 'all' or 'outer', got {which!r}")
    if isinstance(geometry, BaseGeometry):
        if geometry.is_empty:
            raise ValueError(f"{name} is an empty geometry")
        polygons = _polygons(geometry)
        if polygons:
            rings = []
            for polygon in polygons:
                rings.append(np.asarray(polygon.exterior.coords, dtype=float))
                if which == "all":
                    rings += [np.asarray(r.coords, dtype=float) for r in polygon.interiors]
        else:
            lines = [g for g in _flat_parts(geometry)
                     if g.geom_type in ("LineString", "LinearRing")]
            if not lines:
                raise ValueError(f"{name} must be polygonal or linear, got {geometry.geom_type}")
            rings = [_closed_ring(np.asarray(g.coords, dtype=float)) for g in lines]
    elif isinstance(geometry, np.ndarray) and geometry.ndim == 2:
        rings = [_closed_ring(_check_contour(geometry))]
    elif isinstance(geometry, (list, tuple)):
        rings = [_closed_ring(_check_contour(np.asarray(r, dtype=float))) for r in geometry]
    else:
        rings = [_closed_ring(_check_contour(np.asarray(geometry, dtype=float)))]
    rings = [r for r in rings if len(r) >= 2 and np.all(np.isfinite(r))]
    if not rings:
        raise ValueError(f"{name} has no ring")
    return rings


def _segments(rings: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Segment starts and ends ``(s, 2)`` of closed rings, with each one's ring neighbours."""
    starts, ends, after, before = [], [], [], []
    offset = 0
    for ring in rings:
        n = len(ring) - 1
        index = np.arange(n)
        starts.append(ring[:-1])
        ends.append(ring[1:])
        after.append(offset + (index + 1) % n)
        before.append(offset + (index - 1) % n)
        offset += n
    return (np.concatenate(starts), np.concatenate(ends), np.concatenate(after),
            np.concatenate(before))


def _midpoints(starts: np.ndarray, ends: np.ndarray, spacing_m: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The midpoint rule along segments: each cut into ``ceil(length / spacing)`` equal parts,
    the parts' midpoints ``(m, 2)``, their lengths ``(m,)`` (the weights) and segments."""
    lengths = np.linalg.norm(ends - starts, axis=1)
    parts = np.maximum(1, np.ceil(lengths / spacing_m - 1e-9).astype(np.int64))
    segment = np.repeat(np.arange(len(starts)), parts)
    first = np.repeat(np.cumsum(parts) - parts, parts)
    t = (np.arange(int(parts.sum())) - first + 0.5) / parts[segment]
    points = starts[segment] + t[:, None] * (ends - starts)[segment]
    return points, (lengths / parts)[segment], segment


def _segment_points(rings: list[np.ndarray], step_m: float) -> np.ndarray:
    """Points along rings, ``(m, 2)``: every vertex and each segment cut into
    ``ceil(length / step)`` equal parts (``shapely.segmentize``'s points)."""
    starts, ends, _, _ = _segments(rings)
    lengths = np.linalg.norm(ends - starts, axis=1)
    parts = np.maximum(1, np.ceil(lengths / step_m).astype(np.int64))
    segment = np.repeat(np.arange(len(starts)), parts)
    first = np.repeat(np.cumsum(parts) - parts, parts)
    t = (np.arange(int(parts.sum())) - first) / parts[segment]
    return starts[segment] + t[:, None] * (ends - starts)[segment]


def _distance_to_rings(points: np.ndarray, rings: list[np.ndarray], spacing_m: float
                       ) -> np.ndarray:
    """Exact Euclidean distance ``(m,)`` from points to the nearest segment of ``rings``.

    The candidate segments of a point are the segment of its nearest sample of ``rings``
    (every ``spacing_m`` and every vertex; ``scipy.spatial.cKDTree``) and that segment's two
    ring neighbours; the distance to the nearest candidate exceeds the true one by at most
    ``spacing_m / 2`` and equals it wherever one segment is clearly nearest.
    """
    starts, ends, after, before = _segments(rings)
    samples, _, owner = _midpoints(starts, ends, spacing_m)
    samples = np.vstack([samples, starts])
    owner = np.concatenate([owner, np.arange(len(starts))])
    _, nearest = cKDTree(samples).query(points, k=1)
    segment = owner[nearest]
    ax, ay = starts[:, 0], starts[:, 1]
    dx, dy = ends[:, 0] - ax, ends[:, 1] - ay
    squared = dx * dx + dy * dy
    inverse = np.divide(1.0, squared, out=np.zeros_like(squared), where=squared > 0)
    px, py = points[:, 0], points[:, 1]
    best = None
    for candidate in (segment, after[segment], before[segment]):
        qx, qy = px - ax[candidate], py - ay[candidate]
        sx, sy = dx[candidate], dy[candidate]
        t = np.clip((qx * sx + qy * sy) * inverse[candidate], 0.0, 1.0)
        qx -= t * sx
        qy -= t * sy
        d2 = qx * qx + qy * qy
        best = d2 if best is None else np.minimum(best, d2)
    return np.sqrt(best)


def _weighted_percentile(values: np.ndarray, weights: np.ndarray, q: float) -> float:
    order = np.argsort(values, kind="stable")
    cumulative = np.cumsum(weights[order])
    k = int(np.searchsorted(cumulative, q / 100.0 * cumulative[-1], side="left"))
    return float(values[order][min(k, len(values) - 1)])


def _check_spacing(spacing_m) -> float:
    if isinstance(spacing_m, bool) or not isinstance(spacing_m, (int, float)) or \
            not math.isfinite(spacing_m) or spacing_m <= 0:
        raise ValueError(f"spacing_m must be a finite number > 0, got {spacing_m!r}")
    return float(spacing_m)


def _directed(from_rings: list[np.ndarray], to_rings: list[np.ndarray], spacing_m: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """Distances ``(m,)`` from the midpoint samples of ``from_rings`` to ``to_rings``, and
    each sample's length ``(m,)``: the integral of the distance is ``(d * w).sum()``."""
    starts, ends, _, _ = _segments(from_rings)
    points, weights, _ = _midpoints(starts, ends, spacing_m)
    keep = weights > 0
    points, weights = points[keep], weights[keep]
    if not len(points):
        raise ValueError("a contour has no length")
    return _distance_to_rings(points, to_rings, spacing_m), weights


def boundary_distances(mapped, truth, *, spacing_m: float = BOUNDARY_SPACING_M,
                       which: str = "all") -> dict[str, float]:
    """Distances between the boundaries of two floors, both ways, integrated along them.

    Every ring (exteriors and, with ``which="all"``, holes) of every piece of both geometries
    is cut into parts of at most ``spacing_m``; each part's midpoint's exact distance to the
    other boundary, weighted by the part's length, is the midpoint rule for the integral of
    the distance along the boundary. No raster is involved: moving a map by ``d`` moves the
    score by at most ``d``, and nothing depends on where a grid falls or on the frame.

    Parameters
    ----------
    mapped, truth : Polygon, MultiPolygon, (n, 2) array or list of arrays, metres
        The two floors (see :func:`geometry_rings`), in one frame.
    spacing_m : float, metres
        Longest part of the midpoint rule (1 mm by default).
    which : {"all", "outer"}

    Returns
    -------
    dict
        ``boundary_error_cm``: the mean distance over both boundaries together (the integral
        both ways over the sum of the lengths); ``map_to_truth_cm`` and ``truth_to_map_cm``:
        each direction's mean; ``hausdorff95_cm``: the 95th percentile of the distance over
        both boundaries, by length; ``hausdorff_cm``: the largest; ``map_length_m`` and
        ``truth_length_m``. Centimetres unless named otherwise.
    """
    spacing_m = _check_spacing(spacing_m)
    ours = geometry_rings(mapped, which=which, name="mapped")
    theirs = geometry_rings(truth, which=which, name="truth")
    d_ours, w_ours = _directed(ours, theirs, spacing_m)
    d_theirs, w_theirs = _directed(theirs, ours, spacing_m)
    d = np.concatenate([d_ours, d_theirs])
    w = np.concatenate([w_ours, w_theirs])
    return {
        "boundary_error_cm": float((d * w).sum() / w.sum() * 100.0),
        "map_to_truth_cm": float((d_ours * w_ours).sum() / w_ours.sum() * 100.0),
        "truth_to_map_cm": float((d_theirs * w_theirs).sum() / w_theirs.sum() * 100.0),
        "hausdorff95_cm": _weighted_percentile(d, w, 95.0) * 100.0,
        "hausdorff_cm": float(d.max() * 100.0),
        "map_length_m": float(w_ours.sum()),
        "truth_length_m": float(w_theirs.sum()),
    }


def boundary_error_cm(mapped, truth, *, spacing_m: float = BOUNDARY_SPACING_M) -> float:
    """The primary accuracy score: the mean distance between map and truth boundaries, cm.

    Symmetric: the distance from every point of the map's boundary to the truth's and from
    every point of the truth's to the map's, integrated along both (midpoint rule, parts of at
    most ``spacing_m``), over every ring (exteriors and holes) of every piece of both, divided
    by the two boundaries' total length. See :func:`boundary_distances` for the parts.

    Parameters
    ----------
    mapped, truth : Polygon, MultiPolygon, (n, 2) array or list of arrays, metres, one frame
    spacing_m : float, metres

    Returns
    -------
    float
        Centimetres; 0 when the boundaries coincide.
    """
    return boundary_distances(mapped, truth, spacing_m=spacing_m)["boundary_error_cm"]


def _grid_offsets(phases: int) -> list[tuple[float, float]]:
    """Grid placements, as fractions of a pixel: ``(0, 0)`` alone for one, else the midpoints
    ``(i + 1/2) / K`` of K strata per axis (no placement repeats another's pixel edges)."""
    if phases == 1:
        return [(0.0, 0.0)]
    steps = [(i + 0.5) / phases for i in range(phases)]
    return [(u, v) for v in steps for u in steps]


def contour_error_phases(contour, truth, *, gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M,
                         phases: int = THESIS_GT_PHASES, which: str = "all") -> dict:
    """The thesis's contour error (2.7) at ``phases x phases`` placements of its 3 cm grid.

    As the thesis does it, at each placement: the true contour is embedded in a binary image
    of ``gt_pixel_size_m`` pixels; MATLAB's ``bwdist`` (here
    ``scipy.ndimage.distance_transform_edt``) gives every pixel its distance, in pixels, to
    the nearest true-contour pixel; the output contour is drawn into the same pixel grid, and
    the mean of the distance image over the output contour's pixels, each pixel counted once,
    times the pixel size is the error. Where the grid falls moves this by up to a pixel's
    share; the placements (``(0, 0)``, the grid's corner two pixels below the data's least x
    and above its largest y, for ``phases=1``; else ``(i + 1/2) / phases`` of a pixel per axis,
    on a lattice fixed in the frame of the coordinates given) make it an expectation. Give
    the coordinates in the map's frame and the score does not depend on the world's.

    Parameters
    ----------
    contour : (n, 2) array, list of arrays, or Polygon / MultiPolygon, metres
        The output contour(s) (:func:`geometry_rings`; ``which`` applies to these too).
    truth : Polygon or MultiPolygon, metres, same frame
    gt_pixel_size_m : float, metres
    phases : int >= 1
    which : {"all", "outer"}
        Every ring of both, or the exterior rings only (the thesis's outer contour).

    Returns
    -------
    dict
        ``mean_cm``, ``std_cm`` (population spread over the placements), ``min_cm``,
        ``max_cm``, ``phases``.
    """
    if not (isinstance(gt_pixel_size_m, (int, float)) and math.isfinite(gt_pixel_size_m)
            and gt_pixel_size_m > 0):
        raise ValueError(f"gt_pixel_size_m must be a finite number > 0, got {gt_pixel_size_m!r}")
    if isinstance(phases, bool) or not isinstance(phases, (int, np.integer)) or phases < 1:
        raise ValueError(f"phases must be an integer >= 1, got {phases!r}")
    if isinstance(truth, BaseGeometry) and truth.is_empty:
        raise ValueError("truth is an empty geometry")
    p = float(gt_pixel_size_m)
    ours = geometry_rings(contour, which=which, name="contour")
    theirs = geometry_rings(truth, which=which, name="truth")
    # a quarter pixel between samples leaves no gap in a drawn line
    samples = _segment_points(ours, p / 4.0)
    truth_pts = _segment_points(theirs, p / 4.0)
    lo = np.minimum(samples.min(axis=0), truth_pts.min(axis=0))
    hi = np.maximum(samples.max(axis=0), truth_pts.max(axis=0))
    errors = []
    for u, v in _grid_offsets(int(phases)):
        if phases == 1:
            x0, y0 = lo[0] - 2 * p, hi[1] + 2 * p
        else:   # a lattice fixed in the frame, shifted by the placement
            x0 = (math.floor(lo[0] / p) - 2 - u) * p
            y0 = (math.ceil(hi[1] / p) + 2 + v) * p
        n_cols = int(math.ceil((hi[0] - x0) / p)) + 3
        n_rows = int(math.ceil((y0 - lo[1]) / p)) + 3

        def to_pixel(xy, x0=x0, y0=y0, n_rows=n_rows, n_cols=n_cols):
            col = np.floor((xy[:, 0] - x0) / p).astype(int)
            row = np.floor((y0 - xy[:, 1]) / p).astype(int)
            return np.clip(row, 0, n_rows - 1), np.clip(col, 0, n_cols - 1)

        true_contour = np.zeros((n_rows, n_cols), dtype=bool)
        true_contour[to_pixel(truth_pts)] = True
        output_contour = np.zeros_like(true_contour)
        output_contour[to_pixel(samples)] = True
        distance_px = ndimage.distance_transform_edt(~true_contour)
        errors.append(float(distance_px[output_contour].mean() * p * 100.0))
    errors = np.asarray(errors)
    return {"mean_cm": float(errors.mean()), "std_cm": float(errors.std()),
            "min_cm": float(errors.min()), "max_cm": float(errors.max()),
            "phases": int(phases)}


def contour_error_cm(contour, truth, *, gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M,
                     phases: int = THESIS_GT_PHASES, which: str = "all") -> float:
    """The thesis's contour error (2.7), the mean over grid placements, centimetres.

    See :func:`contour_error_phases`; ``phases=1`` is the single placement of the thesis's
    own image, ``which="outer"`` its outer contour only.
    """
    return contour_error_phases(contour, truth, gt_pixel_size_m=gt_pixel_size_m,
                                phases=phases, which=which)["mean_cm"]


def contour_error_imresize_cm(contour_mask: np.ndarray, truth: BaseGeometry, *,
                              gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M) -> float:
    """The thesis's 2.7 read literally: the output contour *image* resized to the true one.

    The true contour (the exterior rings of ``truth``) is embedded in a binary image the way
    the thesis embeds the floor (2.6): ``gt_pixel_size_m`` pixels, column 0 at the contour's
    least x, row 0 at its largest y, ``ceil(extent / pixel)`` rows and columns. The output
    contour image (the map raster's traced contour pixels) is resized to that image's rows and
    columns with MATLAB's ``imresize`` (nearest neighbour, so a one-pixel line stays one
    pixel; ``skimage.transform.resize`` with ``order=0``), which lays the map's raster extent
    onto the truth's; the mean of the truth's distance transform over the resized image's
    contour pixels, times the pixel size, is the error. A map whose extent differs from the
    truth's is stretched by this reading.

    Parameters
    ----------
    contour_mask : (rows, cols) bool
        The output contour's pixels in the map's binary image (row 0 at its largest y).
    truth : Polygon or MultiPolygon, metres, map frame (axes parallel to the map raster's)
    gt_pixel_size_m : float, metres

    Returns
    -------
    float
        Centimetres.
    """
    from skimage.transform import resize

    mask = np.asarray(contour_mask, dtype=bool)
    if mask.ndim != 2 or not mask.any():
        raise ValueError(f"contour_mask must be a 2-D bool image with a contour pixel, got "
                         f"shape {mask.shape}")
    p = float(gt_pixel_size_m)
    theirs = geometry_rings(truth, which="outer", name="truth")
    truth_pts = _segment_points(theirs, p / 4.0)
    x_min, y_min = truth_pts.min(axis=0)
    x_max, y_max = truth_pts.max(axis=0)
    rows = max(1, math.ceil((y_max - y_min) / p - 1e-9))
    cols = max(1, math.ceil((x_max - x_min) / p - 1e-9))
    row = np.clip(np.floor((y_max - truth_pts[:, 1]) / p).astype(int), 0, rows - 1)
    col = np.clip(np.floor((truth_pts[:, 0] - x_min) / p).astype(int), 0, cols - 1)
    true_contour = np.zeros((rows, cols), dtype=bool)
    true_contour[row, col] = True
    resized = resize(mask.astype(float), (rows, cols), order=0, anti_aliasing=False,
                     preserve_range=True) > 0.5
    if not resized.any():
        raise ValueError("the resized contour image holds no contour pixel")
    distance_px = ndimage.distance_transform_edt(~true_contour)
    return float(distance_px[resized].mean() * p * 100.0)


def contour_error_exact_cm(contour, truth: BaseGeometry, *,
                           spacing_m: float = BOUNDARY_SPACING_M,
                           which: str = "outer") -> dict[str, float]:
    """Contour errors without a raster: exact distances to the true contour, by length.

    The midpoint rule along both curves (parts of at most ``spacing_m``, each weighted by its
    length, so a vertex or a short segment does not count more than its length), each
    sample's exact distance to the other curve.

    Parameters
    ----------
    contour : (n, 2) array, list of arrays or Polygon / MultiPolygon, metres
        The output contour(s), closed implicitly.
    truth : shapely Polygon or MultiPolygon, metres, same frame
    spacing_m : float, metres
    which : {"outer", "all"}
        The truth's (and a polygonal contour's) exterior rings only (the thesis's outer
        contour, the default), or every ring.

    Returns
    -------
    dict
        ``map_to_gt_cm``, ``gt_to_map_cm`` and ``hausdorff95_cm`` (the 95th percentile of both
        directions pooled, by length), centimetres.
    """
    if isinstance(truth, BaseGeometry) and truth.is_empty:
        raise ValueError("truth is an empty geometry")
    d = boundary_distances(contour, truth, spacing_m=spacing_m, which=which)
    return {"map_to_gt_cm": d["map_to_truth_cm"], "gt_to_map_cm": d["truth_to_map_cm"],
            "hausdorff95_cm": d["hausdorff95_cm"]}


def _check_geometry(name: str, geometry: object) -> BaseGeometry:
    if not isinstance(geometry, BaseGeometry):
        raise TypeError(f"{name} must be a shapely geometry, got {type(geometry).__name__}")
    return shapely.make_valid(geometry)


def area_scores(mapped: BaseGeometry, truth: BaseGeometry,
                free_floor: BaseGeometry | None = None) -> dict[str, float]:
    """Area agreement of the mapped floor with the true observed floor.

    Parameters
    ----------
    mapped : Polygon or MultiPolygon, world frame, metres
        The mapped floor (with holes).
    truth : Polygon or MultiPolygon, world frame, metres
        The floor the sensor could see (the exact observed floor).
    free_floor : Polygon or MultiPolygon, optional
        The scene's whole free floor; false floor is measured against it (floor the sensor did
        not see is still floor a robot may drive on), else against ``truth``.

    Returns
    -------
    dict
        ``iou``, ``precision`` (share of the mapped area that is truly observed floor),
        ``recall`` (share of the observed floor that was mapped), ``false_floor_m2`` (mapped area
        that is not free floor at all, the dangerous error for a robot), ``mapped_area_m2``,
        ``true_area_m2``.
    """
    mapped = _check_geometry("mapped", mapped)
    truth = _check_geometry("truth", truth)
    reference = truth if free_floor is None else _check_geometry("free_floor", free_floor)
    inter = mapped.intersection(truth).area
    union = mapped.union(truth).area
    not_floor = mapped.difference(reference).area
    return {
        "iou": float(inter / union) if union > 0 else 0.0,
        "precision": float(inter / mapped.area) if mapped.area > 0 else 0.0,
        "recall": float(inter / truth.area) if truth.area > 0 else 0.0,
        "false_floor_m2": float(not_floor),
        "mapped_area_m2": float(mapped.area),
        "true_area_m2": float(truth.area),
    }


def coverage(mapped: BaseGeometry, free_floor: BaseGeometry) -> float:
    """Share of the scene's free floor that the map holds, in [0, 1].

    Parameters
    ----------
    mapped, free_floor : Polygon or MultiPolygon, world frame, metres
    """
    mapped = _check_geometry("mapped", mapped)
    free_floor = _check_geometry("free_floor", free_floor)
    if free_floor.area <= 0:
        raise ValueError("free_floor has no area")
    return float(mapped.intersection(free_floor).area / free_floor.area)


def rotation_errors_deg(used_rotation_deg: list[float], true_yaw_deg: list[float]) -> list[float]:
    """Per consecutive frame pair, the error of the rotation the map used, degrees.

    ``used_rotation_deg[k]`` is frame k's rotation into the map frame; ``true_yaw_deg[k]`` its true
    heading. The error of pair (k-1, k) is the used relative rotation minus the true one, wrapped
    to [-180, 180).

    Returns
    -------
    list of float, length ``len(true_yaw_deg) - 1``, degrees (signed)
    """
    if len(used_rotation_deg) != len(true_yaw_deg):
        raise ValueError("used_rotation_deg and true_yaw_deg differ in length: "
                         f"{len(used_rotation_deg)} vs {len(true_yaw_deg)}")
    errors = []
    for k in range(1, len(true_yaw_deg)):
        used = used_rotation_deg[k] - used_rotation_deg[k - 1]
        true = true_yaw_deg[k] - true_yaw_deg[k - 1]
        errors.append(float((used - true + 180.0) % 360.0 - 180.0))
    return errors


@dataclass
class MapScore:
    """Everything ``floorbench score`` measures; saved as ``metrics.json``.

    Errors in centimetres, areas in square metres, angles in degrees.

    ``boundary_error_cm`` is the primary accuracy score (:func:`boundary_error_cm`): the mean
    distance between the map's contours (every piece, outer rings and holes) and the true
    observed floor's boundary (every ring), both ways, with no raster; ``hausdorff95_cm`` and
    ``hausdorff_cm`` are its 95th percentile and largest value, ``contour_error_exact_cm`` and
    ``gt_to_map_error_cm`` its two directions. ``contour_error_cm`` is the thesis's 2.7 metric
    over the same rings, the mean over ``contour_error_phases ** 2`` placements of its 3 cm
    grid (spread ``contour_error_std_cm``), in the map's frame; ``contour_error_single_cm`` is
    the same at the single placement of the thesis's image. The ``*_subpixel_*`` fields
    score the map's sub-pixel outer contour (``contour_subpixel_m`` of ``map.json``) against
    the truth's exterior rings; None for a map without one. ``thesis_rules`` (None unless
    asked for) holds the thesis's own rules' figures (:func:`thesis_rules_scores`).
    """

    boundary_error_cm: float
    hausdorff95_cm: float
    iou: float
    precision: float
    recall: float
    false_floor_m2: float
    contour_error_cm: float
    contour_error_std_cm: float
    contour_error_phases: int
    contour_error_exact_cm: float
    gt_to_map_error_cm: float
    mapped_area_m2: float
    true_area_m2: float
    coverage: float
    rotation_error_deg: list[float]
    timings_s: dict[str, float]
    gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M
    rotation_error_max_deg: float = 0.0
    hausdorff_cm: float = 0.0
    n_pieces: int = 1
    contour_error_single_cm: float | None = None
    contour_error_subpixel_cm: float | None = None
    contour_error_exact_subpixel_cm: float | None = None
    gt_to_map_error_subpixel_cm: float | None = None
    hausdorff95_subpixel_cm: float | None = None
    thesis_rules: dict | None = None
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"schema_version": 1, **asdict(self)}


def pieces_geometry(pieces) -> BaseGeometry:
    """The polygons of a map's contour pieces, ``[(outer (k, 2), [hole (h, 2), ...]), ...]``
    (or ``[{"outer": ..., "holes": ...}]`` as ``map.json`` lists them), as one MultiPolygon."""
    polygons = []
    for piece in pieces:
        if isinstance(piece, dict):
            outer, holes = piece["outer"], piece.get("holes", [])
        else:
            outer, holes = piece
        outer = np.asarray(outer, dtype=float).reshape(-1, 2)
        if len(outer) < 3:
            continue
        rings = [np.asarray(h, dtype=float).reshape(-1, 2) for h in holes]
        polygons.append(Polygon(outer, [h for h in rings if len(h) >= 3]))
    if not polygons:
        raise ValueError("pieces holds no contour with three points or more")
    return MultiPolygon(polygons)


def score_map(contour_world: np.ndarray, mapped_world: BaseGeometry, observed: BaseGeometry,
              free_floor: BaseGeometry, *, used_rotation_deg: list[float],
              true_yaw_deg: list[float], timings_s: dict[str, float],
              gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M,
              contour_subpixel_world: np.ndarray | None = None,
              contour_pieces=None, gt_phases: int = THESIS_GT_PHASES) -> MapScore:
    """Score one map; all geometry in one frame (the map's, for the thesis metric's grid).

    Parameters
    ----------
    contour_world : (n, 2) float, metres
        The map's outer contour (the largest piece's); scored alone when ``contour_pieces``
        is not given.
    mapped_world : Polygon or MultiPolygon
        The mapped floor region (with holes), for the area scores.
    observed : Polygon or MultiPolygon
        The true floor the sensor could see over the capture.
    free_floor : Polygon or MultiPolygon
        The scene's whole free floor.
    used_rotation_deg, true_yaw_deg : list of float, degrees
        Per used frame, the rotation the map used and the true heading.
    timings_s : dict
        Copied into the score.
    gt_pixel_size_m : float
        Pixel of the true contour image for :func:`contour_error_cm`.
    contour_subpixel_world : (k, 2) float, metres, optional
        A sub-pixel contour of the same map, scored into the ``*_subpixel_*`` fields.
    contour_pieces : list, optional
        Every piece of the map's contour with its holes (:func:`pieces_geometry`).
    gt_phases : int >= 1
        Placements per axis of the thesis metric's grid (1: the single placement).
    """
    ours = (pieces_geometry(contour_pieces) if contour_pieces is not None
            else [np.asarray(contour_world, dtype=float)])
    n_pieces = len(contour_pieces) if contour_pieces is not None else 1
    boundary = boundary_distances(ours, observed)
    phased = contour_error_phases(ours, observed, gt_pixel_size_m=gt_pixel_size_m,
                                  phases=gt_phases)
    areas = area_scores(mapped_world, observed, free_floor)
    rotation_errors = rotation_errors_deg(used_rotation_deg, true_yaw_deg)
    subpixel: dict[str, float | None] = {}
    if contour_subpixel_world is not None:
        exact_sub = contour_error_exact_cm(contour_subpixel_world, observed)
        subpixel = {
            "contour_error_subpixel_cm": contour_error_cm(
                contour_subpixel_world, observed, gt_pixel_size_m=gt_pixel_size_m,
                phases=gt_phases, which="outer"),
            "contour_error_exact_subpixel_cm": exact_sub["map_to_gt_cm"],
            "gt_to_map_error_subpixel_cm": exact_sub["gt_to_map_cm"],
            "hausdorff95_subpixel_cm": exact_sub["hausdorff95_cm"],
        }
    return MapScore(
        boundary_error_cm=boundary["boundary_error_cm"],
        hausdorff95_cm=boundary["hausdorff95_cm"],
        iou=areas["iou"], precision=areas["precision"], recall=areas["recall"],
        false_floor_m2=areas["false_floor_m2"],
        contour_error_cm=phased["mean_cm"], contour_error_std_cm=phased["std_cm"],
        contour_error_phases=phased["phases"],
        contour_error_exact_cm=boundary["map_to_truth_cm"],
        gt_to_map_error_cm=boundary["truth_to_map_cm"],
        mapped_area_m2=areas["mapped_area_m2"],
        true_area_m2=areas["true_area_m2"], coverage=coverage(mapped_world, free_floor),
        rotation_error_deg=rotation_errors, timings_s=dict(timings_s),
        gt_pixel_size_m=gt_pixel_size_m,
        rotation_error_max_deg=max((abs(e) for e in rotation_errors), default=0.0),
        hausdorff_cm=boundary["hausdorff_cm"], n_pieces=n_pieces,
        contour_error_single_cm=(phased["mean_cm"] if gt_phases == 1 else contour_error_cm(
            ours, observed, gt_pixel_size_m=gt_pixel_size_m, phases=1)),
        **subpixel,
    )


def thesis_rules_scores(contour_m: np.ndarray, contour_mask: np.ndarray, mapped: BaseGeometry,
                        observed: BaseGeometry, *,
                        gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M,
                        gt_phases: int = THESIS_GT_PHASES) -> dict:
    """The thesis's own rules (2.6 - 2.7) on a map made with them (``--rules thesis``).

    The outer contour only, against the truth's exterior rings: the literal ``imresize``
    metric (:func:`contour_error_imresize_cm`), the shared-grid metric at its single
    placement and as the mean over placements, and, beside them, this benchmark's primary
    score of the same outer contour against every true ring.

    Parameters
    ----------
    contour_m : (k, 2) float, metres, map frame
        The traced outer contour.
    contour_mask : (rows, cols) bool
        The traced contour's pixels in the map's binary image.
    mapped : Polygon or MultiPolygon, map frame
        The mapped floor (for IoU).
    observed : Polygon or MultiPolygon, map frame
        The true observed floor.

    Returns
    -------
    dict
        ``contour_error_imresize_cm``, ``contour_error_single_cm``, ``contour_error_cm``,
        ``contour_error_std_cm``, ``boundary_error_cm`` and ``iou``.
    """
    phased = contour_error_phases(contour_m, observed, gt_pixel_size_m=gt_pixel_size_m,
                                  phases=gt_phases, which="outer")
    return {
        "contour_error_imresize_cm": contour_error_imresize_cm(contour_mask, observed,
                                                               gt_pixel_size_m=gt_pixel_size_m),
        "contour_error_single_cm": contour_error_cm(contour_m, observed,
                                                    gt_pixel_size_m=gt_pixel_size_m,
                                                    phases=1, which="outer"),
        "contour_error_cm": phased["mean_cm"], "contour_error_std_cm": phased["std_cm"],
        "boundary_error_cm": boundary_error_cm([np.asarray(contour_m, dtype=float)], observed),
        "iou": area_scores(mapped, observed)["iou"],
    }


def summarise_scores(scores: list[dict]) -> dict[str, dict]:
    """Mean and spread of the numeric entries of several seeds' ``MapScore.to_dict()``.

    Parameters
    ----------
    scores : list of dict
        One score dict per seed (at least one).

    Returns
    -------
    dict
        ``{key: {"mean": m, "std": s, "min": lo, "max": hi, "n": n}}`` for every key whose value
        is a number in every score (None in some: those are left out of its statistics; all None:
        the key is left out); lists of numbers of one length give element-wise lists. ``std`` is
        the sample standard deviation (ddof 1; 0 for one seed).
    """
    if not scores:
        raise ValueError("scores must hold at least one score, got none")
    summary: dict[str, dict] = {}
    for key in scores[0]:
        values = [s.get(key) for s in scores]
        present = [v for v in values if v is not None]
        if not present or key == "schema_version":
            continue
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present) or all(isinstance(v, list) and v and all(isinstance(x, (int, float)) for x in v)
                 for v in present) and len({len(v) for v in present}) == 1:
            data = np.asarray(present, dtype=float)
        else:
            continue
        std = data.std(axis=0, ddof=1) if len(data) > 1 else np.zeros_like(data[0])
        summary[key] = {"mean": data.mean(axis=0).tolist(), "std": np.asarray(std).tolist(),
                        "min": data.min(axis=0).tolist(), "max": data.max(axis=0).tolist(),
                        "n": len(data)}
    return summary
