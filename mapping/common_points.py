"""The floor the map already holds, for the removal of common points (thesis 2.8, issue 19).

The thesis's removal (``[common_points] test = "all_vertices"``) drops a new frame's floor
triangle whose three vertices lie inside the contour traced from the raster of the frames
before. That raster's grid starts at the data's ``min(x)`` / ``max(y)``, so it moves as the map
grows, and a hole of the floor before that is smaller than a triangle has the triangle's corners
outside it: the triangle that would cover the hole is dropped and the hole stays for good.

``test = "floor"`` (not the thesis's; floorbench's default) drops a triangle only when the floor
triangles *kept* before already cover it (their union, in metres, no raster). Every dropped
triangle then lies in the union of the kept ones, so the union of the kept triangles equals the
union of all of them: the map's raster (centre rule), contour and score are those of
``--common-points off`` while the duplicate floor is still removed.

The union is a left fold over the frames (``U_1 = union(frame 1)``, ``U_k = U_{k-1} | union(frame
k)``), the same geometry whether it comes from :func:`kept_floor_cover`'s memo of the previous
call or is rebuilt, so the memo changes only the cost, never the map.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence

import numpy as np
import shapely

__all__ = ["covered_by", "kept_floor_cover", "triangle_polygons"]

#: Memo of the last folds: key = ids of the kept arrays, value = (weak references to those
#: arrays, their union). A hit needs every weak reference to still be the same array.
_FOLDS: dict[tuple[int, ...], tuple[tuple[weakref.ref, ...], shapely.Geometry]] = {}
_MAX_FOLDS = 8


def triangle_polygons(triangles_map: np.ndarray) -> np.ndarray:
    """Shapely polygons of triangles' map-frame x, y.

    Parameters
    ----------
    triangles_map : (k, 3, 2) or (k, 3, 3) float, metres, map frame

    Returns
    -------
    (k,) object array of shapely.Polygon
    """
    xy = np.asarray(triangles_map, dtype=np.float64)[:, :, :2]
    return shapely.polygons(np.concatenate([xy, xy[:, :1]], axis=1))


def _frame_union(triangles_map: np.ndarray) -> shapely.Geometry:
    if len(triangles_map) == 0:
        return shapely.Polygon()
    return shapely.union_all(triangle_polygons(triangles_map))


def kept_floor_cover(kept: Sequence[np.ndarray]) -> shapely.Geometry:
    """The union (x, y, metres) of the floor triangles kept from the frames before.

    Parameters
    ----------
    kept : sequence of (k_i, 3, 3) float arrays, metres, map frame
        Each earlier frame's kept floor triangles, in frame order.

    Returns
    -------
    shapely.Geometry
        ``U_n`` of the fold ``U_1 = union(kept[0])``, ``U_i = U_{i-1} | union(kept[i-1])``;
        the empty polygon for no triangles. The previous call's fold is reused when ``kept``
        extends the same arrays (the pipeline's case: one union of the last frame and one of
        two geometries per frame), with the same result as rebuilding it.
    """
    arrays = list(kept)
    cover: shapely.Geometry = shapely.Polygon()
    start = 0
    for n in range(len(arrays), 0, -1):                 # longest memoised prefix
        hit = _FOLDS.get(tuple(id(a) for a in arrays[:n]))
        if hit is not None and all(ref() is a for ref, a in zip(hit[0], arrays[:n])):
            cover, start = hit[1], n
            break
    for n in range(start, len(arrays)):
        cover = shapely.union(cover, _frame_union(arrays[n])) if n else _frame_union(arrays[n])
        _FOLDS[tuple(id(a) for a in arrays[:n + 1])] = (
            tuple(weakref.ref(a) for a in arrays[:n + 1]), cover)
        while len(_FOLDS) > _MAX_FOLDS:
            del _FOLDS[next(iter(_FOLDS))]             # oldest first (insertion order)
    return cover


def covered_by(cover: shapely.Geometry, triangles_map: np.ndarray) -> np.ndarray:
    """Which triangles lie wholly in ``cover`` (boundary included), ``(k,)`` bool.

    Parameters
    ----------
    cover : shapely.Geometry
        From :func:`kept_floor_cover`.
    triangles_map : (k, 3, 3) float, metres, map frame
    """
    if len(triangles_map) == 0 or cover.is_empty:
        return np.zeros(len(triangles_map), dtype=bool)
    shapely.prepare(cover)
    return np.asarray(shapely.covers(cover, triangle_polygons(triangles_map)), dtype=bool)
