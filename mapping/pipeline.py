"""The thesis's floor-mapping pipeline over a capture folder (thesis chapter 2).

Per frame: read the PLY -> decimate (2.2) -> RANSAC planes (2.3) -> identify the floor (2.3.2)
-> seed face (2.4.1) -> region growing (2.4) -> level -> merge into the map frame (2.5).
Then all floor triangles together: rasterise, trace the contour (2.6), build the floor polygon.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from kinect_model.errors import NoFloorFound
from kinect_model.ply import read_ply
from mapping.capture_io import FrameInput, read_capture
from mapping.contour import floor_geometry, rasterise, trace_outer_contour
from mapping.decimate import decimate
from mapping.floor import choose_seed_face, identify_floor, levelling_rotation
from mapping.merge import estimate_rotation_deg, transform_to_map
from mapping.map_io import read_map, write_map
from mapping.params import PipelineParams
from mapping.ransac import Plane, find_planes
from mapping.region_growing import grow_region
from mapping.results import MAP_FRAME, STAGES, FrameResult, MapResult

__all__ = ["MAP_FRAME", "STAGES", "FrameResult", "MapResult", "map_frame", "map_capture",
           "write_map", "read_map"]

ProgressCallback = Callable[[int, int], None]


def _planes_list(planes: list[Plane]) -> list[list[float]]:
    return [[float(v) for v in plane.abcd] for plane in planes]


def map_frame(frame: FrameInput, params: PipelineParams, rng: np.random.Generator,
              previous_planes_levelled: np.ndarray | None,
              previous_rotation_deg: float | None) -> FrameResult:
    """Find one frame's floor and bring it into the map frame (thesis 2.2 - 2.5).

    Parameters
    ----------
    frame : FrameInput
    params : PipelineParams
    rng : Generator
        RANSAC's sampling.
    previous_planes_levelled : (p, 4) float or None
        Planes of the previous used frame in its levelled frame (for ``rotation_source="planes"``).
    previous_rotation_deg : float or None
        Rotation used for that frame, degrees.

    Returns
    -------
    FrameResult
        With ``skipped`` set (and no floor) when the frame has no floor plane or no face on it.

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
        floor = identify_floor(planes)
        seed = choose_seed_face(vertices, faces, floor, params.region_growing)
    except NoFloorFound as exc:
        timings["region_growing"] = time.perf_counter() - clock
        return FrameResult(**common, floor_plane=None, n_floor_faces=0, sensor_height_m=None,
                           rotation_deg=None, estimated_rotation_deg=None, skipped=str(exc))
    region = grow_region(vertices, faces, seed, params.region_growing, floor)
    timings["region_growing"], clock = time.perf_counter() - clock, time.perf_counter()

    rotation_cam_to_lev = levelling_rotation(floor.normal)
    planes_levelled = np.array([np.append(rotation_cam_to_lev @ p.normal, p.offset)
                                for p in planes]).reshape(-1, 4)
    estimated = None
    if previous_planes_levelled is not None:
        estimated = estimate_rotation_deg(previous_planes_levelled, planes_levelled)
    rotation = frame.rotation_deg
    if params.rotation_source == "planes" and previous_rotation_deg is not None \
            and estimated is not None:
        rotation = previous_rotation_deg + estimated
    triangles = vertices[faces[region]] @ rotation_cam_to_lev.T
    triangles_map = transform_to_map(triangles, frame.translation_m, rotation)
    timings["merge"] = time.perf_counter() - clock

    return FrameResult(**common, floor_plane=[float(v) for v in floor.abcd],
                       n_floor_faces=len(region), sensor_height_m=floor.offset,
                       rotation_deg=float(rotation), estimated_rotation_deg=estimated,
                       skipped=None, floor_triangles_map=triangles_map,
                       planes_levelled=planes_levelled)


def map_capture(capture_dir: str | Path, params: PipelineParams = PipelineParams(),
                progress: ProgressCallback | None = None) -> MapResult:
    """Map the floor of a capture folder (thesis chapter 2).

    Parameters
    ----------
    capture_dir : str or Path
        A capture folder (``capture.json`` + PLY frames, Kinect camera frame).
    params : PipelineParams
    progress : callable(frame_index, n_frames), optional
        Called after each frame.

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
    previous_planes, previous_rotation = None, None
    for index, frame in enumerate(frames_in):
        rng = np.random.default_rng([params.seed, index])
        result = map_frame(frame, params, rng, previous_planes, previous_rotation)
        if result.skipped is not None:
            warnings.append(f"frame {index} ({frame.file}) skipped: {result.skipped}")
        else:
            if previous_planes is not None and params.rotation_source == "planes" and \
                    result.estimated_rotation_deg is None:
                warnings.append(f"frame {index} ({frame.file}): no wall matched the previous "
                                "frame's; odometry rotation used")
            previous_planes, previous_rotation = result.planes_levelled, result.rotation_deg
        results.append(result)
        if progress is not None:
            progress(index, len(frames_in))

    used = [r for r in results if r.skipped is None and r.n_floor_faces > 0]
    if not used:
        raise NoFloorFound(f"{capture_dir}: no floor found in any of {len(results)} frames")

    clock = time.perf_counter()
    triangles_xy = np.concatenate([r.floor_triangles_map[:, :, :2] for r in used])
    if params.raster.fill == "points":
        raster = rasterise(triangles_xy.reshape(-1, 2), params.raster.pixel_size_m)
    else:
        raster = rasterise(triangles_xy, params.raster.pixel_size_m)
    contour = trace_outer_contour(raster)
    geometry = floor_geometry(raster)
    contour_s = time.perf_counter() - clock

    per_frame = [r.timings_s for r in results]
    total = {stage: float(sum(t.get(stage, 0.0) for t in per_frame)) for stage in STAGES[:-1]}
    total["contour"] = contour_s
    total["all"] = float(sum(total.values()))
    return MapResult(contour_m=contour, floor_geometry=geometry,
                     floor_area_m2=float(geometry.area), raster=raster, frames=results,
                     timings_s={"per_frame": per_frame, "total": total}, warnings=warnings,
                     params=params)
