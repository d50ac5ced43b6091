"""Result objects of the pipeline: one per frame, one per capture (thesis chapter 2)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from shapely.geometry import MultiPolygon, Polygon

from mapping.contour import Raster
from mapping.params import PipelineParams

__all__ = ["MAP_FRAME", "STAGES", "FrameResult", "MapResult"]

MAP_FRAME = ("common map frame (thesis 2.5): origin at the first frame's sensor, levelled, z up, "
             "the first sensor's forward along -x and its left along -y; metres")

#: Keys of the per-stage timings.
STAGES = ("read", "decimate", "ransac", "region_growing", "merge", "contour")


@dataclass(frozen=True, eq=False)
class FrameResult:
    """What the pipeline found in one frame.

    Attributes
    ----------
    file : str
        The frame's path as in ``capture.json``.
    n_vertices, n_faces : int
        Size of the mesh read.
    n_faces_decimated : int
        Faces after decimation (``n_faces`` when decimation is off or not needed).
    planes : list of [A, B, C, D]
        RANSAC planes, camera frame, normalised (``D >= 0``).
    floor_plane : [A, B, C, D] or None
        The plane identified as floor; None for a skipped frame.
    n_floor_faces : int
        Faces grown into the floor region.
    sensor_height_m : float or None
        ``D`` of the floor plane, metres.
    rotation_deg : float or None
        Rotation about z used to merge the frame, degrees.
    estimated_rotation_deg : float or None
        Heading change from the previous used frame estimated from wall normals (thesis 2.5),
        degrees; None for the first frame or when no wall matched.
    translation_m : [tx, ty]
        Odometry translation used, metres.
    skipped : str or None
        Why the frame was left out of the map.
    timings_s : dict of str to float
        Seconds per stage (``read``, ``decimate``, ``ransac``, ``region_growing``, ``merge``).
    """

    file: str
    n_vertices: int
    n_faces: int
    n_faces_decimated: int
    planes: list[list[float]]
    floor_plane: list[float] | None
    n_floor_faces: int
    sensor_height_m: float | None
    rotation_deg: float | None
    estimated_rotation_deg: float | None
    translation_m: list[float]
    skipped: str | None
    timings_s: dict[str, float]
    # Not serialised: the frame's floor triangles in the map frame, (k, 3, 3) metres, and its
    # planes in its own levelled frame (for the next frame's rotation estimate).
    floor_triangles_map: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)),
                                            repr=False)
    planes_levelled: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)), repr=False)

    def to_dict(self) -> dict:
        """JSON-ready dict (without the arrays)."""
        return {
            "file": self.file, "n_vertices": self.n_vertices, "n_faces": self.n_faces,
            "n_faces_decimated": self.n_faces_decimated, "planes": self.planes,
            "floor_plane": self.floor_plane, "n_floor_faces": self.n_floor_faces,
            "sensor_height_m": self.sensor_height_m, "rotation_deg": self.rotation_deg,
            "estimated_rotation_deg": self.estimated_rotation_deg,
            "translation_m": self.translation_m, "skipped": self.skipped,
            "timings_s": self.timings_s,
        }


@dataclass(frozen=True, eq=False)
class MapResult:
    """The map of a capture.

    Attributes
    ----------
    contour_m : (k, 2) float64, metres, map frame
        Outer contour, closed, counter-clockwise (thesis 2.6).
    floor_geometry : Polygon or MultiPolygon, map frame
        Exact union of the floor pixels, with holes.
    floor_area_m2 : float
        Area of ``floor_geometry``, square metres.
    raster : Raster
        The binary floor image.
    frames : list of FrameResult
    timings_s : dict
        ``{"per_frame": [{stage: s}], "total": {stage: s, "all": s}}``, seconds.
    warnings : list of str
    params : PipelineParams
    """

    contour_m: np.ndarray
    floor_geometry: Polygon | MultiPolygon
    floor_area_m2: float
    raster: Raster
    frames: list[FrameResult]
    timings_s: dict
    warnings: list[str]
    params: PipelineParams
