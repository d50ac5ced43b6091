"""The thesis's floor-mapping pipeline over a capture folder (thesis chapter 2).

Per frame: read the PLY -> decimate (2.2) -> RANSAC planes (2.3) -> identify the floor (2.3.2;
with no floor plane, the manifest's ``tilt_deg`` / ``height_m`` when given) -> seed point and
triangle (2.4.1) -> region growing (2.4) -> level -> rotation from matched walls (2.5) -> merge
into the map frame (2.5) -> removal of the floor already inside the contour of the frames before
(2.8, the contour recomputed after each frame; run once every frame is placed, in frame
order, so a frame the pose extension's solve of the chain's headings moves later,
:mod:`mapping.heading_chain`, is removed where it finally lies). Then all floor triangles kept
together: rasterise, trace the contour and its holes (2.6), build the floor polygon, and the
sub-pixel contour.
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
from mapping.capture_io import FrameInput, capture_frames, read_manifest
from mapping.contour import (
    contour_polygon,
    floor_geometry,
    rasterise,
    subpixel_contour,
    trace_contours,
)
from mapping.decimate import decimate
from mapping.fingerprints import with_fingerprint
from mapping.floor import (
    floor_from_tilt,
    identify_floor,
    levelling_rotation,
    select_seed,
    sensor_tilt_deg,
)
from mapping.heading_chain import HeadingChain
from mapping.map_io import read_map, write_map
from mapping.map_planes import PlaneObservation, merge_planes
from mapping.merge import WallMatch, rotation_z, transform_to_map
from mapping.params import PipelineParams
from mapping.pose_step import (
    FrameSurfaces,
    extend_pose,
    frame_surfaces,
    pose_record,
    previous_frame,
    step_prior,
    subsample,
    thesis_wall_pairs,
    trim_floor,
)
from mapping.raised_floor import RaisedEvidence
from mapping.ransac import Plane, find_planes
from mapping.region_growing import grow_region, refine_to_full_resolution
from mapping.results import (
    MAP_FRAME,
    STAGES,
    FrameArtifacts,
    FrameResult,
    MapResult,
    PreviousFrame,
)
from mapping.wall_clip import clip_map

__all__ = [
    "MAP_FRAME",
    "STAGES",
    "FrameArtifacts",
    "FrameResult",
    "MapResult",
    "PreviousFrame",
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
              previous: PreviousFrame | None = None, *,
              keep_artifacts: bool = False) -> FrameResult:
    """Find one frame's floor and bring it into the map frame (thesis 2.2 - 2.5).

    Parameters
    ----------
    frame : FrameInput
    params : PipelineParams
    rng : Generator
        RANSAC's sampling.
    previous : PreviousFrame, optional
        The previous used frame (:func:`mapping.pose_step.previous_frame`): the walls are
        matched with its planes, the rotation and pose chained onto its; None for the first.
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
    # a hand-held frame's recorded roll turned out first: the levelling below (2.5) keeps the
    # heading only for an unrolled sensor (FrameInput.unroll; no roll: the same array)
    vertices, faces = frame.unroll(mesh.vertices), mesh.faces
    raw_vertices = vertices
    n_vertices, n_faces = len(vertices), len(faces)
    timings["read"], clock = time.perf_counter() - clock, time.perf_counter()

    # 2.2 Decimation to about target_faces triangles.
    if params.decimation.enabled:
        vertices, faces = decimate(vertices, faces, params.decimation.target_faces)
    timings["decimate"], clock = time.perf_counter() - clock, time.perf_counter()

    # 2.3 RANSAC planes, largest first.
    planes = find_planes(vertices, params.ransac, rng)
    timings["ransac"], clock = time.perf_counter() - clock, time.perf_counter()

    common = dict(file=frame.file, n_vertices=n_vertices, n_faces=n_faces,
                  n_faces_decimated=len(faces), planes=_planes_list(planes),
                  translation_m=[float(v) for v in frame.translation_m], timings_s=timings)
    # 2.3.2 The floor plane; 2.4.1 the seed point and triangle; 2.4 region growing.
    try:
        floor, levelling = _find_floor(planes, vertices, frame, params)
        seed = select_seed(vertices, faces, floor, params.region_growing)
    except NoFloorFound as exc:
        timings["region_growing"] = time.perf_counter() - clock
        return FrameResult(**common, floor_plane=None, n_floor_faces=0, sensor_height_m=None,
                           rotation_deg=None, estimated_rotation_deg=None, skipped=str(exc))
    region = grow_region(vertices, faces, seed.face, params.region_growing, floor)
    # Beyond the thesis (issue 19): the full-resolution floor faces the decimated floor stops
    # short of at walls and obstacles, added as a mesh of their own (merged_* below).
    added_faces = np.zeros((0, 3), dtype=np.int64)
    if params.region_growing.refine_full_resolution and params.decimation.enabled:
        added_faces = mesh.faces[refine_to_full_resolution(
            raw_vertices, mesh.faces, vertices, faces, region, floor, params.region_growing)]
    timings["region_growing"], clock = time.perf_counter() - clock, time.perf_counter()

    # 2.5 Levelling: the floor normal turned onto +z, the sensor's heading kept.
    rotation_cam_to_lev = levelling_rotation(floor.normal)
    planes_levelled = np.array([np.append(rotation_cam_to_lev @ p.normal, p.offset)
                                for p in planes]).reshape(-1, 4)
    plane_sizes = np.array([len(p.inliers) for p in planes], dtype=np.int64)
    levelled = vertices @ rotation_cam_to_lev.T
    # Beyond the thesis (mapping.pose_step): the pose-only planes, which planes may be walls.
    surfaces = frame_surfaces(raw_vertices, levelled, planes, floor, rotation_cam_to_lev,
                              params, rng)

    # 2.5 Rotation: the angle between the normals of a wall this frame and the previous one
    # both see (Tables 4 and 7), matched by the nearest normal given the odometry's heading
    # change; with rotation_source="planes" it is added to the previous frame's rotation,
    # else (and with no wall matched) the odometry's heading stands.
    matches = _wall_matches(previous, frame, planes_levelled, plane_sizes, surfaces, params)
    estimated = matches[0].angle_deg if matches else None
    rotation, rotation_from = frame.rotation_deg, "odometry"
    translation = tuple(float(v) for v in frame.translation_m)
    if params.rotation_source == "planes" and previous is not None and estimated is not None:
        rotation, rotation_from = previous.rotation_deg + estimated, "planes"
    # Beyond the thesis: the heading chained when no wall matched (issue 19), or the whole
    # step from the planes / ICP (pose_source planes, icp).
    step = extend_pose(previous, frame, floor, surfaces, estimated, params, matches)
    if step is not None:
        rotation, rotation_from, translation = (step.rotation_deg, step.rotation_from,
                                                step.translation_m)

    # 2.5 Merge: the floor's levelled points into the map frame, R(theta) p + [tx, ty, 0]
    # (after trimming the false floor behind known walls, issue 19).
    merged_vertices, merged_faces, merged_region = vertices, faces, region
    if len(added_faces):
        used, corners = np.unique(added_faces, return_inverse=True)
        merged_vertices = np.concatenate([vertices, raw_vertices[used]])
        merged_faces = np.concatenate([faces, len(vertices) + corners.reshape(-1, 3)])
        merged_region = np.concatenate([region, len(faces) + np.arange(len(added_faces))])
        levelled = merged_vertices @ rotation_cam_to_lev.T
    floor_levelled = trim_floor(levelled, merged_faces[merged_region], surfaces, floor, params)
    vertices_map = transform_to_map(floor_levelled, translation, rotation)
    triangles_map = vertices_map[merged_faces[merged_region]]
    timings["merge"] = time.perf_counter() - clock

    artifacts = None
    if keep_artifacts:
        labels = np.full(len(merged_vertices), -1, dtype=np.int64)
        for k, plane in enumerate(planes):
            labels[plane.inliers] = k
        artifacts = FrameArtifacts(vertices=vertices_map, faces=merged_faces,
                                   plane_labels=labels, floor_faces=merged_region)
    seed_info = {"vertex": seed.vertex, "face": seed.face, "case": seed.case,
                 "point_m": [float(v) for v in vertices[seed.vertex]], "in_box": seed.in_box}
    pose = None
    if previous is not None:
        pose = pose_record(previous, frame, floor, rotation_cam_to_lev, rotation, translation,
                           rotation_from, step, matches, params)
    floor_index = next((k for k, p in enumerate(planes) if p is floor), None)
    plane_points = [subsample(points, params.map_planes.max_points_per_plane)
                    for points in surfaces.points]
    common["translation_m"] = [float(v) for v in translation]
    return FrameResult(**common, floor_plane=[float(v) for v in floor.abcd],
                       n_floor_faces=len(triangles_map), sensor_height_m=floor.offset,
                       rotation_deg=float(rotation), estimated_rotation_deg=estimated,
                       skipped=None, levelling=levelling,
                       tilt_deg=sensor_tilt_deg(floor.normal), seed=seed_info,
                       rotation_from=rotation_from,
                       rotation_matches=[m.to_dict(used=(i == 0))
                                         for i, m in enumerate(matches)],
                       artifacts=artifacts, floor_triangles_map=triangles_map,
                       planes_levelled=planes_levelled, plane_sizes=plane_sizes,
                       pose=pose, plane_points_levelled=plane_points, floor_index=floor_index,
                       icp_points_levelled=surfaces.icp_points,
                       pose_planes=_planes_list(surfaces.extra_planes),
                       pose_planes_levelled=surfaces.planes_levelled,
                       pose_plane_sizes=surfaces.sizes, pose_plane_ends=surfaces.ends,
                       mesh_map=((vertices_map, np.asarray(merged_faces, dtype=np.int64))
                                 if params.raised_floor.enabled else None))


def _wall_matches(previous: PreviousFrame | None, frame: FrameInput, planes_levelled: np.ndarray,
                  plane_sizes: np.ndarray, surfaces: FrameSurfaces, params: PipelineParams
                  ) -> list[WallMatch]:
    """The thesis's wall pairs with the previous used frame (2.5, Tables 4 and 7), largest
    first: nearest normal given the odometry's heading change, parallel walls told apart by
    offset; only planes that may be walls, and only if one pair is of two long walls
    (``WallParams``, issue 19; :func:`mapping.pose_step.thesis_wall_pairs`)."""
    if previous is None:
        return []
    return thesis_wall_pairs(step_prior(previous, frame, params), planes_levelled, plane_sizes,
                             surfaces, params)


def raster_geometry(triangles_map: np.ndarray, params: PipelineParams) -> np.ndarray:
    """What the binary image is drawn from (thesis 2.6): the floor triangles' map-frame x, y,
    ``(m, 3, 2)``, or their vertices ``(3m, 2)`` with ``raster.fill="points"``."""
    xy = triangles_map[:, :, :2]
    if params.raster.fill == "points":
        xy = xy.reshape(-1, 2)
    return xy


def merged_floor_triangles(result: MapResult) -> np.ndarray:
    """The merged floor of a map: every used frame's floor triangles in the map frame after
    the removal of common points (2.8), ``(k, 3, 3)`` float, metres; what its raster shows."""
    return np.concatenate([frame.floor_triangles_map for frame in result.frames
                           if frame.skipped is None and len(frame.floor_triangles_map)])


def _raster_of(triangles_map: np.ndarray, params: PipelineParams):
    xy = raster_geometry(triangles_map, params)
    return xy, rasterise(xy, params.raster.pixel_size_m,
                         min_coverage=params.raster.min_coverage)


def trace_map_contours(raster, params: PipelineParams):
    """The outer contour and holes of a map's raster with the contour settings of ``params``
    (thesis 2.6); shared by the faithful pipeline and the fast mode."""
    c = params.contour
    return trace_contours(raster, connectivity=c.connectivity, first_step=c.first_step,
                          direction=c.direction, pixel_to_world=c.pixel_to_world,
                          min_hole_pixels=c.min_hole_pixels,
                          min_piece_area_m2=c.min_piece_area_m2)


def remove_common_points(triangles_map: np.ndarray, previous_triangles_map: np.ndarray,
                         params: PipelineParams, *, previous_cover=None) -> np.ndarray:
    """Which floor triangles of a new frame are not already in the map (thesis 2.8).

    Step 1: the contour of the frames before (rasterised and traced as in 2.6, with its holes
    as polygon interiors unless ``params.common_points.polygon == "outer_contour"``). Step 2:
    MATLAB's ``inpolygon`` (points on the boundary count as inside) on the new triangles'
    vertices (or centroids); a triangle is dropped when all its vertices (its centroid) are
    inside. With ``params.common_points.test == "floor"`` (issue 19, not the thesis's) there
    is no raster or contour: a triangle is dropped when the union of the floor triangles kept
    before covers it (:mod:`mapping.common_points`), so the kept floor's union is that of all.

    Parameters
    ----------
    triangles_map : (k, 3, 3) float, metres, map frame
    previous_triangles_map : (q, 3, 3) float, metres, map frame
        The floor kept from all the frames before.
    params : PipelineParams
    previous_cover : shapely.Geometry, optional
        ``test == "floor"`` only: the union of ``previous_triangles_map`` when already known
        (the pipeline's per-frame fold, :func:`mapping.common_points.kept_floor_cover`).

    Returns
    -------
    (k,) bool
        True for the triangles to keep.
    """
    if params.common_points.test == "floor":
        from mapping.common_points import covered_by, kept_floor_cover

        if previous_cover is None:
            previous_cover = kept_floor_cover([np.asarray(previous_triangles_map)])
        return ~covered_by(previous_cover, triangles_map)
    if len(previous_triangles_map) == 0 or len(triangles_map) == 0:
        return np.ones(len(triangles_map), dtype=bool)
    _, raster = _raster_of(previous_triangles_map, params)
    if not raster.mask.any():  # the floor before covers no pixel: nothing is common yet
        return np.ones(len(triangles_map), dtype=bool)
    contours = trace_map_contours(raster, params)
    holes = contours.holes_m if params.common_points.polygon == "contour_with_holes" else []
    polygon = contour_polygon(contours.outer_m, holes)
    xy = triangles_map[:, :, :2]
    if params.common_points.test == "centroid":
        inside = shapely.intersects_xy(polygon, *xy.mean(axis=1).T)
    elif params.common_points.test == "triangle":
        # the whole triangle must lie in the floor before: one over a hole smaller than itself
        # (its corners outside the hole) is kept and fills it
        shapely.prepare(polygon)
        inside = shapely.covers(polygon, shapely.polygons(np.concatenate([xy, xy[:, :1]], axis=1)))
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
    if params.mode == "fast":
        from mapping.fast import map_capture_fast

        return map_capture_fast(capture_dir, params, progress)
    manifest = read_manifest(capture_dir)
    frames_in = capture_frames(capture_dir, manifest)
    results: list[FrameResult | None] = []
    warnings: list[str] = []
    notes: list[str] = []
    previous: PreviousFrame | None = None
    used_at: list[int] = []              # per used frame, its place in results
    unremoved: list[tuple[int, FrameResult]] = []  # per used frame, before 2.8
    chain = (HeadingChain(params, manifest.get("odometry_noise"))
             if _solves_chain(params) else None)
    for index, frame in enumerate(frames_in):
        rng = np.random.default_rng([params.seed, index])
        result = map_frame(frame, params, rng, previous, keep_artifacts=keep_artifacts)
        if result.skipped is not None:
            warnings.append(f"frame {index} ({frame.file}) skipped: {result.skipped}")
            results.append(with_fingerprint(result))
        else:
            notes.extend(_frame_notes(index, frame, result, previous, params))
            if result.levelling == "manifest_tilt":
                warnings.append(f"frame {index} ({frame.file}): no floor plane; levelled from "
                                "the manifest's tilt_deg")
            if chain is not None:
                previous, result = chain.add(index, frame, result, previous, unremoved, notes)
            unremoved.append((index, result))
            used_at.append(len(results))
            results.append(None)          # common points removed below, in frame order
            previous = previous_frame(result, frame, params, previous)
        if progress is not None:
            progress(index, len(frames_in))

    # 2.8 Removal of common points, each frame against the floor kept from the frames before
    # it, where the frames finally lie (the chain's solve may move earlier frames).
    kept: list[np.ndarray] = []
    for place, (_, before_removal) in zip(used_at, unremoved):
        result = _removed(before_removal, kept, params, keep_artifacts)
        kept.append(result.floor_triangles_map)
        results[place] = with_fingerprint(result)  # what each stage produced (for regress)

    raised = RaisedEvidence(params)      # issue 19: the frames before common removal drops any
    for index, result in unremoved if params.raised_floor.enabled else []:
        raised.add(index, result)
    del unremoved
    used = [r for r in results if r.skipped is None and r.n_floor_faces > 0]
    if not used or not any(len(t) for t in kept):
        raise NoFloorFound(f"{capture_dir}: no floor found in any of {len(results)} frames")

    clock = time.perf_counter()
    xy, raster = _raster_of(np.concatenate(kept), params)
    contours = trace_map_contours(raster, params)
    geometry = floor_geometry(raster)
    # Beyond the thesis (issue 19): the floor polygon and contours cut behind known walls.
    geometry, contours, wall_clip = clip_map(geometry, contours, results, params)
    # Beyond the thesis (issue 19): the floor a nearer frame saw raised (a sill seen from afar).
    geometry, contours, raised_floor = raised.clip(geometry, contours)
    subpixel = (subpixel_contour(xy, raster, params.contour.subpixel_supersample)
                if params.contour.subpixel else None)
    map_planes = merge_planes(_plane_observations(results, params),
                              angle_deg=params.map_planes.angle_deg,
                              offset_m=params.map_planes.offset_m)
    contour_s = time.perf_counter() - clock

    per_frame = [r.timings_s for r in results]
    total = {stage: float(sum(t.get(stage, 0.0) for t in per_frame)) for stage in STAGES[:-1]}
    total["contour"] = contour_s
    total["all"] = float(sum(total.values()))
    return MapResult(contour_m=contours.outer_m, floor_geometry=geometry,
                     floor_area_m2=float(geometry.area), raster=raster, frames=results,
                     timings_s={"per_frame": per_frame, "total": total}, warnings=warnings,
                     params=params, contour_holes_m=contours.holes_m,
                     contour_subpixel_m=subpixel, notes=notes, map_planes=map_planes,
                     wall_clip=wall_clip, raised_floor=raised_floor)


def _removed(result: FrameResult, kept: list[np.ndarray], params: PipelineParams,
             keep_artifacts: bool) -> FrameResult:
    """A used frame's result as the map keeps it: common points removed (2.8) against the
    floor ``kept`` before it, without its decimated mesh (and artifacts, unless kept)."""
    result = _remove_common(dataclasses.replace(result, mesh_map=None), kept, params)
    if not keep_artifacts and result.artifacts is not None:
        result = dataclasses.replace(result, artifacts=None)
    return result


def _solves_chain(params: PipelineParams) -> bool:
    """Are the headings solved over the chain (:mod:`mapping.heading_chain`)? With
    ``PoseParams.map_walls`` and ``share_closure``, for a pose from planes, or for
    ``rotation_source="planes"`` with ``rotation_map_walls``."""
    p = params.pose
    return p.map_walls and p.share_closure and (
        params.pose_source != "odometry" or
        (params.rotation_source == "planes" and p.rotation_map_walls))


def _frame_notes(index: int, frame: FrameInput, result: FrameResult,
                 previous: PreviousFrame | None, params: PipelineParams) -> list[str]:
    """What map.json's notes say of a used frame's rotation and pose step."""
    notes = []
    if result.rotation_from == "pose_planes":
        notes.append(f"frame {index} ({frame.file}): no wall of the thesis's planes "
                     "matched the previous frame's; the heading from the walls among "
                     "the pose-only planes")
    elif result.rotation_from == "map_walls":
        anchor = result.pose["anchor"]
        notes.append(f"frame {index} ({frame.file}): no wall matched the previous "
                     f"frame's; the heading from a wall of {anchor['file']}, "
                     f"{anchor['frames_back']} used frames back")
    elif previous is not None and params.rotation_source == "planes" and \
            result.estimated_rotation_deg is None:
        # The thesis's fallback, not a fault: consecutive frames may share no wall.
        notes.append(f"frame {index} ({frame.file}): no wall matched the previous "
                     "frame's; the previous rotation plus the odometry's step used")
    if result.pose is not None and result.pose.get("planes_constrain") is not None \
            and not result.pose["planes_constrain"]["rotation"]:
        notes.append(f"frame {index} ({frame.file}): the planes do not constrain the "
                     f"pose step ({result.pose['n_walls']} walls matched); the "
                     "odometry's step used")
    if result.pose is not None and \
            (result.pose.get("planes_constrain") or {}).get("walls_disagreeing"):
        notes.append(f"frame {index} ({frame.file}): "
                     f"{result.pose['planes_constrain']['walls_disagreeing']} matched "
                     "walls left out of the pose step, their heading change more than "
                     f"{params.pose.heading_tolerance_deg:g} deg from the best-supported "
                     "wall's")
    return notes


def _plane_observations(results: list[FrameResult], params: PipelineParams
                        ) -> list[PlaneObservation]:
    """Every used frame's planes in the common map frame, the vertical measured from the first
    used frame's sensor (so the floors of all frames coincide at ``z = -h_0``)."""
    used = [(k, r) for k, r in enumerate(results) if r.skipped is None]
    if not used:
        return []
    reference_height = used[0][1].sensor_height_m
    wall_sin = np.sin(np.radians(params.merge.wall_max_tilt_deg))
    observations = []
    for k, result in used:
        turn = rotation_z(result.rotation_deg)
        shift = np.array([*result.translation_m, result.sensor_height_m - reference_height])
        planes = (result.pose_planes_levelled if len(result.pose_planes_levelled)
                  else result.planes_levelled)
        sizes = result.pose_plane_sizes if len(result.pose_planes_levelled) \
            else result.plane_sizes
        for j, (plane, points) in enumerate(zip(planes, result.plane_points_levelled)):
            normal = turn @ plane[:3]
            kind = ("floor" if j == result.floor_index else
                    "wall" if abs(normal[2]) <= wall_sin else "other")
            observations.append(PlaneObservation(
                frame=k, plane=j, kind=kind,
                abcd=np.append(normal, plane[3] - normal @ shift),
                points=points @ turn.T + shift, n_points=int(sizes[j])))
    return observations


def _remove_common(result: FrameResult, kept: list[np.ndarray], params: PipelineParams
                   ) -> FrameResult:
    if not params.common_points.enabled:
        return result
    if params.common_points.test == "floor" and params.raster.fill == "points":
        # the union's guarantee is for triangles: a points raster holds the vertices, and a
        # covered triangle's vertices would leave it (exp2: 0.87 -> 18 cm), so the thesis's test
        params = dataclasses.replace(params, common_points=dataclasses.replace(
            params.common_points, test="all_vertices"))
    clock = time.perf_counter()
    triangles = result.floor_triangles_map
    if kept and params.common_points.test == "floor":   # issue 19: the kept floor's union
        from mapping.common_points import kept_floor_cover

        keep = remove_common_points(triangles, np.empty((0, 3, 3)), params,
                                    previous_cover=kept_floor_cover(kept))
    else:
        keep = (remove_common_points(triangles, np.concatenate(kept), params) if kept
                else np.ones(len(triangles), dtype=bool))
    result.timings_s["common_points"] = time.perf_counter() - clock
    artifacts = result.artifacts
    if artifacts is not None:
        artifacts = dataclasses.replace(artifacts, kept_after_common_removal=keep)
    return dataclasses.replace(result, floor_triangles_map=triangles[keep],
                               n_floor_faces_kept=int(keep.sum()), artifacts=artifacts)
