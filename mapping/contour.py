"""Contour of the merged floor through a binary image (thesis 2.6).

Raster convention (the thesis's, 0-based): ``rows = ceil((max y - min y) / pixel)``,
``cols = ceil((max x - min x) / pixel)`` (at least 1 each); pixel ``(i, j)`` covers
``x in [x_min + j p, x_min + (j + 1) p]`` and ``y in [y_max - (i + 1) p, y_max - i p]``, so
row 0 is at the largest y and column 0 at the smallest x. Back to coordinates, the pixel centre
is ``x = x_min + (j + 1/2) p``, ``y = y_max - (i + 1/2) p``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon
from skimage.draw import polygon as draw_polygon
from skimage.measure import find_contours

__all__ = ["Raster", "rasterise", "trace_outer_contour", "floor_geometry", "signed_area"]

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


def rasterise(geometry_xy: np.ndarray, pixel_size_m: float) -> Raster:
    """World coordinates to pixels: embed the floor in a binary image (thesis 2.6).

    Parameters
    ----------
    geometry_xy : (m, 3, 2) float or (n, 2) float, metres, map frame
        Floor triangles (each pixel whose centre lies in a triangle is set, and so is the pixel
        of each triangle's centroid, so a triangle smaller than a pixel still counts), or floor
        points (each pixel holding a point is set, the thesis's steps 1-3).
    pixel_size_m : float, metres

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

    flat = data.reshape(-1, 2)
    x_min, y_min = flat.min(axis=0)
    x_max, y_max = flat.max(axis=0)
    shape = (_pixel_count(y_max - y_min, pixel_size_m), _pixel_count(x_max - x_min, pixel_size_m))
    raster = Raster(mask=np.zeros(shape, dtype=bool), origin=(float(x_min), float(y_max)),
                    pixel_size_m=float(pixel_size_m))
    points = data.mean(axis=1) if is_triangles else data
    _mark_points(raster, points)
    if is_triangles:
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


def trace_outer_contour(raster: Raster) -> np.ndarray:
    """Extract the binary image's contour and convert it back to coordinates (thesis 2.6).

    The thesis traced it with MatLab's ``bwtraceboundary``; here ``skimage.measure.find_contours``
    runs on the mask padded with one empty pixel all round, at level 0.5 (the pixel edges, with
    corners cut by half a pixel), and the longest closed contour is kept.

    Parameters
    ----------
    raster : Raster

    Returns
    -------
    (k, 2) float64, metres, map frame
        Closed ring (the last row repeats the first), counter-clockwise.
    """
    if not raster.mask.any():
        raise ValueError("raster is empty: no floor pixel to trace")
    padded = np.pad(raster.mask, 1).astype(np.float64)
    contours = [c for c in find_contours(padded, 0.5) if np.allclose(c[0], c[-1])]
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
