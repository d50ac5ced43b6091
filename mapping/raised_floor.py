"""Floor that a nearer frame saw raised, taken out of the merged map (issue 19, not in the thesis).

Region growing under Kinect noise (:func:`mapping.region_growing.grow_region`) accepts a face
as floor when its corners lie within the noise band of the floor plane,
``band(r) = band_base_m + band_per_m2 * r^2`` (7 mm at 1 m, 1.9 cm at 2 m, 3.9 cm at 3 m). A
2 cm door sill seen from 3 m lies inside that band and is mapped as floor; a frame that sees
the same sill from 1.2 m (band 9 mm) sees it clearly raised. This module carries that second
frame's evidence across frames:

* **raised evidence** (:func:`raised_patches`): in each used frame, a vertex is raised when its
  height above the frame's floor plane is between ``RaisedFloorParams.min_height_m`` and
  ``max_height_m`` and at least ``vertex_band_fraction`` of the noise band at its range from
  the sensor (the range, not the depth along the optical axis, so the band is never narrower
  than the one region growing used). A face with three raised corners that is level (its
  normal within ``max_tilt_deg`` of vertical: a tread, not a riser, a wall's foot or a box's
  face, whose points the depth noise scatters over the floor in front of them) is raised. An
  edge-connected patch of raised faces of at least ``min_patch_area_m2`` (3D area) is
  evidence when its corners' mean height is at least ``band_factor`` times their mean band:
  one reading's noise is about a band / 2.5, the mean of a patch's tens of corners is known to
  millimetres, so a sill at 0.75-0.9 of the band (2 cm seen from 2 m) is clearly raised.
  ``max_height_m`` keeps what hangs above the floor (a table top at 0.7 m, a shelf) from
  counting: the floor under a table is floor.
* **floor evidence** (:func:`floor_evidence`): every used frame's grown floor triangles
  (before the removal of common points, so a nearer frame's floor claim counts even where an
  earlier frame's triangles were kept), each with the largest band among its corners.
* **conflict** (:func:`raised_region`): a floor triangle whose band holds the patch's height
  is consistent with it (that frame could not tell the raised surface from the floor); one
  whose band is below the patch's height would have seen it raised, had it been, and keeps
  the place as floor. The cut is each patch's footprint (its faces' x, y, grown by
  ``buffer_m``) less the floor triangles of that second kind.

Only what the frames measured is used (heights, ranges, the noise model); no ground truth.
:func:`mapping.pipeline.map_capture` cuts the region from the floor polygon and contour pieces
(as :mod:`mapping.wall_clip` does; the binary image stays as the thesis draws it) when
``RaisedFloorParams.enabled`` (floorbench rules; off under ``--rules thesis``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from shapely.geometry import Polygon

from mapping.params import RaisedFloorParams, RegionGrowingParams
from mapping.region_growing import face_adjacency

__all__ = ["FloorEvidence", "RaisedEvidence", "RaisedPatch", "band_at_range_m", "floor_evidence",
           "raised_patches", "raised_region"]


@dataclass(frozen=True)
class RaisedPatch:
    """One frame's connected patch of faces seen clearly above the floor.

    Attributes
    ----------
    footprint : Polygon or MultiPolygon, metres, map frame
        The patch's faces projected on the floor, grown by ``RaisedFloorParams.buffer_m``.
    band_m : float, metres
        The mean noise band of its corners.
    height_m : float, metres
        Mean height of its corners above the frame's floor.
    frame : int
        Index of the frame in the capture.
    """

    footprint: object
    band_m: float
    height_m: float
    frame: int


@dataclass(frozen=True)
class FloorEvidence:
    """One frame's grown floor triangles with their confidence.

    Attributes
    ----------
    triangles_xy : (k, 3, 2) float64, metres, map frame
    band_m : (k,) float64, metres
        The largest noise band among each triangle's corners.
    """

    triangles_xy: np.ndarray
    band_m: np.ndarray


def band_at_range_m(points_map: np.ndarray, sensor_xy: np.ndarray,
                    band: RegionGrowingParams) -> np.ndarray:
    """Region growing's noise band (:func:`mapping.region_growing.noise_band_m`) at each point's
    range from the sensor.

    Parameters
    ----------
    points_map : (..., 3) float, metres, map frame (the sensor at ``(x, y, 0)``)
    sensor_xy : (2,) float, metres
    band : RegionGrowingParams
        ``band_base_m``, ``band_per_m2``.

    Returns
    -------
    (...,) float64, metres
        ``band_base_m + band_per_m2 * r^2``; the range ``r`` is at least the depth along the
        optical axis, so this band is never narrower than the one the floor was grown with.
    """
    points = np.asarray(points_map, dtype=np.float64)
    sensor = np.array([sensor_xy[0], sensor_xy[1], 0.0])
    r2 = np.sum((points - sensor) ** 2, axis=-1)
    return band.band_base_m + band.band_per_m2 * r2


def _edge_components(faces: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Label of the edge-connected component of each kept face (-1 for the others)."""
    kept = np.flatnonzero(keep)
    labels = np.full(len(faces), -1, dtype=np.int64)
    if len(kept) == 0:
        return labels
    neighbours = face_adjacency(faces[kept])      # region growing's edge neighbours
    rows = np.repeat(np.arange(len(kept)), np.diff(neighbours.indptr))
    graph = coo_matrix((np.ones(len(rows)), (rows, neighbours.indices)),
                       shape=(len(kept), len(kept)))
    _, labels[kept] = connected_components(graph, directed=False)
    return labels


def raised_patches(vertices_map: np.ndarray, faces: np.ndarray, sensor_xy: np.ndarray,
                   sensor_height_m: float, params: RaisedFloorParams,
                   band: RegionGrowingParams, frame: int = 0) -> list[RaisedPatch]:
    """The patches of one frame's mesh seen clearly above its floor (see the module's text).

    Parameters
    ----------
    vertices_map : (n, 3) float, metres, map frame
        The frame's (decimated) mesh, levelled and merged: its floor at ``z = -sensor_height_m``,
        its sensor at ``(sensor_xy, 0)``.
    faces : (m, 3) int
    sensor_xy : (2,) float, metres
    sensor_height_m : float, metres
    params : RaisedFloorParams
    band : RegionGrowingParams
        The noise band's ``band_base_m`` and ``band_per_m2``.
    frame : int
        Recorded in each patch.

    Returns
    -------
    list of RaisedPatch
    """
    vertices = np.asarray(vertices_map, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) == 0:
        return []
    height = vertices[:, 2] + sensor_height_m
    vertex_band = band_at_range_m(vertices, sensor_xy, band)
    raised_vertex = ((height >= params.min_height_m) & (height <= params.max_height_m)
                     & (height >= params.vertex_band_fraction * vertex_band))
    corners = vertices[faces]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    areas = 0.5 * np.linalg.norm(cross, axis=1)
    # a tread (a sill's, a step's top), not a riser or a wall's or a box's face: noise pushes
    # those faces' points off them in x, y, into the floor in front
    level = np.abs(cross[:, 2]) >= np.cos(np.radians(params.max_tilt_deg)) * 2 * areas
    raised_face = raised_vertex[faces].all(axis=1) & level & (areas > 0)
    labels = _edge_components(faces, raised_face)
    patches = []
    n_labels = int(labels.max()) + 1
    if n_labels == 0:
        return []
    patch_area = np.bincount(labels[raised_face], weights=areas[raised_face],
                             minlength=n_labels)
    for label in np.flatnonzero(patch_area >= params.min_patch_area_m2):
        members = np.flatnonzero(labels == label)
        corner_ids = np.unique(faces[members])
        # the patch as a whole clearly above the floor: its mean height at least band_factor
        # times its corners' mean band (a single corner's noise is about band / 2.5; a patch
        # of noise its corners were picked for lies at about 0.7 bands)
        mean_height = float(height[corner_ids].mean())
        mean_band = float(vertex_band[corner_ids].mean())
        if mean_height < params.band_factor * mean_band:
            continue
        triangles = shapely.polygons(corners[members][:, :, :2])
        footprint = shapely.union_all(shapely.buffer(triangles, params.buffer_m,
                                                     quad_segs=2))
        patches.append(RaisedPatch(footprint=footprint, band_m=mean_band,
                                   height_m=mean_height, frame=int(frame)))
    return patches


def floor_evidence(triangles_map: np.ndarray, sensor_xy: np.ndarray,
                   band: RegionGrowingParams) -> FloorEvidence:
    """One frame's grown floor triangles (map frame) with the largest band at their corners.

    Parameters
    ----------
    triangles_map : (k, 3, 3) float, metres, map frame
    sensor_xy : (2,) float, metres
    band : RegionGrowingParams

    Returns
    -------
    FloorEvidence
    """
    triangles = np.asarray(triangles_map, dtype=np.float64).reshape(-1, 3, 3)
    return FloorEvidence(triangles_xy=triangles[:, :, :2].copy(),
                         band_m=band_at_range_m(triangles, sensor_xy, band).max(axis=1)
                         if len(triangles) else np.zeros(0))


def raised_region(patches: list[RaisedPatch], floors: list[FloorEvidence]):
    """What the raised evidence takes out of the merged floor.

    Each patch's footprint, less the floor triangles (of any frame) whose band is smaller than
    the patch's height (a frame that would have seen it raised, had it been, saw floor); the
    union over the patches.

    Parameters
    ----------
    patches : list of RaisedPatch
    floors : list of FloorEvidence

    Returns
    -------
    Polygon or MultiPolygon
        Empty when there is no patch.
    """
    if not patches:
        return Polygon()
    triangles = [f.triangles_xy for f in floors if len(f.band_m)]
    if triangles:
        all_xy = np.concatenate(triangles)
        all_band = np.concatenate([f.band_m for f in floors if len(f.band_m)])
        polygons = shapely.polygons(all_xy)
        tree = shapely.STRtree(polygons)
    cuts = []
    for patch in patches:
        cut = patch.footprint
        if triangles:
            near = tree.query(cut, predicate="intersects")
            surer = near[all_band[near] < patch.height_m]
            if len(surer):
                cut = cut.difference(shapely.union_all(polygons[surer]))
        if not cut.is_empty:
            cuts.append(cut)
    if not cuts:
        return Polygon()
    return shapely.union_all(cuts)


class RaisedEvidence:
    """The raised and floor evidence of a capture's used frames, gathered frame by frame in
    :func:`mapping.pipeline.map_capture` and cut from the map at the end.

    Parameters
    ----------
    params : PipelineParams
        ``raised_floor`` (off: :meth:`add` keeps nothing, :meth:`clip` cuts nothing) and
        ``region_growing`` (the noise band).
    """

    def __init__(self, params) -> None:
        self.params = params
        self.patches: list[RaisedPatch] = []
        self.floors: list[FloorEvidence] = []

    def add(self, index: int, result) -> None:
        """Keep a used frame's evidence: ``result`` before the removal of common points, with
        its decimated mesh in the map frame (``FrameResult.mesh_map``, else its
        :class:`mapping.results.FrameArtifacts`)."""
        mesh = getattr(result, "mesh_map", None)
        if mesh is None and result.artifacts is not None:
            mesh = (result.artifacts.vertices, result.artifacts.faces)
        if not self.params.raised_floor.enabled or mesh is None:
            return
        sensor_xy = np.asarray(result.translation_m[:2], dtype=np.float64)
        band = self.params.region_growing
        self.patches += raised_patches(mesh[0], mesh[1],
                                       sensor_xy, float(result.sensor_height_m),
                                       self.params.raised_floor, band, frame=index)
        self.floors.append(floor_evidence(result.floor_triangles_map, sensor_xy, band))

    def clip(self, geometry, contours):
        """The map's floor polygon and contour pieces less :func:`raised_region`.

        Returns
        -------
        geometry, contours, region
            As :func:`mapping.wall_clip.clip_map`; ``region`` None (inputs unchanged) when
            off or nothing is cut.
        """
        from mapping.wall_clip import cut_map

        if not self.params.raised_floor.enabled:
            return geometry, contours, None
        region = raised_region(self.patches, self.floors)
        if region.is_empty or not region.intersects(geometry):
            return geometry, contours, None
        return cut_map(geometry, contours, region, self.params.contour.min_piece_area_m2)
