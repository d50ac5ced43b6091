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
from mapping.fingerprints import with_fingerprint
from mapping.floor import (
    floor_from_tilt,
    identify_floor,
    levelling_rotation,
    select_seed,
    sensor_tilt_deg,
)
from mapping.map_io import read_map, write_map
from mapping.map_planes import PlaneObservation, merge_planes
from mapping.merge import (
    match_walls,
    rotation_z,
    transform_to_map,
    trim_beyond_walls,
    wall_mask,
)
from mapping.params import PipelineParams
from mapping.pose import (
    along_wall_offset,
    estimate_relative_pose,
    refine_icp,
    wall_segment_ends,
    yaw_deg_of,
)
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
              keep_artifacts: bool = False,
              previous_result: FrameResult | None = None,
              previous_input: FrameInput | None = None) -> FrameResult:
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
    previous_result, previous_input : FrameResult and FrameInput, optional
        The previous used frame's result and input: needed for ``params.pose_source`` other
        than ``"odometry"`` (the pose from the planes matched with it, chained onto its pose)
        and for ``FrameResult.pose``.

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
    raw_vertices = vertices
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

    levelled = vertices @ rotation_cam_to_lev.T
    extra_planes, extra_points = (_extra_planes(raw_vertices, planes, params, rng)
                                  if params.pose_source != "odometry" else ([], []))
    all_planes = planes + extra_planes
    all_points = [levelled[p.inliers] for p in planes] + \
        [points @ rotation_cam_to_lev.T for points in extra_points]
    pose_levelled = np.array([np.append(rotation_cam_to_lev @ p.normal, p.offset)
                              for p in all_planes]).reshape(-1, 4)
    pose_sizes = np.array([len(p.inliers) for p in all_planes], dtype=np.int64)
    icp_points = _icp_points(all_points, all_planes, pose_levelled, floor, params)
    pose_ends = (wall_segment_ends(raw_vertices, np.array([p.abcd for p in all_planes]),
                                   rotation_cam_to_lev, np.asarray(floor.abcd, dtype=float))
                 if params.pose_source != "odometry" else [])
    chained = params.pose_source != "odometry" and previous_result is not None \
        and previous_input is not None
    odometry_step = None
    if previous_input is not None:
        odometry_step = _odometry_step(previous_input, frame)
    translation_a, translation_b = previous_translation_m, frame.translation_m
    if chained:
        # The offset tie-break of the wall matching with the poses being estimated: the
        # previous frame where it was put, this one predicted by the odometry's step.
        translation_a = tuple(previous_result.translation_m)
        translation_b = tuple(np.asarray(translation_a) + rotation_z(
            previous_result.rotation_deg)[:2, :2] @ odometry_step[1][:2])

    # Which vertical planes may be walls (issue 19: a pillar's plane, or one cut across a
    # corridor through a pillar, is not), from the same subsampled inliers stored per frame.
    max_points = params.map_planes.max_points_per_plane
    long_walls = dataclasses.replace(params.walls, min_extent_m=max(
        params.walls.min_extent_m, params.walls.min_anchor_extent_m))
    eligible = wall_mask([_subsample(q, max_points) for q in all_points], pose_levelled,
                         floor.offset, params.walls)
    previous_eligible = None
    if previous_result is not None and previous_result.plane_points_levelled is not None \
            and previous_result.pose_planes_levelled is not None:
        previous_eligible = wall_mask(previous_result.plane_points_levelled,
                                      previous_result.pose_planes_levelled,
                                      previous_result.sensor_height_m, params.walls)
    # A step's matches count only with one wall long enough to anchor them (a desk's front
    # cut by the view joins a wall's match; alone it does not set the rotation).
    anchor = wall_mask([_subsample(q, max_points) for q in all_points], pose_levelled,
                       floor.offset, long_walls)
    previous_anchor = None
    if previous_eligible is not None:
        previous_anchor = wall_mask(previous_result.plane_points_levelled,
                                    previous_result.pose_planes_levelled,
                                    previous_result.sensor_height_m, long_walls)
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
            translation_a=translation_a, translation_b=translation_b,
            rotation_a_deg=previous_rotation_deg or 0.0,
            eligible_a=None if previous_eligible is None
            else previous_eligible[:len(previous_planes_levelled)],
            eligible_b=eligible[:len(planes_levelled)])
        matches = _anchored(matches, previous_anchor, anchor)
    estimated = matches[0].angle_deg if matches else None
    pose_matches = []
    if chained:
        pose_matches = match_walls(
            previous_result.pose_planes_levelled, pose_levelled, prior_deg=prior,
            gate_deg=params.pose.match_gate_deg, max_tilt_deg=params.merge.wall_max_tilt_deg,
            translation_a=translation_a, translation_b=translation_b,
            rotation_a_deg=previous_rotation_deg or 0.0,
            max_offset_residual_m=params.pose.match_offset_gate_m, assignment="global",
            eligible_a=previous_eligible, eligible_b=eligible)
    pose_anchored = [previous_anchor is None
                     or bool(previous_anchor[m.plane_a] and anchor[m.plane_b])
                     for m in pose_matches]
    rotation, rotation_from = frame.rotation_deg, "odometry"
    translation = tuple(float(v) for v in frame.translation_m)
    relative = None
    if chained:
        relative = _pose_from_planes(previous_result, floor.offset, pose_levelled,
                                     pose_matches, odometry_step, params, icp_points,
                                     pose_ends, pose_anchored)
        rotation = previous_result.rotation_deg + yaw_deg_of(relative[0].rotation)
        rotation_from = relative[1]
        translation = tuple(float(v) for v in np.asarray(previous_result.translation_m)
                            + rotation_z(previous_result.rotation_deg)[:2, :2]
                            @ relative[0].translation[:2])
    elif params.rotation_source == "planes" and previous_rotation_deg is not None \
            and estimated is not None:
        rotation, rotation_from = previous_rotation_deg + estimated, "planes"
    elif params.rotation_source == "planes" and previous_rotation_deg is not None \
            and previous_odometry_rotation_deg is not None:
        # No wall matched: the previous estimate plus the odometry's step (issue 19), not the
        # odometry's absolute heading with all its drift.
        rotation = previous_rotation_deg + (frame.rotation_deg - previous_odometry_rotation_deg)
        rotation_from = "odometry_step"
    # False floor beyond known walls (issue 19): floor vertices a noise's width behind a wall
    # that stands on the floor there are moved onto its plane.
    floor_levelled = trim_beyond_walls(levelled, faces[region], pose_levelled, eligible,
                                       all_points, floor.offset, params.walls,
                                       max_tilt_deg=params.merge.wall_max_tilt_deg)
    vertices_map = transform_to_map(floor_levelled, translation, rotation)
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
    pose = None
    if previous_result is not None and previous_input is not None:
        pose = _pose_record(previous_result, previous_input, frame, floor, rotation_cam_to_lev,
                            rotation, translation, rotation_from, relative,
                            pose_matches if chained else matches, params)
    floor_index = next((k for k, p in enumerate(planes) if p is floor), None)
    plane_points = [_subsample(points, params.map_planes.max_points_per_plane)
                    for points in all_points]
    common["translation_m"] = [float(v) for v in translation]
    return FrameResult(**common, floor_plane=[float(v) for v in floor.abcd],
                       n_floor_faces=len(region), sensor_height_m=floor.offset,
                       rotation_deg=float(rotation), estimated_rotation_deg=estimated,
                       skipped=None, levelling=levelling,
                       tilt_deg=sensor_tilt_deg(floor.normal), seed=seed_info,
                       rotation_from=rotation_from,
                       rotation_matches=[m.to_dict(used=(i == 0))
                                         for i, m in enumerate(matches)],
                       artifacts=artifacts, floor_triangles_map=triangles_map,
                       planes_levelled=planes_levelled, plane_sizes=plane_sizes,
                       pose=pose, plane_points_levelled=plane_points, floor_index=floor_index,
                       icp_points_levelled=icp_points, pose_planes=_planes_list(extra_planes),
                       pose_planes_levelled=pose_levelled, pose_plane_sizes=pose_sizes,
                       pose_plane_ends=pose_ends)


def _extra_planes(raw_vertices: np.ndarray, planes: list[Plane], params: PipelineParams,
                  rng: np.random.Generator) -> tuple[list[Plane], list[np.ndarray]]:
    """Smaller planes than the thesis's RANSAC keeps (a side wall, a desk's side), for the pose
    only: RANSAC on an even subsample of the full-resolution frame (whose point density, unlike
    the decimated mesh's, follows the surfaces' image area) without the points on the thesis's
    planes. Returns the planes and each one's points (camera frame)."""
    p = params.pose
    if p.extra_planes == 0:
        return [], []
    sample = _subsample(raw_vertices, p.extra_sample_points)
    free = np.ones(len(sample), dtype=bool)
    for plane in planes:
        free &= np.abs(sample @ plane.normal + plane.offset) > params.ransac.distance_threshold_m
    points = sample[free]
    if len(points) < 3:
        return [], []
    fraction = min(1.0, p.extra_plane_fraction * len(sample) / len(points))
    ransac = dataclasses.replace(params.ransac, min_consensus_fraction=fraction,
                                 max_planes=p.extra_planes)
    found = find_planes(points, ransac, np.random.default_rng(rng.integers(2 ** 63)))
    # A noisy surface leaves slabs beside its plane's consensus band (a desk face 3 m away);
    # found again, they are the same surface a centimetre or two off and would be matched in
    # its stead: a plane parallel to one kept before and as near as the map planes' merging
    # offset is dropped.
    kept: list[Plane] = []
    cos = np.cos(np.radians(params.map_planes.angle_deg))
    for plane in found:
        if not any(abs(plane.normal @ other.normal) >= cos and
                   abs(plane.offset - float(np.sign(plane.normal @ other.normal)) * other.offset)
                   < params.map_planes.offset_m for other in planes + kept):
            kept.append(plane)
    return kept, [points[q.inliers] for q in kept]


def _subsample(points: np.ndarray, most: int) -> np.ndarray:
    """At most ``most`` rows of ``points``, evenly spaced (deterministic)."""
    if len(points) <= most:
        return points
    return points[np.linspace(0, len(points) - 1, most).astype(np.int64)]


def _odometry_step(before: FrameInput, after: FrameInput) -> tuple[float, np.ndarray]:
    """The odometry's heading change and translation from ``before`` to ``after``, in the
    levelled frame of ``before`` (z = 0): ``(dtheta_deg, (3,) metres)``."""
    delta = np.asarray(after.translation_m, dtype=np.float64) - np.asarray(before.translation_m)
    step = rotation_z(-before.rotation_deg)[:2, :2] @ delta
    return after.rotation_deg - before.rotation_deg, np.append(step, 0.0)


def _icp_points(points_per_plane: list[np.ndarray], planes: list[Plane],
                planes_levelled: np.ndarray, floor: Plane, params: PipelineParams) -> np.ndarray:
    """Floor and wall points of a frame with their planes' normals, (n, 6), levelled frame."""
    if params.pose_source != "icp":
        return np.zeros((0, 6))
    wall_sin = np.sin(np.radians(params.merge.wall_max_tilt_deg))
    chunks = []
    for k, plane in enumerate(planes):
        normal = planes_levelled[k, :3]
        if plane is not floor and abs(normal[2]) > wall_sin:
            continue
        points = points_per_plane[k]
        chunks.append(np.column_stack([points, np.broadcast_to(normal, points.shape)]))
    if not chunks:
        return np.zeros((0, 6))
    return _subsample(np.concatenate(chunks), params.pose.icp_max_points)


def _anchored(matches, anchor_a, anchor_b):
    """``matches`` if one of them pairs two long walls (``anchor_a[plane_a]`` and
    ``anchor_b[plane_b]``; without ``anchor_a`` every match does), else ``[]``."""
    if anchor_a is None or any(anchor_a[m.plane_a] and anchor_b[m.plane_b] for m in matches):
        return matches
    return []


def _pose_from_planes(previous: FrameResult, height_m: float, planes_levelled: np.ndarray,
                      matches, odometry_step, params: PipelineParams, icp_points: np.ndarray,
                      ends: list | None = None, anchored: list | None = None):
    """This frame's pose in the previous used frame's levelled frame from the floor and the
    matched walls, the matched walls' physical segment ends for the translation along parallel
    walls, the odometry's step for what they leave open; ``(RelativePose, source,
    components)`` with ``components`` the translation's directions (levelled frame of the
    previous frame) and what fixed each (``"floor"``, ``"walls"``, ``"wall_ends"`` or
    ``"odometry"``); ``anchored`` per match: do both its planes have the extent of a long
    wall (``WallParams.min_anchor_extent_m``; default all)."""
    matches, dropped = list(matches), 0
    anchored = [True] * len(matches) if anchored is None else list(anchored)
    while True:
        if matches and not any(anchored):
            # only short faces left: none anchors the rotation (issue 19)
            dropped += len(matches)
            matches, anchored = [], []
        rows_a = [[0.0, 0.0, 1.0, previous.sensor_height_m]]
        rows_b = [[0.0, 0.0, 1.0, height_m]]
        for match in matches:
            rows_a.append(previous.pose_planes_levelled[match.plane_a])
            rows_b.append(planes_levelled[match.plane_b])
        relative = estimate_relative_pose(np.array(rows_a), np.array(rows_b),
                                          prior_rotation=rotation_z(odometry_step[0]),
                                          prior_translation=odometry_step[1],
                                          min_angle_deg=params.pose.min_angle_deg)
        if not matches:
            break
        # A wall the estimate leaves far off its partner is not the same surface (or not a
        # plane): it would make the rotation worse than the prior it corrects. Drop the
        # worst and estimate again, down to the odometry's step (issue 19).
        a = np.array(rows_a[1:])[:, :3]
        b = np.array(rows_b[1:])[:, :3] @ relative.rotation.T
        cos = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
        misfit = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        worst = int(np.argmax(misfit))
        if misfit[worst] <= params.walls.max_normal_residual_deg:
            break
        matches.pop(worst)
        anchored.pop(worst)
        dropped += 1
    source = "planes" if relative.rotation_axes_from_planes == 3 else "odometry"
    components = [([0.0, 0.0, 1.0], "floor")]
    horizontal = relative.translation_axes_from_planes - 1
    if horizontal >= 2:
        components += [([1.0, 0.0, 0.0], "walls"), ([0.0, 1.0, 0.0], "walls")]
    elif horizontal == 1:
        # parallel walls: their normal is fixed, the direction along them is open
        normals = np.array([previous.pose_planes_levelled[m.plane_a][:2] for m in matches])
        signs = np.where(normals @ normals[0] < 0, -1.0, 1.0)
        normal = (normals * signs[:, None]).sum(axis=0)
        normal /= np.linalg.norm(normal)
        free = np.array([-normal[1], normal[0], 0.0])
        offset, _ = along_wall_offset(
            previous.pose_plane_ends, ends or [],
            [(m.plane_a, m.plane_b) for m in matches], relative.rotation,
            relative.translation, free, gate_m=params.pose.match_offset_gate_m)
        components.append(([float(normal[0]), float(normal[1]), 0.0], "walls"))
        if offset is None:
            components.append(([float(v) for v in free], "odometry"))
        else:
            relative = dataclasses.replace(relative,
                                           translation=relative.translation + offset * free)
            components.append(([float(v) for v in free], "wall_ends"))
    else:
        components += [([1.0, 0.0, 0.0], "odometry"), ([0.0, 1.0, 0.0], "odometry")]
    if params.pose_source == "icp" and len(previous.icp_points_levelled) and len(icp_points):
        p = params.pose
        rotation, translation = refine_icp(
            icp_points[:, :3], previous.icp_points_levelled[:, :3],
            previous.icp_points_levelled[:, 3:], relative.rotation, relative.translation,
            iterations=p.icp_iterations, max_distance_m=p.icp_max_distance_m,
            trim_fraction=p.icp_trim_fraction, free=(False, False, True, True, True, True))
        relative = dataclasses.replace(relative, rotation=rotation, translation=translation)
        source = "icp"
    return relative, source, components, dropped


def _pose_record(previous: FrameResult, previous_input: FrameInput, frame: FrameInput,
                 floor: Plane, rotation_cam_to_lev: np.ndarray, rotation_deg: float,
                 translation_m, rotation_from: str, relative, matches,
                 params: PipelineParams) -> dict:
    """``FrameResult.pose`` (see :class:`mapping.results.FrameResult`)."""
    previous_levelling = levelling_rotation(np.asarray(previous.floor_plane[:3]))
    yaw = rotation_deg - previous.rotation_deg
    step_xy = rotation_z(-previous.rotation_deg)[:2, :2] @ (
        np.asarray(translation_m) - np.asarray(previous.translation_m))
    t_levelled = np.append(step_xy, floor.offset - previous.sensor_height_m)
    rotation_cam = previous_levelling.T @ rotation_z(yaw) @ rotation_cam_to_lev
    translation_cam = previous_levelling.T @ t_levelled
    if relative is None:
        translation_from = "odometry"
    else:
        horizontal = relative[0].translation_axes_from_planes - 1
        ends = any(source == "wall_ends" for _, source in relative[2])
        translation_from = ("icp" if relative[1] == "icp" else
                            "planes" if horizontal >= 2 else
                            "planes+ends" if horizontal == 1 and ends else
                            "planes+odometry" if horizontal == 1 else "odometry")
    record = {"source": params.pose_source, "rotation_from": rotation_from,
              "translation_from": translation_from, "previous_file": previous.file,
              "n_walls": len(matches),
              "odometry": {"translation_m": [float(v) for v in frame.translation_m],
                           "rotation_deg": float(frame.rotation_deg)},
              "relative_camera": {"rotation": rotation_cam.tolist(),
                                  "translation_m": [float(v) for v in translation_cam]}}
    if relative is not None:
        # what the planes fixed of this step (issue 19): the rotation needs the floor and a
        # wall, each horizontal axis a wall across it; walls whose normals the estimate
        # could not bring within WallParams.max_normal_residual_deg were dropped
        record["planes_constrain"] = {
            "rotation": relative[0].rotation_axes_from_planes == 3,
            "translation_axes": int(max(0, relative[0].translation_axes_from_planes - 1)),
            "walls_dropped": int(relative[3]) if len(relative) > 3 else 0}
        record["relative_levelled"] = relative[0].to_dict()
        record["translation_components"] = [{"direction": direction, "from": source}
                                            for direction, source in relative[2]]
    return record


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
    return xy, rasterise(xy, params.raster.pixel_size_m)


def trace_map_contours(raster, params: PipelineParams):
    """The outer contour and holes of a map's raster with the contour settings of ``params``
    (thesis 2.6); shared by the faithful pipeline and the fast mode."""
    c = params.contour
    return trace_contours(raster, connectivity=c.connectivity, first_step=c.first_step,
                          direction=c.direction, pixel_to_world=c.pixel_to_world,
                          min_hole_pixels=c.min_hole_pixels,
                          min_piece_area_m2=c.min_piece_area_m2)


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
    if not raster.mask.any():  # the floor before covers no pixel: nothing is common yet
        return np.ones(len(triangles_map), dtype=bool)
    contours = trace_map_contours(raster, params)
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
    if params.mode == "fast":
        from mapping.fast import map_capture_fast

        return map_capture_fast(capture_dir, params, progress)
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
            keep_artifacts=keep_artifacts, previous_result=previous,
            previous_input=previous_input)
        if result.skipped is not None:
            warnings.append(f"frame {index} ({frame.file}) skipped: {result.skipped}")
        else:
            if previous is not None and params.rotation_source == "planes" and \
                    result.estimated_rotation_deg is None:
                # The thesis's fallback, not a fault: consecutive frames may share no wall.
                notes.append(f"frame {index} ({frame.file}): no wall matched the previous "
                             "frame's; the previous rotation plus the odometry's step used")
            if result.pose is not None and result.pose.get("planes_constrain") is not None \
                    and not result.pose["planes_constrain"]["rotation"]:
                notes.append(f"frame {index} ({frame.file}): the planes do not constrain the "
                             f"pose step ({result.pose['n_walls']} walls matched); the "
                             "odometry's step used")
            if result.levelling == "manifest_tilt":
                warnings.append(f"frame {index} ({frame.file}): no floor plane; levelled from "
                                "the manifest's tilt_deg")
            result = _remove_common(result, kept, params)
            kept.append(result.floor_triangles_map)
            previous, previous_input = result, frame
        result = with_fingerprint(result)  # what each stage produced (for regress)
        results.append(result)
        if progress is not None:
            progress(index, len(frames_in))

    used = [r for r in results if r.skipped is None and r.n_floor_faces > 0]
    if not used or not any(len(t) for t in kept):
        raise NoFloorFound(f"{capture_dir}: no floor found in any of {len(results)} frames")

    clock = time.perf_counter()
    xy, raster = _raster_of(np.concatenate(kept), params)
    contours = trace_map_contours(raster, params)
    geometry = floor_geometry(raster)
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
                     contour_subpixel_m=subpixel, notes=notes, map_planes=map_planes)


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
