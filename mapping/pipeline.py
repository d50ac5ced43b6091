"""The thesis's floor-mapping pipeline over a capture folder (thesis chapter 2).

Per frame: read the PLY -> decimate (2.2) -> RANSAC planes (2.3) -> identify the floor (2.3.2;
with no floor plane, the manifest's ``tilt_deg`` / ``height_m`` when given) -> seed point and
triangle (2.4.1) -> region growing (2.4) -> level -> rotation from matched walls (2.5) -> merge
into the map frame (2.5) -> removal of the floor already inside the contour of the frames before
(2.8, the contour recomputed after each frame). Then all floor triangles kept together:
rasterise, trace the contour and its holes (2.6), build the floor polygon, and the sub-pixel
contour.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import shapely

from kinect_model.errors import NoFloorFound
from kinect_model.ply import read_ply
from mapping.capture_io import FrameInput, read_capture
from mapping.contour import (
    contour_polygon,
    floor_geometry,
    rasterise,
    subpixel_contour,
    trace_contours,
)
from mapping.decimate import decimate
from mapping.floor import (
    floor_from_tilt,
    identify_floor,
    levelling_rotation,
    select_seed,
    sensor_tilt_deg,
)
from mapping.map_io import read_map, write_map
from mapping.merge import match_walls, transform_to_map
from mapping.params import PipelineParams
from mapping.ransac import Plane, find_planes
from mapping.region_growing import grow_region
from mapping.results import MAP_FRAME, STAGES, FrameArtifacts, FrameResult, MapResult

__all__ = [
    "MAP_FRAME",
    "STAGES",
    "FrameArtifacts",
    "FrameResult",
    "MapResult",
    "map_capture",
    "map_frame",
    "read_map",
    "remove_common_points",
    "write_map",
]

ProgressCallback = Callable[[int, int], None]


def _planes_list(planes: list[Plane]) -> list[list[float]]:
    return [[float(v) for v in plane.abcd] for plane in planes]


def _find_floor(planes: list[Plane], vertices: np.ndarray, frame: FrameInput,
                params: PipelineParams) -> tuple[Plane, str]:
    try:
        return identify_floor(planes, max_tilt_deg=params.floor.max_tilt_deg,
                              parallel_tolerance_deg=params.floor.parallel_tolerance_deg), \
            "floor_plane"
    except NoFloorFound as exc:
        if params.floor.fallback != "manifest" or frame.tilt_deg is None:
            raise
        try:
            plane = floor_from_tilt(vertices, frame.tilt_deg, frame.height_m,
                                    params.ransac.distance_threshold_m)
        except NoFloorFound as fallback_exc:
            raise NoFloorFound(f"{exc}; manifest fallback: {fallback_exc}") from fallback_exc
        return plane, "manifest_tilt"


def map_frame(frame: FrameInput, params: PipelineParams, rng: np.random.Generator,
              previous_planes_levelled: np.ndarray | None,
              previous_rotation_deg: float | None, *,
              previous_plane_sizes: np.ndarray | None = None,
              previous_odometry_rotation_deg: float | None = None,
              previous_translation_m: tuple[float, float] | None = None,
              keep_artifacts: bool = False) -> FrameResult:
    """Find one frame's floor and bring it into the map frame (thesis 2.2 - 2.5).

    Parameters
    ----------
    frame : FrameInput
    params : PipelineParams
    rng : Generator
        RANSAC's sampling.
    previous_planes_levelled : (p, 4) float or None
        Planes of the previous used frame in its levelled frame.
    previous_rotation_deg : float or None
        Rotation used for that frame, degrees.
    previous_plane_sizes : (p,) int, optional
        Consensus sizes of those planes (the largest matched wall is used).
    previous_odometry_rotation_deg : float, optional
        That frame's odometry heading; the prior of the wall matching is this frame's odometry
        heading minus it (0 when not given).
    previous_translation_m : (2,) float, optional
        That frame's odometry translation (separates parallel walls by offset).
    keep_artifacts : bool
        Attach a :class:`FrameArtifacts` (``kept_after_common_removal`` still None).

    Returns
    -------
    FrameResult
        With ``skipped`` set (and no floor) when the frame has no floor plane or no face on it.
        Common points are not removed here (see :func:`remove_common_points`).

    Raises
    ------
    PlyFormatError
        When the frame file cannot be read.
    """
    timings = dict.fromkeys(STAGES[:-1], 0.0)
    clock = time.perf_counter()

    mesh = read_ply(frame.path)
    vertices, faces = mesh.vertices, mesh.faces
    n_vertices, n_faces = len(vertices), len(faces)
    timings["read"], clock = time.perf_counter() - clock, time.perf_counter()

    if params.decimation.enabled:
        vertices, faces = decimate(vertices, faces, params.decimation.target_faces)
    timings["decimate"], clock = time.perf_counter() - clock, time.perf_counter()

    planes = find_planes(vertices, params.ransac, rng)
    timings["ransac"], clock = time.perf_counter() - clock, time.perf_counter()

    common = dict(file=frame.file, n_vertices=n_vertices, n_faces=n_faces,
                  n_faces_decimated=len(faces), planes=_planes_list(planes),
                  translation_m=[float(v) for v in frame.translation_m], timings_s=timings)
    try:
        floor, levelling = _find_floor(planes, vertices, frame, params)
        seed = select_seed(vertices, faces, floor, params.region_growing)
    except NoFloorFound as exc:
        timings["region_growing"] = time.perf_counter() - clock
        return FrameResult(**common, floor_plane=None, n_floor_faces=0, sensor_height_m=None,
                           rotation_deg=None, estimated_rotation_deg=None, skipped=str(exc))
    region = grow_region(vertices, faces, seed.face, params.region_growing, floor)
    timings["region_growing"], clock = time.perf_counter() - clock, time.perf_counter()

    rotation_cam_to_lev = levelling_rotation(floor.normal)
    planes_levelled = np.array([np.append(rotation_cam_to_lev @ p.normal, p.offset)
                                for p in planes]).reshape(-1, 4)
    plane_sizes = np.array([len(p.inliers) for p in planes], dtype=np.int64)

    matches = []
    if previous_planes_levelled is not None:
        prior = frame.rotation_deg - (previous_odometry_rotation_deg
                                      if previous_odometry_rotation_deg is not None
                                      else frame.rotation_deg)
        matches = match_walls(
            previous_planes_levelled, planes_levelled, prior_deg=prior,
            gate_deg=params.merge.match_gate_deg, max_tilt_deg=params.merge.wall_max_tilt_deg,
            sizes_a=previous_plane_sizes, sizes_b=plane_sizes,
            min_wall_fraction=params.merge.min_wall_fraction,
            translation_a=previous_translation_m, translation_b=frame.translation_m,
            rotation_a_deg=previous_rotation_deg or 0.0)
    estimated = matches[0].angle_deg if matches else None
    rotation, rotation_from = frame.rotation_deg, "odometry"
    if params.rotation_source == "planes" and previous_rotation_deg is not None \
            and estimated is not None:
        rotation, rotation_from = previous_rotation_deg + estimated, "planes"
    levelled = vertices @ rotation_cam_to_lev.T
    vertices_map = transform_to_map(levelled, frame.translation_m, rotation)
    triangles_map = vertices_map[faces[region]]
    timings["merge"] = time.perf_counter() - clock

    artifacts = None
    if keep_artifacts:
        labels = np.full(len(vertices), -1, dtype=np.int64)
        for k, plane in enumerate(planes):
            labels[plane.inliers] = k
        artifacts = FrameArtifacts(vertices=vertices_map, faces=faces, plane_labels=labels,
                                   floor_faces=region)
    seed_info = {"vertex": seed.vertex, "face": seed.face, "case": seed.case,
                 "point_m": [float(v) for v in vertices[seed.vertex]], "in_box": seed.in_box}
    return FrameResult(**common, floor_plane=[float(v) for v in floor.abcd],
                       n_floor_faces=len(region), sensor_height_m=floor.offset,
                       rotation_deg=float(rotation), estimated_rotation_deg=estimated,
                       skipped=None, levelling=levelling,
                       tilt_deg=sensor_tilt_deg(floor.normal), seed=seed_info,
                       rotation_from=rotation_from,
                       rotation_matches=[m.to_dict(used=(i == 0))
                                         for i, m in enumerate(matches)],
                       artifacts=artifacts, floor_triangles_map=triangles_map,
                       planes_levelled=planes_levelled, plane_sizes=plane_sizes)


def _raster_of(triangles_map: np.ndarray, params: PipelineParams):
    xy = triangles_map[:, :, :2]
    if params.raster.fill == "points":
        xy = xy.reshape(-1, 2)
    return xy, rasterise(xy, params.raster.pixel_size_m)


def _contours(raster, params: PipelineParams):
    c = params.contour
    return trace_contours(raster, connectivity=c.connectivity, first_step=c.first_step,
                          direction=c.direction, pixel_to_world=c.pixel_to_world,
                          min_hole_pixels=c.min_hole_pixels)


def remove_common_points(triangles_map: np.ndarray, previous_triangles_map: np.ndarray,
                         params: PipelineParams) -> np.ndarray:
    """Which floor triangles of a new frame are not already in the map (thesis 2.8).

    Step 1: the contour of the frames before (rasterised and traced as in 2.6, with its holes
    as polygon interiors unless ``params.common_points.polygon == "outer_contour"``). Step 2:
    MATLAB's ``inpolygon`` (points on the boundary count as inside) on the new triangles'
    vertices (or centroids); a triangle is dropped when all its vertices (its centroid) are
    inside.

    Parameters
    ----------
    triangles_map : (k, 3, 3) float, metres, map frame
    previous_triangles_map : (q, 3, 3) float, metres, map frame
        The floor kept from all the frames before.
    params : PipelineParams

    Returns
    -------
    (k,) bool
        True for the triangles to keep.
    """
    if len(previous_triangles_map) == 0 or len(triangles_map) == 0:
        return np.ones(len(triangles_map), dtype=bool)
    _, raster = _raster_of(previous_triangles_map, params)
    contours = _contours(raster, params)
    holes = contours.holes_m if params.common_points.polygon == "contour_with_holes" else []
    polygon = contour_polygon(contours.outer_m, holes)
    xy = triangles_map[:, :, :2]
    if params.common_points.test == "centroid":
        inside = shapely.intersects_xy(polygon, *xy.mean(axis=1).T)
    else:
        inside = shapely.intersects_xy(polygon, *xy.reshape(-1, 2).T).reshape(-1, 3).all(axis=1)
    return ~np.asarray(inside, dtype=bool)


def map_capture(capture_dir: str | Path, params: PipelineParams = PipelineParams(),
                progress: ProgressCallback | None = None, *,
                keep_artifacts: bool = False) -> MapResult:
    """Map the floor of a capture folder (thesis chapter 2).

    Parameters
    ----------
    capture_dir : str or Path
        A capture folder (``capture.json`` + PLY frames, Kinect camera frame).
    params : PipelineParams
    progress : callable(frame_index, n_frames), optional
        Called after each frame.
    keep_artifacts : bool
        Give each used frame's result its :class:`FrameArtifacts` (for figures; see
        :mod:`mapping.results`).

    Returns
    -------
    MapResult

    Raises
    ------
    CaptureError
        For a bad capture folder.
    PlyFormatError
        For an unreadable frame.
    NoFloorFound
        When no frame has a floor. A single frame without one is skipped with a warning.
    """
    if not isinstance(params, PipelineParams):
        raise TypeError(f"params must be a PipelineParams, got {type(params).__name__}")
    frames_in = read_capture(capture_dir)
    results: list[FrameResult] = []
    warnings: list[str] = []
    notes: list[str] = []
    previous: FrameResult | None = None
    previous_input: FrameInput | None = None
    kept: list[np.ndarray] = []
    for index, frame in enumerate(frames_in):
        rng = np.random.default_rng([params.seed, index])
        result = map_frame(
            frame, params, rng,
            None if previous is None else previous.planes_levelled,
            None if previous is None else previous.rotation_deg,
            previous_plane_sizes=None if previous is None else previous.plane_sizes,
            previous_odometry_rotation_deg=None if previous_input is None
            else previous_input.rotation_deg,
            previous_translation_m=None if previous_input is None
            else previous_input.translation_m,
            keep_artifacts=keep_artifacts)
        if result.skipped is not None:
            warnings.append(f"frame {index} ({frame.file}) skipped: {result.skipped}")
        else:
            if previous is not None and params.rotation_source == "planes" and \
                    result.estimated_rotation_deg is None:
                # The thesis's fallback, not a fault: consecutive frames may share no wall.
                notes.append(f"frame {index} ({frame.file}): no wall matched the previous "
                             "frame's; odometry rotation used")
            if result.levelling == "manifest_tilt":
                warnings.append(f"frame {index} ({frame.file}): no floor plane; levelled from "
                                "the manifest's tilt_deg")
            result = _remove_common(result, kept, params)
            kept.append(result.floor_triangles_map)
            previous, previous_input = result, frame
        results.append(result)
        if progress is not None:
            progress(index, len(frames_in))

    used = [r for r in results if r.skipped is None and r.n_floor_faces > 0]
    if not used or not any(len(t) for t in kept):
        raise NoFloorFound(f"{capture_dir}: no floor found in any of {len(results)} frames")

    clock = time.perf_counter()
    xy, raster = _raster_of(np.concatenate(kept), params)
    contours = _contours(raster, params)
    geometry = floor_geometry(raster)
    subpixel = (subpixel_contour(xy, raster, params.contour.subpixel_supersample)
                if params.contour.subpixel else None)
    contour_s = time.perf_counter() - clock

    per_frame = [r.timings_s for r in results]
    total = {stage: float(sum(t.get(stage, 0.0) for t in per_frame)) for stage in STAGES[:-1]}
    total["contour"] = contour_s
    total["all"] = float(sum(total.values()))
    return MapResult(contour_m=contours.outer_m, floor_geometry=geometry,
                     floor_area_m2=float(geometry.area), raster=raster, frames=results,
                     timings_s={"per_frame": per_frame, "total": total}, warnings=warnings,
                     params=params, contour_holes_m=contours.holes_m,
                     contour_subpixel_m=subpixel, notes=notes)


def _remove_common(result: FrameResult, kept: list[np.ndarray], params: PipelineParams
                   ) -> FrameResult:
    if not params.common_points.enabled:
        return result
    clock = time.perf_counter()
    triangles = result.floor_triangles_map
    keep = (remove_common_points(triangles, np.concatenate(kept), params) if kept
            else np.ones(len(triangles), dtype=bool))
    result.timings_s["common_points"] = time.perf_counter() - clock
    artifacts = result.artifacts
    if artifacts is not None:
        artifacts = dataclasses.replace(artifacts, kept_after_common_removal=keep)
    return dataclasses.replace(result, floor_triangles_map=triangles[keep],
                               n_floor_faces_kept=int(keep.sum()), artifacts=artifacts)
