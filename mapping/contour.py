"""Contour of the merged floor through a binary image (thesis 2.6).

Raster convention (the thesis's formulas with 0-based indices): ``rows = ceil(|max y - min y| /
pixel)``, ``cols = ceil(|max x - min x| / pixel)`` (at least 1 each); pixel ``(i, j)`` covers
``x in [x_min + j p, x_min + (j + 1) p]`` and ``y in [y_max - (i + 1) p, y_max - i p]`` (the
thesis's ``x0 = min(x) + (j - 1) p``, ``y0 = max(y) - (i - 1) p`` with 1-based ``i, j``), so
row 0 is at the largest y and column 0 at the smallest x. Back to coordinates, the pixel centre
is ``x = x_min + (j + 1/2) p``, ``y = y_max - (i + 1/2) p``; the thesis's own back conversion,
``x = min(x) + p j``, ``y = max(y) - p i`` (1-based), is the pixel's corner at (max x, min y)
and is available as ``pixel_to_world="thesis"``. ``pixel_to_world="edges"`` gives the traced
region's outline along its pixels' outer edges (the boundary of the union of its pixel squares):
where a pixel is floor when its centre lies on the floor, that is where the floor's edge lies on
average, while the centres of the boundary pixels sit half a pixel inside it.

The outer boundary is traced as MATLAB's ``bwtraceboundary`` does (:func:`trace_boundary`,
Moore-neighbour tracing); the holes are traced the same way on the hole's pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy import ndimage
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.polygon import orient
from skimage.draw import polygon as draw_polygon
from skimage.measure import find_contours

__all__ = [
    "DIRECTIONS",
    "Contours",
    "Raster",
    "contour_polygon",
    "floor_geometry",
    "rasterise",
    "signed_area",
    "subpixel_contour",
    "trace_boundary",
    "trace_contours",
]

# Extents within this fraction of a pixel of a whole number of pixels are not rounded up.
_EXTENT_SLACK = 1e-9


@dataclass(frozen=True, eq=False)
class Raster:
    """A binary image of the floor in the map frame (thesis 2.6).

    Attributes
    ----------
    mask : (rows, cols) bool
        True (white, 1) on the floor.
    origin : (2,) float, metres
        ``(x_min, y_max)``: the outer corner of pixel ``(0, 0)``.
    pixel_size_m : float, metres
    """

    mask: np.ndarray
    origin: tuple[float, float]
    pixel_size_m: float

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return self.mask.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` in metres (matplotlib ``imshow`` order)."""
        rows, cols = self.mask.shape
        x_min, y_max = self.origin
        return (x_min, x_min + cols * self.pixel_size_m, y_max - rows * self.pixel_size_m, y_max)

    def pixel_to_xy(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Map-frame metres of (fractional) pixel coordinates; integers give pixel centres.

        Parameters
        ----------
        rows, cols : (k,) float

        Returns
        -------
        (k, 2) float64, metres
        """
        x_min, y_max = self.origin
        x = x_min + (np.asarray(cols, dtype=np.float64) + 0.5) * self.pixel_size_m
        y = y_max - (np.asarray(rows, dtype=np.float64) + 0.5) * self.pixel_size_m
        return np.column_stack([x, y])

    def xy_to_pixel(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fractional ``(rows, cols)`` of map-frame points (inverse of :meth:`pixel_to_xy`)."""
        xy = np.asarray(xy, dtype=np.float64)
        x_min, y_max = self.origin
        cols = (xy[..., 0] - x_min) / self.pixel_size_m - 0.5
        rows = (y_max - xy[..., 1]) / self.pixel_size_m - 0.5
        return rows, cols


def _pixel_count(extent: float, pixel_size_m: float) -> int:
    return max(1, math.ceil(extent / pixel_size_m - _EXTENT_SLACK))


def rasterise(geometry_xy: np.ndarray, pixel_size_m: float, *,
              phase: tuple[float, float] = (0.0, 0.0), min_coverage: float = 0.0,
              coverage_supersample: int = 5) -> Raster:
    """World coordinates to pixels: embed the floor in a binary image (thesis 2.6).

    Parameters
    ----------
    geometry_xy : (m, 3, 2) float or (n, 2) float, metres, map frame
        Floor triangles (each pixel whose centre lies in a triangle is set: a mesh without gaps
        covers every centre inside it once, and no sliver along the edge adds a pixel the floor
        does not reach), or floor points (each pixel holding a point is set, the thesis's steps
        1-3).
    pixel_size_m : float, metres
    phase : (2,) float in [0, 1), pixels
        ``(column, row)`` shift of the pixel grid: the thesis's grid (``(0, 0)``) starts at
        ``min(x)`` and ``max(y)`` of the data, which puts a pixel edge on the floor's extreme
        points; a phase ``(u, v)`` starts it at ``min(x) - u p`` and ``max(y) + v p`` (one more
        column and row, so the data still fits). Averaging an error over phases removes the
        luck of where the grid happens to fall (see :func:`eval.score.phase_averaged_contour_error`).
    min_coverage : float in [0, 1]
        Triangles only (issue 19, not in the thesis): with ``min_coverage > 0`` a pixel is floor
        when the triangles cover at least this share of it (measured on a raster
        ``coverage_supersample`` times finer, by its pixel centres) instead of when its centre
        lies in one. Above 0.5 this keeps the pixels that straddle a wall out of the floor: a
        straight edge crossing pixels at random places puts ``(1 - c)^2 / 2`` of a pixel per
        pixel of edge outside the floor (1/8 at the centre rule, 1/32 at ``c = 0.75``) and leaves
        ``c^2 / 2`` of the floor out (1/8 and 9/32).
    coverage_supersample : int >= 1

    Returns
    -------
    Raster
        Bounds taken from the data; see the module docstring for the convention.
    """
    data = np.asarray(geometry_xy, dtype=np.float64)
    if not (isinstance(pixel_size_m, (int, float)) and math.isfinite(pixel_size_m)
            and pixel_size_m > 0):
        raise ValueError(f"pixel_size_m must be a finite number > 0, got {pixel_size_m!r}")
    is_triangles = data.ndim == 3 and data.shape[1:] == (3, 2)
    if not is_triangles and not (data.ndim == 2 and data.shape[1] == 2):
        raise ValueError(f"geometry_xy must have shape (m, 3, 2) or (n, 2), got {data.shape}")
    if data.size == 0:
        raise ValueError("geometry_xy is empty: nothing to rasterise")
    if not np.all(np.isfinite(data)):
        raise ValueError("geometry_xy must be finite (found NaN or inf)")

    try:
        shift = tuple(float(v) for v in phase)
    except (TypeError, ValueError):
        shift = ()
    if len(shift) != 2 or not all(0.0 <= v < 1.0 for v in shift):
        raise ValueError(f"phase must be two numbers in [0, 1), got {phase!r}")
    if isinstance(min_coverage, bool) or not isinstance(min_coverage, (int, float)) \
            or not 0.0 <= min_coverage <= 1.0:
        raise ValueError(f"min_coverage must be a number in [0, 1], got {min_coverage!r}")
    if isinstance(coverage_supersample, bool) or not isinstance(coverage_supersample,
                                                                (int, np.integer)) \
            or coverage_supersample < 1:
        raise ValueError(f"coverage_supersample must be an integer >= 1, got "
                         f"{coverage_supersample!r}")

    flat = data.reshape(-1, 2)
    x_min, y_min = flat.min(axis=0)
    x_max, y_max = flat.max(axis=0)
    shape = (_pixel_count(y_max - y_min, pixel_size_m), _pixel_count(x_max - x_min, pixel_size_m))
    if shift != (0.0, 0.0):
        x_min, y_max = x_min - shift[0] * pixel_size_m, y_max + shift[1] * pixel_size_m
        shape = (shape[0] + 1, shape[1] + 1)
    origin = (float(x_min), float(y_max))
    if is_triangles and min_coverage > 0:
        coverage = _coverage(data, origin, shape, float(pixel_size_m), int(coverage_supersample))
        return Raster(mask=coverage >= min_coverage - 1e-12, origin=origin,
                      pixel_size_m=float(pixel_size_m))
    return _rasterise_on(data, origin, shape, float(pixel_size_m))


def _coverage(triangles: np.ndarray, origin: tuple[float, float], shape: tuple[int, int],
              pixel_size_m: float, supersample: int) -> np.ndarray:
    """Share of each pixel the triangles cover, ``(rows, cols)`` float in [0, 1]: the centre
    rule on a raster ``supersample`` times finer, block-averaged."""
    rows, cols = shape
    fine = _rasterise_on(triangles, origin, (rows * supersample, cols * supersample),
                         pixel_size_m / supersample)
    return fine.mask.reshape(rows, supersample, cols, supersample).mean(axis=(1, 3))


def _rasterise_on(data: np.ndarray, origin: tuple[float, float], shape: tuple[int, int],
                  pixel_size_m: float) -> Raster:
    raster = Raster(mask=np.zeros(shape, dtype=bool), origin=origin, pixel_size_m=pixel_size_m)
    is_triangles = data.ndim == 3
    if not is_triangles:
        _mark_points(raster, data)
    else:
        rows, cols = raster.xy_to_pixel(data)
        for r, c in zip(rows, cols):
            rr, cc = draw_polygon(r, c, shape=shape)
            raster.mask[rr, cc] = True
    return raster


def _mark_points(raster: Raster, points: np.ndarray) -> None:
    """Set the pixel holding each point (a point on a pixel edge goes to the lower index)."""
    rows, cols = raster.xy_to_pixel(points)
    r = np.clip(np.floor(rows + 0.5).astype(np.int64), 0, raster.shape[0] - 1)
    c = np.clip(np.floor(cols + 0.5).astype(np.int64), 0, raster.shape[1] - 1)
    raster.mask[r, c] = True


def signed_area(ring: np.ndarray) -> float:
    """Shoelace area of a ring, positive when counter-clockwise. ``ring`` : (k, 2) float."""
    x, y = np.asarray(ring, dtype=np.float64).T
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


#: The eight neighbours clockwise from north, as ``(name, d_row, d_col)``; row 0 is the top.
DIRECTIONS = (("N", -1, 0), ("NE", -1, 1), ("E", 0, 1), ("SE", 1, 1),
              ("S", 1, 0), ("SW", 1, -1), ("W", 0, -1), ("NW", -1, -1))


def trace_boundary(mask: np.ndarray, start: tuple[int, int], first_step: str = "W",
                   connectivity: int = 8, max_points: int | None = None,
                   direction: str = "clockwise") -> np.ndarray:
    """Trace the boundary of a region as MATLAB's ``bwtraceboundary(BW, P, fstep, conn, N, dir)``.

    Moore-neighbour tracing. From the start pixel the neighbours are examined in the tracing
    direction beginning with ``first_step``; the first region pixel found is the next boundary
    pixel. After each move the search starts again just past the last background neighbour
    examined (8-connectivity: two steps back from the move's direction for a move along an
    axis, three for a diagonal one; 4-connectivity: one step back, i.e. turn away from the
    region first). Pixels outside the image are background. Tracing stops when the start pixel
    is reached and the next move would repeat the first one (Jacob's criterion, so a start on a
    one-pixel-wide part is passed through rather than ending the trace), or after
    ``max_points`` pixels.

    Parameters
    ----------
    mask : (rows, cols) bool
    start : (row, col) int
        A region pixel on the boundary (it must have a background 4-neighbour or lie on the
        image's edge).
    first_step : {"N", "NE", "E", "SE", "S", "SW", "W", "NW"}
        ``fstep``; with 4-connectivity one of N, E, S, W. For the usual trace it is a
        background neighbour (e.g. ``"W"`` for the leftmost pixel of a row).
    connectivity : {4, 8}
    max_points : int, optional
        MATLAB's ``N`` (default ``Inf``).
    direction : {"clockwise", "counterclockwise"}
        On the image as displayed (row 0 at the top).

    Returns
    -------
    (k, 2) int64
        ``(row, col)`` of the boundary pixels in tracing order; a closed boundary ends with the
        start pixel again (``k >= 2``), a single isolated pixel gives ``[start]``.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"mask must be 2-D, got shape {mask.shape}")
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")
    if direction not in ("clockwise", "counterclockwise"):
        raise ValueError(f"direction must be 'clockwise' or 'counterclockwise', got {direction!r}")
    names = [d[0] for d in DIRECTIONS]
    if first_step not in names or (connectivity == 4 and first_step not in ("N", "E", "S", "W")):
        raise ValueError(f"first_step must be one of "
                         f"{names if connectivity == 8 else ['N', 'E', 'S', 'W']} for "
                         f"connectivity {connectivity}, got {first_step!r}")
    if max_points is not None and (isinstance(max_points, bool) or
                                   not isinstance(max_points, (int, np.integer)) or
                                   max_points < 1):
        raise ValueError(f"max_points must be an integer >= 1, got {max_points!r}")
    r0, c0 = (int(v) for v in start)
    rows, cols = mask.shape
    if not (0 <= r0 < rows and 0 <= c0 < cols) or not mask[r0, c0]:
        raise ValueError(f"start must be a region pixel of mask, got {start!r}")

    def inside(r: int, c: int) -> bool:
        return 0 <= r < rows and 0 <= c < cols and bool(mask[r, c])

    if all(inside(r0 + dr, c0 + dc) for _, dr, dc in DIRECTIONS[::2]):
        raise ValueError(f"start {start!r} is not on the boundary (all four neighbours are "
                         "region pixels)")
    steps = [d for d in DIRECTIONS if connectivity == 8 or d[0] in ("N", "E", "S", "W")]
    if direction == "counterclockwise":
        steps = [steps[0]] + steps[:0:-1]
    n = len(steps)
    limit = max_points if max_points is not None else 4 * mask.size + 4

    def next_move(r: int, c: int, search: int) -> int | None:
        for k in range(n):
            d = (search + k) % n
            if inside(r + steps[d][1], c + steps[d][2]):
                return d
        return None

    def search_after(d: int) -> int:
        if n == 4:
            return (d + 3) % 4
        return (d + 7) % 8 if d % 2 == 0 else (d + 6) % 8

    first = next_move(r0, c0, [s[0] for s in steps].index(first_step))
    trace = [(r0, c0)]
    if first is None:
        return np.array(trace, dtype=np.int64)
    r, c, d = r0, c0, first
    while len(trace) < limit:
        r, c = r + steps[d][1], c + steps[d][2]
        trace.append((r, c))
        d = next_move(r, c, search_after(d))
        if (r, c) == (r0, c0) and d == first:
            break
    return np.array(trace, dtype=np.int64)


@dataclass(frozen=True, eq=False)
class Contours:
    """The traced contour of a raster (thesis 2.6), in pixels and in metres.

    Attributes
    ----------
    outer_px : (k, 2) int64
        ``(row, col)`` of the outer boundary as :func:`trace_boundary` returns it.
    holes_px : list of (h, 2) int64
        Each hole's boundary (the hole's own pixels), traced the same way.
    outer_m : (k, 2) float64, metres
        Closed, counter-clockwise.
    holes_m : list of (h, 2) float64, metres
        Each closed, clockwise.
    pieces_m : list of ((k, 2) float64, list of (h, 2) float64)
        Every piece of floor (the largest first, whose rings are ``outer_m`` and ``holes_m``)
        as ``(outer, holes)``, the same orientations, metres.
    """

    outer_px: np.ndarray
    holes_px: list[np.ndarray]
    outer_m: np.ndarray
    holes_m: list[np.ndarray]
    pieces_m: list = field(default_factory=list)


def _start_pixel(component: np.ndarray) -> tuple[int, int]:
    """MATLAB's ``find(BW, 1)``: the first pixel in column-major order (leftmost column, top)."""
    cols_any = np.flatnonzero(component.any(axis=0))
    col = int(cols_any[0])
    return int(np.flatnonzero(component[:, col])[0]), col


def _to_world(raster: Raster, px: np.ndarray, pixel_to_world: str) -> np.ndarray:
    rows, cols = px[:, 0].astype(np.float64), px[:, 1].astype(np.float64)
    if pixel_to_world == "thesis":       # x = min(x) + p j, y = max(y) - p i, 1-based i, j
        rows, cols = rows + 0.5, cols + 0.5
    elif pixel_to_world != "centre":
        raise ValueError("pixel_to_world must be 'centre', 'thesis' or 'edges', got "
                         f"{pixel_to_world!r}")
    return raster.pixel_to_xy(rows, cols)


def _closed(ring: np.ndarray) -> np.ndarray:
    return ring if len(ring) > 1 and np.array_equal(ring[0], ring[-1]) else \
        np.vstack([ring, ring[:1]])


def trace_contours(raster: Raster, *, connectivity: int = 8, first_step: str = "W",
                   direction: str = "counterclockwise", pixel_to_world: str = "centre",
                   min_hole_pixels: int = 1, min_piece_area_m2: float = 0.0) -> Contours:
    """Trace the outer boundary and the holes of every floor region of the raster (thesis 2.6).

    A region is a ``connectivity``-connected component of floor pixels; the largest one's
    boundary is traced by :func:`trace_boundary` from MATLAB's ``find(BW, 1)`` pixel (leftmost
    column, topmost pixel in it) with ``first_step`` and ``direction``. Holes are the
    background components (connected the other way: 4 for an 8-connected floor) enclosed by
    the region, each of at least ``min_hole_pixels``; each is traced on its own pixels. The
    pixels go back to metres by ``pixel_to_world`` (see the module docstring). Every other
    region of at least ``min_piece_area_m2`` is traced the same way into ``pieces_m`` (with
    ``pixel_to_world="edges"`` each polygon of a region's pixel squares is a piece, so parts
    joined only at a corner are kept too).

    Parameters
    ----------
    raster : Raster
    connectivity : {4, 8}
    first_step, direction : str
        See :func:`trace_boundary`.
    pixel_to_world : {"centre", "thesis", "edges"}
    min_hole_pixels : int
    min_piece_area_m2 : float, square metres
        Smaller regions (stray specks of floor) are not pieces; the largest always is.

    Returns
    -------
    Contours
        ``outer_m`` / ``holes_m`` of the largest region, ``pieces_m`` of all, largest first.
    """
    if not raster.mask.any():
        raise ValueError("raster is empty: no floor pixel to trace")
    if isinstance(min_piece_area_m2, bool) or not isinstance(min_piece_area_m2, (int, float)) \
            or not math.isfinite(min_piece_area_m2) or min_piece_area_m2 < 0:
        raise ValueError(f"min_piece_area_m2 must be a finite number >= 0, got "
                         f"{min_piece_area_m2!r}")
    full = np.ones((3, 3), dtype=bool)
    cross = ndimage.generate_binary_structure(2, 1)
    labels, _ = ndimage.label(raster.mask, structure=full if connectivity == 8 else cross)
    sizes = np.bincount(labels.ravel())[1:]
    order = np.argsort(-sizes, kind="stable")
    pixel_area = raster.pixel_size_m ** 2
    pieces: list[tuple[np.ndarray, list[np.ndarray]]] = []
    first = None
    for rank, index in enumerate(order):
        if rank > 0 and sizes[index] * pixel_area < min_piece_area_m2 - 1e-12:
            break
        component = labels == (int(index) + 1)
        if pixel_to_world == "edges":
            traced = _edge_contours(raster, component, connectivity, first_step, direction,
                                    min_hole_pixels, min_piece_area_m2)
        else:
            traced = _component_contours(raster, component, connectivity, first_step,
                                         direction, pixel_to_world, min_hole_pixels)
        if first is None:
            first = traced[0]
        pieces += traced[1]
    return Contours(outer_px=first.outer_px, holes_px=first.holes_px, outer_m=first.outer_m,
                    holes_m=first.holes_m, pieces_m=pieces)


def _component_contours(raster: Raster, component: np.ndarray, connectivity: int,
                        first_step: str, direction: str, pixel_to_world: str,
                        min_hole_pixels: int) -> tuple[Contours, list]:
    """One region's :class:`Contours` (pixel centres or the thesis's corners) and its piece."""
    full = np.ones((3, 3), dtype=bool)
    cross = ndimage.generate_binary_structure(2, 1)
    outer_px = trace_boundary(component, _start_pixel(component), first_step, connectivity,
                              direction=direction)
    outer_m = _closed(_to_world(raster, outer_px, pixel_to_world))
    if signed_area(outer_m) < 0:
        outer_m = outer_m[::-1].copy()

    filled = ndimage.binary_fill_holes(component, structure=cross if connectivity == 8 else full)
    hole_labels, n_holes = ndimage.label(filled & ~component,
                                         structure=cross if connectivity == 8 else full)
    holes_px, holes_m = [], []
    for k in range(1, n_holes + 1):
        hole = hole_labels == k
        if hole.sum() < min_hole_pixels:
            continue
        px = trace_boundary(hole, _start_pixel(hole), first_step, 8, direction=direction)
        ring = _closed(_to_world(raster, px, pixel_to_world))
        if signed_area(ring) > 0:
            ring = ring[::-1].copy()
        holes_px.append(px)
        holes_m.append(ring)
    contours = Contours(outer_px=outer_px, holes_px=holes_px, outer_m=outer_m, holes_m=holes_m)
    return contours, [(outer_m, holes_m)]


def _edge_contours(raster: Raster, component: np.ndarray, connectivity: int, first_step: str,
                   direction: str, min_hole_pixels: int,
                   min_piece_area_m2: float) -> tuple[Contours, list]:
    """:func:`trace_contours` with ``pixel_to_world="edges"`` for one region: the rings of the
    union of its pixel squares (outer counter-clockwise, holes clockwise), the largest polygon
    as its :class:`Contours` and every polygon of at least ``min_piece_area_m2`` (the largest
    one always) as its pieces."""
    outer_px = trace_boundary(component, _start_pixel(component), first_step, connectivity,
                              direction=direction)
    region = floor_geometry(Raster(component, raster.origin, raster.pixel_size_m))
    polygons = sorted(getattr(region, "geoms", [region]), key=lambda g: -g.area)
    min_area = min_hole_pixels * raster.pixel_size_m ** 2 - 1e-12

    def rings(polygon):
        polygon = orient(polygon, sign=1.0)
        return (np.asarray(polygon.exterior.coords, dtype=np.float64),
                [np.asarray(ring.coords, dtype=np.float64) for ring in polygon.interiors
                 if Polygon(ring).area >= min_area])

    outer_m, holes_m = rings(polygons[0])
    pieces = [(outer_m, holes_m)] + [
        rings(g) for g in polygons[1:] if g.area >= min_piece_area_m2 - 1e-12]
    cross = ndimage.generate_binary_structure(2, 1)
    full = np.ones((3, 3), dtype=bool)
    filled = ndimage.binary_fill_holes(component, structure=cross if connectivity == 8 else full)
    hole_labels, n_holes = ndimage.label(filled & ~component,
                                         structure=cross if connectivity == 8 else full)
    holes_px = [trace_boundary(hole_labels == k, _start_pixel(hole_labels == k), first_step, 8,
                               direction=direction)
                for k in range(1, n_holes + 1) if (hole_labels == k).sum() >= min_hole_pixels]
    contours = Contours(outer_px=outer_px, holes_px=holes_px, outer_m=outer_m, holes_m=holes_m)
    return contours, pieces


def contour_polygon(outer_m: np.ndarray, holes_m: list[np.ndarray] | None = None
                    ) -> Polygon | MultiPolygon:
    """The polygon of a traced contour (holes as interiors), made valid (spurs, touching
    rings); an empty Polygon when the contour has no area."""
    outer = np.asarray(outer_m, dtype=np.float64)
    if len(outer) < 4:
        return Polygon()
    polygon = shapely.make_valid(Polygon(outer, [np.asarray(h) for h in holes_m or []
                                                 if len(h) >= 4]))
    if isinstance(polygon, (Polygon, MultiPolygon)):
        return polygon
    parts = [g for g in getattr(polygon, "geoms", []) if isinstance(g, (Polygon, MultiPolygon))]
    return shapely.union_all(parts) if parts else Polygon()


def subpixel_contour(geometry_xy: np.ndarray, raster: Raster, supersample: int = 5
                     ) -> np.ndarray:
    """A sub-pixel outer contour: marching squares at 0.5 on a floor-coverage raster.

    The floor triangles of ``raster`` are rasterised on the same origin at
    ``pixel / supersample``; each pixel's coverage is the share of its fine pixels that are
    floor, and ``skimage.measure.find_contours`` runs at level 0.5 on the coverage padded with
    an empty border. The longest closed ring is kept. Floor *points* (``fill="points"``) cover
    no area, so their fine raster says nothing of coverage: for them the binary image itself
    is the coverage (marching squares on ``raster.mask``, the outline through the midpoints
    between floor and background pixel centres).

    Parameters
    ----------
    geometry_xy : (m, 3, 2) or (n, 2) float, metres
    raster : Raster
        The thesis's raster of the same geometry (its origin and shape are reused).
    supersample : int >= 1

    Returns
    -------
    (k, 2) float64, metres, map frame
        Closed, counter-clockwise.
    """
    if isinstance(supersample, bool) or not isinstance(supersample, (int, np.integer)) or \
            supersample < 1:
        raise ValueError(f"supersample must be an integer >= 1, got {supersample!r}")
    data = np.asarray(geometry_xy, dtype=np.float64)
    rows, cols = raster.shape
    if data.ndim == 2:      # points: the binary image is all there is
        coverage = raster.mask.astype(np.float64)
    else:
        coverage = _coverage(data, raster.origin, (rows, cols), raster.pixel_size_m,
                             supersample)
    padded = np.pad(coverage, 1)
    contours = [c for c in find_contours(padded, 0.5) if np.allclose(c[0], c[-1])]
    if not contours:
        raise ValueError("no closed sub-pixel contour: the floor covers no pixel by half")
    longest = max(contours, key=lambda c: float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum()))
    ring = raster.pixel_to_xy(longest[:, 0] - 1.0, longest[:, 1] - 1.0)
    if signed_area(ring) < 0:
        ring = ring[::-1].copy()
    return ring


def floor_geometry(raster: Raster) -> Polygon | MultiPolygon:
    """The exact union of the floor pixels as polygons with holes.

    Each row's runs of consecutive floor pixels become rectangles, merged by
    ``shapely.union_all``; collinear vertices are then dropped.

    Parameters
    ----------
    raster : Raster

    Returns
    -------
    Polygon or MultiPolygon, map frame, metres
        Area ``= mask.sum() * pixel_size_m ** 2``; an empty Polygon for an empty mask.
    """
    mask = raster.mask
    if not mask.any():
        return Polygon()
    p = raster.pixel_size_m
    x_min, y_max = raster.origin
    padded = np.pad(mask, ((0, 0), (1, 1))).astype(np.int8)
    change = np.diff(padded, axis=1)
    run_rows, run_starts = np.nonzero(change == 1)
    _, run_ends = np.nonzero(change == -1)       # row-major order matches the starts
    boxes = shapely.box(x_min + run_starts * p, y_max - (run_rows + 1) * p,
                        x_min + run_ends * p, y_max - run_rows * p)
    union = shapely.simplify(shapely.union_all(boxes), 0.0)
    if isinstance(union, (Polygon, MultiPolygon)):
        return union
    polygons = [g for g in getattr(union, "geoms", []) if isinstance(g, Polygon)]
    return MultiPolygon(polygons)
