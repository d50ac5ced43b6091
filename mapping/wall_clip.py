"""The map's floor clipped behind the walls the frames saw (issue 19, not in the thesis).

The thesis's binary image (2.6) marks a pixel as floor when its centre lies on the floor
(``raster.fill="triangles"``). Where the floor ends at a wall, the pixels that straddle the
wall and have their centre on the floor side are floor whole: a straight wall crossing the
pixels at random places leaves about an eighth of a pixel beyond it per pixel of wall
(0.006 m² per metre of wall at 5 cm pixels), which is most of the false floor left under
Kinect noise (issue 19, session 4).

Where a frame's wall plane is known this module cuts that sliver off the map's vector outputs
(the floor polygon and the contour pieces), leaving the binary image as the thesis draws it:

* the walls are the frame's vertical RANSAC planes that pass the wall test
  (:func:`mapping.merge.wall_mask`: extent and inlier support, so a pillar's face is no wall);
* along each wall, the stretches where the wall stands on the floor are the runs of its
  inliers between ``WallParams.min_height_m`` and ``WallParams.clip_band_m`` above the floor
  (gaps up to ``WallParams.clip_max_gap_m`` bridged), so a doorway or a pass-through, where no
  wall inlier reaches the floor, is left open and the floor seen through it is kept;
* behind each stretch, on the far side of the wall's foot (the median of its footing inliers,
  piece by piece of at most ``FOOT_PIECE_M``) from the frame's sensor, a strip ``WallParams.clip_depth_m`` deep, starting as far in from
  each end of the stretch, is not floor (:func:`behind_walls`); the map's floor polygon and
  contour pieces lose what lies in the strips of all used frames (:func:`clip_map`).

The strip is shallower than a wall is thick (5 cm against the 10-12 cm of the scenes' walls),
so the floor on a wall's other side, seen from the other side, is not touched.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.polygon import orient

from mapping.merge import rotation_z, wall_mask

__all__ = ["behind_walls", "clip_geometry", "clip_map", "clip_pieces", "wall_footings"]


#: Longest piece of a wall's footing with one foot line: a plane fitted a few tenths of a
#: degree off the wall's direction (seen under Kinect noise) is 1 cm off it 2 m along, 1-2 mm
#: over half a metre.
FOOT_PIECE_M = 0.5


def wall_footings(points_levelled: np.ndarray, plane_levelled: np.ndarray,
                  sensor_height_m: float, *, min_height_m: float, max_height_m: float,
                  max_gap_m: float, piece_m: float = FOOT_PIECE_M) -> np.ndarray:
    """Where along a vertical plane its inliers reach the floor, and where its foot is there.

    Parameters
    ----------
    points_levelled : (n, 3) float, metres
        The plane's inliers in the frame's levelled frame (sensor at the origin, floor at
        ``z = -sensor_height_m``).
    plane_levelled : (4,) float
        ``[a, b, c, d]``, levelled frame; ``(a, b)`` not zero.
    sensor_height_m : float, metres
    min_height_m, max_height_m : float, metres
        The inliers counted (the footing's) lie between these heights above the floor.
    max_gap_m : float, metres
        Wider gaps between consecutive footing inliers along the plane split a stretch.
    piece_m : float, metres
        Each stretch is cut into equal pieces at most this long, each with its own foot line.

    Returns
    -------
    (k, 3) float64, metres
        ``[u0, u1, offset]`` per piece: ``u`` along the direction ``(-n_y, n_x)`` of the
        plane's unit horizontal normal ``n`` (turned towards the sensor), a stretch running
        between its extreme footing inliers (not bin edges: it ends where the wall is last
        seen); ``offset`` the piece's foot line ``n . xy + offset = 0``, the median of its
        footing inliers' ``-n . xy``. Not the plane's own trace: a plane fitted a little off
        vertical (the floor's points along its foot pull it) or off the wall's direction moves
        its trace by centimetres.
    """
    points = np.asarray(points_levelled, dtype=np.float64).reshape(-1, 3)
    height = points[:, 2] + float(sensor_height_m)
    foot = points[(height >= min_height_m) & (height <= max_height_m)]
    if len(foot) == 0:
        return np.zeros((0, 3))
    n = _towards_sensor(plane_levelled)
    u = foot[:, :2] @ np.array([-n[1], n[0]])
    order = np.argsort(u)
    u, v = u[order], -(foot[order, :2] @ n)
    breaks = np.flatnonzero(np.diff(u) > max_gap_m)
    pieces = []
    for a, b in zip(np.concatenate([[0], breaks + 1]), np.concatenate([breaks + 1, [len(u)]])):
        count = max(1, math.ceil((u[b - 1] - u[a]) / piece_m))
        edges = np.linspace(u[a], u[b - 1], count + 1)
        which = np.minimum(np.searchsorted(edges, u[a:b], side="right") - 1, count - 1)
        for k in range(count):
            inside = v[a:b][which == k]
            if len(inside):
                pieces.append((edges[k], edges[k + 1], float(np.median(inside))))
    return np.array(pieces, dtype=np.float64).reshape(-1, 3)


def _towards_sensor(plane_levelled: np.ndarray) -> np.ndarray:
    """The plane's unit horizontal normal, turned towards the sensor (the levelled frame's
    origin, on the side of positive ``d``)."""
    plane = np.asarray(plane_levelled, dtype=np.float64)
    n = plane[:2] / float(np.hypot(plane[0], plane[1]))
    return -n if plane[3] < 0 else n


def behind_walls(frames, params) -> Polygon | MultiPolygon:
    """The strips behind the used frames' walls that are not floor, map frame (module
    docstring).

    Parameters
    ----------
    frames : list of mapping.results.FrameResult
        Skipped frames and frames without planes are passed over.
    params : mapping.params.PipelineParams
        ``walls`` (the wall test, the footing band, ``clip_depth_m``, ``clip_max_gap_m``) and
        ``merge.wall_max_tilt_deg`` (a plane is vertical when its normal is within this of
        horizontal).

    Returns
    -------
    Polygon or MultiPolygon, metres, map frame
        The union of the strips; empty when no wall stands on the floor.
    """
    w = params.walls
    sin_tilt = math.sin(math.radians(params.merge.wall_max_tilt_deg))
    strips = []
    for frame in frames:
        if frame.skipped is not None or frame.sensor_height_m is None:
            continue
        planes = np.asarray(frame.pose_planes_levelled, dtype=np.float64).reshape(-1, 4)
        points = frame.plane_points_levelled
        if len(planes) == 0 or len(points) == 0:
            continue
        walls = wall_mask(points, planes, frame.sensor_height_m, w)
        turn = rotation_z(frame.rotation_deg)[:2, :2]
        shift = np.asarray(frame.translation_m, dtype=np.float64)[:2]
        for k, plane in enumerate(planes[:len(points)]):
            norm = float(np.linalg.norm(plane[:3]))
            if not walls[k] or norm == 0.0 or abs(plane[2]) / norm > sin_tilt:
                continue
            n = _towards_sensor(plane)
            along = np.array([-n[1], n[0]])
            pieces = wall_footings(points[k], plane, frame.sensor_height_m,
                                   min_height_m=w.min_height_m, max_height_m=w.clip_band_m,
                                   max_gap_m=w.clip_max_gap_m)
            # in from a stretch's ends by the strip's depth: the last footing inliers may lie
            # on the face round the corner, and a desk's corner would cut the floor beside it
            starts = np.r_[True, pieces[1:, 0] != pieces[:-1, 1]] if len(pieces) else []
            stops = np.r_[pieces[:-1, 1] != pieces[1:, 0], True] if len(pieces) else []
            for (u0, u1, offset), first, last in zip(pieces, starts, stops):
                u0, u1 = u0 + w.clip_depth_m * first, u1 - w.clip_depth_m * last
                if u1 <= u0:
                    continue
                foot = -offset * n
                corners = np.array([foot + u0 * along, foot + u1 * along,
                                    foot + u1 * along - w.clip_depth_m * n,
                                    foot + u0 * along - w.clip_depth_m * n])
                strips.append(Polygon(corners @ turn.T + shift))
    if not strips:
        return Polygon()
    return shapely.union_all(strips)


#: A hole the cut leaves with less area than this, square metres, is a floating-point artefact
#: (two of the cut's edges meeting a pixel corner 1e-16 m apart), not a hole: it is dropped.
ZERO_HOLE_AREA_M2 = 1e-10


def _without_zero_holes(polygon: Polygon) -> Polygon:
    holes = [ring for ring in polygon.interiors if Polygon(ring).area >= ZERO_HOLE_AREA_M2]
    return polygon if len(holes) == len(polygon.interiors) else Polygon(polygon.exterior, holes)


def _polygons(geometry) -> list[Polygon]:
    """The non-empty polygons of a difference's result, without zero-area holes."""
    if isinstance(geometry, Polygon):
        return [_without_zero_holes(geometry)] if not geometry.is_empty else []
    return [_without_zero_holes(g) for g in getattr(geometry, "geoms", [])
            if isinstance(g, Polygon) and not g.is_empty]


def clip_pieces(pieces: list, region, min_piece_area_m2: float) -> list:
    """Contour pieces without ``region``.

    Parameters
    ----------
    pieces : list of ((k, 2) float, list of (h, 2) float), metres
        Outer ring and holes of each piece, largest first (:class:`mapping.contour.Contours`
        ``pieces_m``).
    region : Polygon or MultiPolygon
        What is not floor (:func:`behind_walls`).
    min_piece_area_m2 : float, square metres
        A piece cut into parts keeps the parts at least this large (the largest part of the
        largest piece always).

    Returns
    -------
    list of ((k, 2) float64, list of (h, 2) float64)
        Largest first, closed rings: outer counter-clockwise, holes clockwise; ``pieces``
        itself when ``region`` is empty.
    """
    if region.is_empty:
        return pieces
    cut: list[Polygon] = []
    for rank, (outer, holes) in enumerate(pieces):
        polygon = shapely.make_valid(Polygon(outer, [h for h in holes if len(h) >= 4]))
        kept = sorted(_polygons(polygon.difference(region)), key=lambda g: -g.area)
        cut += [g for k, g in enumerate(kept) if g.area >= min_piece_area_m2 - 1e-12 or
                (rank == 0 and k == 0)]
    cut.sort(key=lambda g: -g.area)
    out = []
    for polygon in cut:
        polygon = orient(polygon, sign=1.0)
        out.append((np.asarray(polygon.exterior.coords, dtype=np.float64),
                    [np.asarray(ring.coords, dtype=np.float64) for ring in polygon.interiors]))
    return out


def clip_geometry(geometry: Polygon | MultiPolygon, region) -> Polygon | MultiPolygon:
    """The floor polygon without ``region`` (a Polygon or MultiPolygon again)."""
    if region.is_empty:
        return geometry
    parts = _polygons(geometry.difference(region))
    return parts[0] if len(parts) == 1 else MultiPolygon(parts) if parts else Polygon()


def clip_map(geometry, contours, frames, params):
    """The map's floor polygon and contours clipped behind the frames' walls
    (:func:`behind_walls`), when ``params.walls.clip_floor`` is on.

    Parameters
    ----------
    geometry : Polygon or MultiPolygon
        :func:`mapping.contour.floor_geometry` of the map's raster.
    contours : mapping.contour.Contours
        The raster's traced contours.
    frames : list of FrameResult
    params : PipelineParams

    Returns
    -------
    geometry : Polygon or MultiPolygon
    contours : mapping.contour.Contours
        ``pieces_m`` clipped, ``outer_m`` / ``holes_m`` the largest piece's; the pixel traces
        ``outer_px`` / ``holes_px`` as traced.
    region : Polygon, MultiPolygon or None
        What was cut (``MapResult.wall_clip``); None, with the inputs returned unchanged, when
        ``clip_floor`` is off or no wall stands on the floor.
    """
    if not params.walls.clip_floor:
        return geometry, contours, None
    region = behind_walls(frames, params)
    if region.is_empty:
        return geometry, contours, None
    return cut_map(geometry, contours, region, params.contour.min_piece_area_m2)


def cut_map(geometry, contours, region, min_piece_area_m2: float):
    """``(geometry, contours, region)``: the map's floor polygon and contour pieces without
    ``region`` (the largest piece left is ``outer_m`` / ``holes_m``; the contours unchanged if
    nothing is left); shared by :func:`clip_map` and the raised-floor cut."""
    pieces = clip_pieces(contours.pieces_m or [(contours.outer_m, contours.holes_m)], region,
                         min_piece_area_m2)
    if pieces:
        contours = dataclasses.replace(contours, outer_m=pieces[0][0], holes_m=pieces[0][1],
                                       pieces_m=pieces)
    return clip_geometry(geometry, region), contours, region
