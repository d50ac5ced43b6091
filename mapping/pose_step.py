"""The pose extension of the per-frame step: what floorbench adds to the thesis's 2.5.

The thesis merges a frame with the odometry's translation and either the odometry's heading or
the previous heading plus the angle between the normals of one wall both frames see
(:func:`mapping.pipeline.map_frame`). Beyond that, and kept here:

* :func:`frame_surfaces`: a frame's planes as the rotation and the pose use them: the thesis's
  planes plus smaller pose-only planes (``PoseParams.extra_planes``), which of them may be walls
  and which are long enough to anchor a step (``WallParams``, issue 19: a pillar's plane is no
  wall), the floor and wall points for ICP, and the walls' segment ends;
* :func:`match_offsets`: the translations the wall matching separates parallel walls with;
* :func:`step_prior`: where the odometry puts a frame relative to the previous frame, or to an
  earlier one whose walls the map holds (``PoseParams.map_walls``, issue 19);
* :func:`thesis_wall_pairs`: the thesis's wall pairs (2.5) of a frame with such a reference;
* :func:`extend_pose`: the heading chained when no wall matched (issue 19), or the whole step
  from the planes matched with the previous frame (:mod:`mapping.pose`, the thesis's future
  work, ch. 4), optionally refined by ICP;
* :func:`trim_floor`: false floor beyond known walls trimmed (issue 19);
* :func:`pose_record`: ``FrameResult.pose``;
* :func:`wall_links` and :func:`moved_in_map`: the earlier frames that share a wall with a frame
  and the heading change each wall gives (links across the chain, ``PoseParams.map_walls``),
  and a frame turned (and moved) where the chain's least-squares headings put it
  (:mod:`mapping.heading_chain`, ``PoseParams.share_closure``, issue 19).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from mapping.capture_io import FrameInput, unroll_rotation
from mapping.floor import levelling_rotation
from mapping.merge import WallMatch, match_walls, rotation_z, trim_beyond_walls, wall_mask
from mapping.params import PipelineParams
from mapping.pose import (
    RelativePose,
    SegmentEnd,
    along_wall_offset,
    estimate_relative_pose,
    refine_icp,
    wall_segment_ends,
    yaw_deg_of,
)
from mapping.ransac import Plane, find_planes
from mapping.results import FrameResult, PreviousFrame

__all__ = [
    "FrameSurfaces",
    "PoseStep",
    "StepPrior",
    "extend_pose",
    "frame_surfaces",
    "heading_consensus",
    "match_offsets",
    "moved_in_map",
    "odometry_step",
    "pose_record",
    "previous_frame",
    "step_prior",
    "subsample",
    "thesis_wall_pairs",
    "trim_floor",
    "wall_links",
]


def subsample(points: np.ndarray, most: int) -> np.ndarray:
    """At most ``most`` rows of ``points``, evenly spaced (deterministic)."""
    if len(points) <= most:
        return points
    return points[np.linspace(0, len(points) - 1, most).astype(np.int64)]


def _long_walls(params: PipelineParams):
    """``WallParams`` for the walls that anchor a step (``min_anchor_extent_m``)."""
    return dataclasses.replace(params.walls, min_extent_m=max(
        params.walls.min_extent_m, params.walls.min_anchor_extent_m))


def anchor_mask(points_per_plane, planes_levelled: np.ndarray, sensor_height_m: float,
                params: PipelineParams) -> np.ndarray:
    """Which planes are long enough to anchor a step: ``WallParams.min_anchor_extent_m`` of
    wall in pieces each at least ``min_extent_m`` long (:func:`mapping.merge.wall_mask`), so
    a wall with a door in it anchors (issue 19: the narrow door's wall is two 0.40 m pieces
    in one plane) and a pillar or a desk's front alone does not."""
    return wall_mask(points_per_plane, planes_levelled, sensor_height_m, _long_walls(params),
                     min_piece_m=params.walls.min_extent_m)


@dataclass(frozen=True, eq=False)
class FrameSurfaces:
    """One frame's planes as the rotation and the pose use them (levelled frame).

    Attributes
    ----------
    extra_planes : list of Plane
        Pose-only planes (camera frame), after the thesis's; empty with
        ``pose_source="odometry"``.
    planes_levelled : (p, 4) float
        The thesis's planes then ``extra_planes``, levelled (the pose's plane indices).
    sizes : (p,) int
        Their consensus sizes.
    points : list of (n_k, 3) float, metres
        Each plane's inliers, levelled.
    walls : (p,) bool
        :func:`mapping.merge.wall_mask`: may the plane be a wall (extent and support).
    anchors : (p,) bool
        The same with ``WallParams.min_anchor_extent_m``: long enough to anchor a step.
    icp_points : (n, 6) float
        Floor and wall points with their planes' normals (empty unless ``pose_source="icp"``).
    ends : list of SegmentEnd
        The walls' segment ends (empty with ``pose_source="odometry"``).
    """

    extra_planes: list[Plane]
    planes_levelled: np.ndarray
    sizes: np.ndarray
    points: list[np.ndarray]
    walls: np.ndarray
    anchors: np.ndarray
    icp_points: np.ndarray
    ends: list[SegmentEnd]


def frame_surfaces(raw_vertices: np.ndarray, levelled: np.ndarray, planes: list[Plane],
                   floor: Plane, rotation_cam_to_lev: np.ndarray, params: PipelineParams,
                   rng: np.random.Generator) -> FrameSurfaces:
    """A frame's :class:`FrameSurfaces`.

    Parameters
    ----------
    raw_vertices : (n, 3) float, metres
        The full-resolution frame, camera frame (pose-only planes, segment ends).
    levelled : (m, 3) float, metres
        The decimated frame's vertices, levelled (the thesis planes' inliers index it).
    planes : list of Plane
        The thesis's RANSAC planes (2.3), camera frame.
    floor : Plane
    rotation_cam_to_lev : (3, 3) float
    params : PipelineParams
    rng : Generator
        For the pose-only planes' RANSAC (drawn after the thesis's).
    """
    posing = params.pose_source != "odometry"
    extra_planes, extra_points = (_extra_planes(raw_vertices, planes, params, rng)
                                  if posing or _heading_from_pose_planes(params)
                                  else ([], []))
    all_planes = planes + extra_planes
    points = [levelled[p.inliers] for p in planes] + \
        [q @ rotation_cam_to_lev.T for q in extra_points]
    planes_levelled = np.array([np.append(rotation_cam_to_lev @ p.normal, p.offset)
                                for p in all_planes]).reshape(-1, 4)
    sizes = np.array([len(p.inliers) for p in all_planes], dtype=np.int64)
    icp_points = _icp_points(points, all_planes, planes_levelled, floor, params)
    ends = (wall_segment_ends(raw_vertices, np.array([p.abcd for p in all_planes]),
                              rotation_cam_to_lev, np.asarray(floor.abcd, dtype=float))
            if posing else [])
    # Which vertical planes may be walls (issue 19: a pillar's plane, or one cut across a
    # corridor through a pillar, is not), from the same subsampled inliers stored per frame;
    # and which are long enough to anchor a step's matches (a desk's front cut by the view
    # joins a wall's match; alone it does not set the rotation).
    stored = [subsample(q, params.map_planes.max_points_per_plane) for q in points]
    walls = wall_mask(stored, planes_levelled, floor.offset, params.walls)
    anchors = anchor_mask(stored, planes_levelled, floor.offset, params)
    return FrameSurfaces(extra_planes, planes_levelled, sizes, points, walls, anchors,
                         icp_points, ends)


def previous_frame(result: FrameResult, frame: FrameInput, params: PipelineParams,
                   before: PreviousFrame | None = None) -> PreviousFrame:
    """The :class:`PreviousFrame` the next frame is matched with: ``result`` (a used frame),
    its capture reading ``frame`` and its planes' wall masks (from the stored inliers, as
    :func:`frame_surfaces` computed them); ``before``, the used frame before it, and its
    ``earlier`` frames become ``earlier`` (the most recent first)."""
    walls = wall_mask(result.plane_points_levelled, result.pose_planes_levelled,
                      result.sensor_height_m, params.walls)
    anchors = anchor_mask(result.plane_points_levelled, result.pose_planes_levelled,
                          result.sensor_height_m, params)
    earlier = () if before is None else \
        (dataclasses.replace(before, earlier=()),) + before.earlier
    return PreviousFrame(result=result, odometry=frame, walls=walls, anchors=anchors,
                         earlier=earlier)


def odometry_step(before: FrameInput, after: FrameInput) -> tuple[float, np.ndarray]:
    """The odometry's heading change and translation from ``before`` to ``after``, in the
    levelled frame of ``before`` (z = 0): ``(dtheta_deg, (3,) metres)``."""
    delta = np.asarray(after.translation_m, dtype=np.float64) - np.asarray(before.translation_m)
    step = rotation_z(-before.rotation_deg)[:2, :2] @ delta
    return after.rotation_deg - before.rotation_deg, np.append(step, 0.0)


def _chained(previous: PreviousFrame | None, params: PipelineParams) -> bool:
    """Is the whole step taken from the planes (``pose_source`` planes or icp)?"""
    return params.pose_source != "odometry" and previous is not None


def match_offsets(previous: PreviousFrame, frame: FrameInput, params: PipelineParams
                  ) -> tuple[tuple, tuple]:
    """The two frames' translations the wall matching's offset test puts their planes in the
    map frame with: the odometry's readings, or, with the poses being estimated
    (``pose_source`` planes or icp), the previous frame where it was put and this one predicted
    by the odometry's step."""
    if not _chained(previous, params):
        return previous.odometry.translation_m, frame.translation_m
    translation_a = tuple(previous.result.translation_m)
    translation_b = tuple(np.asarray(translation_a) + rotation_z(
        previous.result.rotation_deg)[:2, :2] @ odometry_step(previous.odometry, frame)[1][:2])
    return translation_a, translation_b


@dataclass(frozen=True, eq=False)
class StepPrior:
    """Where the odometry puts a frame relative to a reference frame the map holds.

    The reference is the previous used frame (``frames_back`` 1: the thesis's prior, the two
    frames' odometry readings), or, for a step that shares no wall with it, an earlier used
    frame (``PoseParams.map_walls``, issue 19): the frame is then predicted by the previous
    frame's estimate plus the odometry's step, and related to the reference's estimate.

    Attributes
    ----------
    reference : PreviousFrame
    frames_back : int
        1 for the previous used frame, k for the k-th used frame back.
    rotation_deg : float, degrees
        The frame's heading minus the reference's, predicted (the wall matching's prior).
    translation_a, translation_b : (2,) tuple of float, metres
        The reference's and the frame's map-frame translations the wall matching's offset test
        uses (:func:`match_offsets` for the previous frame).
    step : (float, (3,) ndarray)
        The predicted step in the reference's levelled frame, ``(dtheta_deg, metres)``
        (:func:`odometry_step` for the previous frame): the prior of the plane pose.
    """

    reference: PreviousFrame
    frames_back: int
    rotation_deg: float
    translation_a: tuple
    translation_b: tuple
    step: tuple


def step_prior(previous: PreviousFrame, frame: FrameInput, params: PipelineParams,
               frames_back: int = 1) -> StepPrior:
    """The :class:`StepPrior` of ``frame`` relative to the previous used frame
    (``frames_back=1``) or to ``previous.earlier[frames_back - 2]``.

    Raises
    ------
    ValueError
        When ``frames_back`` is not in ``1 .. len(previous.earlier) + 1``.
    """
    if not 1 <= frames_back <= len(previous.earlier) + 1:
        raise ValueError(f"frames_back must be in 1..{len(previous.earlier) + 1}, "
                         f"got {frames_back!r}")
    translation_a, translation_b = match_offsets(previous, frame, params)
    heading_step = frame.rotation_deg - previous.odometry.rotation_deg
    if frames_back == 1:
        return StepPrior(previous, 1, heading_step, tuple(translation_a), tuple(translation_b),
                         odometry_step(previous.odometry, frame))
    reference = previous.earlier[frames_back - 2]
    # the frame predicted from the previous frame's estimate and the odometry's step, related
    # to the reference's estimate (both as the map holds them)
    rotation = previous.result.rotation_deg + heading_step - reference.result.rotation_deg
    translation_a = tuple(float(v) for v in reference.result.translation_m)
    delta = np.asarray(translation_b, dtype=np.float64) - np.asarray(translation_a)
    step = rotation_z(-reference.result.rotation_deg)[:2, :2] @ delta
    return StepPrior(reference, frames_back, float(rotation), translation_a,
                     tuple(float(v) for v in translation_b), (float(rotation), np.append(step, 0.0)))


def earlier_priors(previous: PreviousFrame, frame: FrameInput, params: PipelineParams):
    """:func:`step_prior` for each earlier used frame, the most recent first (two frames back,
    three, ...)."""
    for frames_back in range(2, len(previous.earlier) + 2):
        yield step_prior(previous, frame, params, frames_back)


def thesis_wall_pairs(prior: StepPrior, planes_levelled: np.ndarray, plane_sizes: np.ndarray,
                      surfaces: FrameSurfaces, params: PipelineParams) -> list[WallMatch]:
    """The thesis's wall pairs of a frame with the reference of ``prior`` (2.5, Tables 4 and
    7), largest first: nearest normal given the prior's heading change, parallel walls told
    apart by offset; only planes that may be walls, and only if one pair is of two long walls
    (``WallParams``, issue 19: a desk's front cut by the view joins a wall's match; alone it
    does not set the rotation).

    Parameters
    ----------
    prior : StepPrior
    planes_levelled : (p, 4) float
        The frame's thesis planes, levelled.
    plane_sizes : (p,) int
    surfaces : FrameSurfaces
        The frame's (its ``walls`` and ``anchors`` start with the thesis planes').
    params : PipelineParams
    """
    reference = prior.reference
    before = reference.result
    matches = match_walls(
        before.planes_levelled, planes_levelled, prior_deg=prior.rotation_deg,
        gate_deg=params.merge.match_gate_deg, max_tilt_deg=params.merge.wall_max_tilt_deg,
        sizes_a=before.plane_sizes, sizes_b=plane_sizes,
        min_wall_fraction=params.merge.min_wall_fraction,
        translation_a=prior.translation_a, translation_b=prior.translation_b,
        rotation_a_deg=before.rotation_deg or 0.0,
        eligible_a=reference.walls[:len(before.planes_levelled)],
        eligible_b=surfaces.walls[:len(planes_levelled)])
    if any(reference.anchors[m.plane_a] and surfaces.anchors[m.plane_b] for m in matches):
        return matches
    return []


@dataclass(frozen=True, eq=False)
class PoseStep:
    """How :func:`extend_pose` placed a frame.

    Attributes
    ----------
    rotation_deg : float, degrees
    rotation_from : str
        ``"odometry_step"`` (the heading chained), or with a pose from planes ``"planes"``,
        ``"icp"`` or ``"odometry"`` (the odometry's step, chained on the previous pose).
    translation_m : (2,) tuple of float, metres
    relative : RelativePose or None
        The step in the previous frame's levelled frame (None when only the heading was
        chained).
    components : list of (direction, source)
        What fixed each direction of the translation (see ``FrameResult.pose``).
    matches : list of WallMatch
        The walls the pose was estimated from, as matched.
    dropped : int
        Of ``matches``, how many the estimate dropped (short faces alone, or walls left more
        than ``WallParams.max_normal_residual_deg`` off).
    icp : bool
        Whether ICP refined the step (the translation; the rotation too when the planes did not
        fix it and ``PoseParams.icp_free_heading`` is on, ``rotation_from="icp"``).
    disagreeing : int
        Walls matched but left out before the estimate because their heading change was more
        than ``PoseParams.heading_tolerance_deg`` from the best-supported pair's
        (:func:`heading_consensus`); not in ``matches``.
    anchor : StepPrior or None
        The frame the heading was taken from when it is not the previous used frame
        (``PoseParams.map_walls``: ``rotation_from="map_walls"``; ``relative`` and
        ``components`` are then in that frame's levelled frame); None otherwise.
    links : list of (StepPrior, float, int, list)
        With ``PoseParams.map_walls`` and ``share_closure``: every earlier used frame beyond the
        previous one whose walls fix this frame's heading, the heading change from it they give
        (degrees, this frame's minus that frame's), the walls kept and the translation's
        directions they fix with the step along each (:func:`wall_links`;
        ``pose["heading_links"]``, the links of :mod:`mapping.heading_chain`).
    """

    rotation_deg: float
    rotation_from: str
    translation_m: tuple
    relative: RelativePose | None = None
    components: list = dataclasses.field(default_factory=list)
    matches: list[WallMatch] = dataclasses.field(default_factory=list)
    dropped: int = 0
    icp: bool = False
    disagreeing: int = 0
    anchor: StepPrior | None = None
    links: list = dataclasses.field(default_factory=list)


def extend_pose(previous: PreviousFrame | None, frame: FrameInput, floor: Plane,
                surfaces: FrameSurfaces, estimated_deg: float | None,
                params: PipelineParams,
                thesis_matches: list[WallMatch] | None = None) -> PoseStep | None:
    """Where the pose extension places a frame, or None where the thesis's step stands.

    With ``pose_source`` planes or icp, the whole step from the floor and the walls matched
    with the previous frame (:func:`mapping.pose.estimate_relative_pose`; the translation
    along parallel walls from their segment ends; ICP for icp), chained onto the previous
    pose; the walls whose heading change disagrees with the best-supported pair's (of these
    and the thesis's ``thesis_matches``, 2.5) are left out first (:func:`heading_consensus`).
    Else, with ``rotation_source="planes"`` and no wall matched (``estimated_deg`` None), the
    previous estimate plus the odometry's step (issue 19), not the odometry's absolute heading
    with all its drift.

    With ``PoseParams.map_walls``, a step whose heading the previous frame's walls do not fix
    takes it, the same way, from the most recent earlier used frame that shares a wall with
    it (``rotation_from="map_walls"``; :func:`step_prior` predicts the frame there from the
    previous estimate and the odometry's step); with ``rotation_source="planes"`` alone only
    when ``PoseParams.rotation_map_walls`` is set. With ``share_closure`` too, every earlier
    used frame beyond the previous one whose walls fix the heading gives a link across the
    chain (``PoseStep.links``, :func:`wall_links`), which :mod:`mapping.heading_chain` solves
    with the steps' links.
    """
    if previous is None:
        return None
    if _chained(previous, params):
        prior = step_prior(previous, frame, params)
        found = _plane_step(prior, floor, surfaces, params, thesis_matches or [])
        anchor = None
        if found[0].rotation_axes_from_planes != 3 and params.pose.map_walls:
            planes_levelled, sizes = _thesis_planes(surfaces)
            for earlier in earlier_priors(previous, frame, params):
                step = _plane_step(earlier, floor, surfaces, params, thesis_wall_pairs(
                    earlier, planes_levelled, sizes, surfaces, params))
                if step[0].rotation_axes_from_planes == 3:
                    found, anchor = step, earlier
                    break
        links = (wall_links(previous, frame, floor, surfaces, params,
                            anchor is None and found[0].rotation_axes_from_planes == 3)
                 if params.pose.map_walls and params.pose.share_closure else [])
        relative, source, components, matches, dropped, refined, disagreeing = found
        reference = (anchor or prior).reference.result
        rotation = reference.rotation_deg + yaw_deg_of(relative.rotation)
        translation = tuple(float(v) for v in np.asarray(reference.translation_m)
                            + rotation_z(reference.rotation_deg)[:2, :2]
                            @ relative.translation[:2])
        return PoseStep(rotation, "map_walls" if anchor is not None else source, translation,
                        relative, components, matches, dropped, refined, disagreeing, anchor,
                        links)
    rotation_links = (params.rotation_source == "planes" and params.pose.map_walls
                      and params.pose.rotation_map_walls and params.pose.share_closure)
    if rotation_links and estimated_deg is not None:
        # the thesis's step stands; the links across the chain join it (mapping.heading_chain)
        links = wall_links(previous, frame, floor, surfaces, params)
        if links:
            return PoseStep(previous.result.rotation_deg + estimated_deg, "planes",
                            tuple(float(v) for v in frame.translation_m),
                            matches=list(thesis_matches or []), links=links)
    if params.rotation_source == "planes" and estimated_deg is None:
        translation = tuple(float(v) for v in frame.translation_m)
        if _heading_from_pose_planes(params):
            matches, disagreeing = _pose_plane_heading(previous, frame, surfaces, params)
            if matches:
                return PoseStep(previous.result.rotation_deg + matches[0].angle_deg,
                                "pose_planes", translation, matches=matches,
                                disagreeing=disagreeing)
        if params.pose.map_walls and params.pose.rotation_map_walls:
            planes_levelled, sizes = _thesis_planes(surfaces)
            links = wall_links(previous, frame, floor, surfaces, params, False) \
                if rotation_links else []
            for earlier in earlier_priors(previous, frame, params):
                matches = thesis_wall_pairs(earlier, planes_levelled, sizes, surfaces, params)
                if matches:
                    return PoseStep(earlier.reference.result.rotation_deg + matches[0].angle_deg,
                                    "map_walls", translation, matches=matches, anchor=earlier,
                                    links=links)
        rotation = previous.result.rotation_deg + (frame.rotation_deg
                                                   - previous.odometry.rotation_deg)
        return PoseStep(rotation, "odometry_step", translation)
    return None


def wall_links(previous: PreviousFrame, frame: FrameInput, floor: Plane,
               surfaces: FrameSurfaces, params: PipelineParams,
               step_fixed: bool = True) -> list[tuple]:
    """The earlier used frames beyond the previous one whose walls fix this frame's heading,
    the most recent first: ``(StepPrior, heading change in degrees, walls kept, fixed)`` each,
    the heading change this frame's heading minus that frame's, ``fixed`` the horizontal
    directions of the translation from that frame the walls fix, ``[((dx, dy), metres)]`` in
    its levelled frame (empty with ``rotation_source="planes"`` alone; :class:`PoseStep`
    ``links``).

    With a pose from planes, each earlier frame's walls are matched and the rotation estimated
    as for the previous frame (:func:`_plane_step`, the plane pose alone: ICP does not turn
    the heading), and a link is kept where the floor and a wall fix it; with
    ``rotation_source="planes"`` alone, the thesis's wall pairs (:func:`thesis_wall_pairs`)
    and the best pair's angle. The frame is predicted at each from the previous estimate and
    the odometry's step (:func:`step_prior`). With ``PoseParams.chain_links="loops"`` and
    ``step_fixed`` (the previous frame's walls fixed this step), only the frames beyond the
    latest step whose heading change was the odometry's."""
    planes_levelled, sizes = _thesis_planes(surfaces)
    planes_only = dataclasses.replace(params, pose_source="planes")
    links = []
    nearest = 2
    if params.pose.chain_links == "loops" and step_fixed:
        # only across a step whose heading change was the odometry's: the walls between fix
        # the others already
        chain = [previous, *previous.earlier][:-1]       # the first used frame has no step
        free = next((i for i, used in enumerate(chain)
                     if used.result.rotation_from not in ("planes", "pose_planes", "icp")), None)
        if free is None:
            return []
        nearest = free + 2
    for earlier in earlier_priors(previous, frame, params):
        if earlier.frames_back < nearest:
            continue
        pairs = thesis_wall_pairs(earlier, planes_levelled, sizes, surfaces, params)
        if params.pose_source == "odometry":
            if pairs:
                links.append((earlier, float(pairs[0].angle_deg), len(pairs), []))
            continue
        step = _plane_step(earlier, floor, surfaces, planes_only, pairs)
        if step[0].rotation_axes_from_planes == 3:
            links.append((earlier, float(yaw_deg_of(step[0].rotation)),
                          len(step[3]) - step[4], _wall_fixed(step[0], step[2])))
    return links


def _wall_fixed(relative: RelativePose, components: list) -> list[tuple]:
    """The horizontal directions of a step's translation its walls (or their ends) fixed and
    the step's length along each: ``[((dx, dy), metres)]``, the reference's levelled frame."""
    return [((float(d[0]), float(d[1])), float(np.dot(d[:2], relative.translation[:2])))
            for d, source in components if source in ("walls", "wall_ends")]


def _thesis_planes(surfaces: FrameSurfaces) -> tuple[np.ndarray, np.ndarray]:
    """The thesis's planes of a frame (levelled) and their sizes: the pose planes before the
    pose-only ones."""
    n = len(surfaces.planes_levelled) - len(surfaces.extra_planes)
    return surfaces.planes_levelled[:n], surfaces.sizes[:n]


def _plane_step(prior: StepPrior, floor: Plane, surfaces: FrameSurfaces, params: PipelineParams,
                thesis_pairs: list[WallMatch]):
    """The plane pose of a frame relative to ``prior.reference``: its walls matched with the
    reference's (one global assignment within the gates), those agreeing on the heading
    (:func:`heading_consensus`, with the thesis's pairs ``thesis_pairs``), and the estimate
    (:func:`_pose_from_planes`). Returns ``(relative, source, components, matches, dropped,
    refined, disagreeing)``."""
    reference = prior.reference
    matches = match_walls(
        reference.result.pose_planes_levelled, surfaces.planes_levelled,
        prior_deg=prior.rotation_deg, gate_deg=params.pose.match_gate_deg,
        max_tilt_deg=params.merge.wall_max_tilt_deg,
        translation_a=prior.translation_a, translation_b=prior.translation_b,
        rotation_a_deg=reference.result.rotation_deg or 0.0,
        max_offset_residual_m=params.pose.match_offset_gate_m, assignment="global",
        eligible_a=reference.walls, eligible_b=surfaces.walls)
    matches, disagreeing = heading_consensus(
        matches, thesis_pairs, reference.anchors, surfaces.anchors,
        reference.result.pose_plane_sizes, surfaces.sizes, params.pose.heading_tolerance_deg,
        params.pose.match_offset_gate_m)
    anchored = [bool(reference.anchors[m.plane_a] and surfaces.anchors[m.plane_b])
                for m in matches]
    relative, source, components, dropped, refined = _pose_from_planes(
        reference.result, floor.offset, surfaces.planes_levelled, matches, prior.step, params,
        surfaces.icp_points, surfaces.ends, anchored)
    return relative, source, components, matches, dropped, refined, disagreeing


def _heading_from_pose_planes(params: PipelineParams) -> bool:
    """Does ``rotation_source="planes"`` look among the pose-only planes when the thesis's
    planes match no wall (``PoseParams.rotation_extra_planes``)?"""
    return (params.rotation_source == "planes" and params.pose_source == "odometry"
            and params.pose.rotation_extra_planes)


def _pose_plane_heading(previous: PreviousFrame, frame: FrameInput, surfaces: FrameSurfaces,
                        params: PipelineParams) -> tuple[list[WallMatch], int]:
    """The walls of the two frames' pose planes (the thesis's and the smaller pose-only ones)
    matched as the plane pose matches them, that agree on the heading change
    (:func:`heading_consensus`), the best-supported first; empty unless one pair anchors."""
    translation_a, translation_b = match_offsets(previous, frame, params)
    matches = match_walls(
        previous.result.pose_planes_levelled, surfaces.planes_levelled,
        prior_deg=frame.rotation_deg - previous.odometry.rotation_deg,
        gate_deg=params.pose.match_gate_deg, max_tilt_deg=params.merge.wall_max_tilt_deg,
        translation_a=translation_a, translation_b=translation_b,
        rotation_a_deg=previous.result.rotation_deg or 0.0,
        max_offset_residual_m=params.pose.match_offset_gate_m, assignment="global",
        eligible_a=previous.walls, eligible_b=surfaces.walls)
    if not any(previous.anchors[m.plane_a] and surfaces.anchors[m.plane_b] for m in matches):
        return [], 0
    return heading_consensus(matches, [], previous.anchors, surfaces.anchors,
                             previous.result.pose_plane_sizes, surfaces.sizes,
                             params.pose.heading_tolerance_deg)


def heading_consensus(matches: list[WallMatch], thesis_matches: list[WallMatch],
                      anchors_a: np.ndarray, anchors_b: np.ndarray, sizes_a: np.ndarray,
                      sizes_b: np.ndarray, tolerance_deg: float,
                      max_offset_m: float = math.inf) -> tuple[list[WallMatch], int]:
    """The pose's wall pairs that agree on the heading change (issue 19).

    Every matched pair gives its own heading change (``WallMatch.angle_deg``, the thesis's
    angle between the two normals). The reference is the best-supported pair that may anchor
    a step (both planes ``anchors``): the largest ``min`` of the two consensus sizes, among
    ``matches`` and the thesis's own pairs ``thesis_matches`` (2.5: its largest planes,
    nearest normal; a thesis pair wins a tie) whose offsets agree within ``max_offset_m`` (the
    thesis pairs parallel walls by the nearest offset, with no gate). A thesis pair the pose's global assignment gave
    away (a smaller, slightly turned plane beside the same wall took its partner) comes back
    in place of the pairs that took its planes. Pairs whose heading change is more than
    ``tolerance_deg`` from the reference's are then left out: two walls cannot both be right
    when they disagree by more than a wall's precision, and the better-supported one is kept.

    Parameters
    ----------
    matches : list of WallMatch
        The pose's pairs (:func:`mapping.merge.match_walls`, ``assignment="global"``), indices
        into the two frames' pose planes.
    thesis_matches : list of WallMatch
        The thesis's pairs (indices into the thesis's planes, which the pose planes start with).
    anchors_a, anchors_b : (p,) bool
        Per pose plane of the earlier and later frame: long enough to anchor a step.
    sizes_a, sizes_b : (p,) int
        Their consensus sizes.
    tolerance_deg : float, degrees
    max_offset_m : float, metres
        The pose's offset gate (``PoseParams.match_offset_gate_m``), for the thesis's pairs.

    Returns
    -------
    kept : list of WallMatch
        The reference first, then the agreeing pairs of ``matches`` in their order.
    disagreeing : int
        Pairs of ``matches`` left out for their heading (or for the thesis pair that came back).
    """
    def weight(m: WallMatch) -> int:
        return int(min(sizes_a[m.plane_a], sizes_b[m.plane_b]))

    thesis = [m for m in thesis_matches
              if m.offset_residual_m is not None and m.offset_residual_m <= max_offset_m]
    candidates = [m for m in thesis + list(matches)
                  if anchors_a[m.plane_a] and anchors_b[m.plane_b]]
    if not candidates:
        return list(matches), 0
    best = max(weight(m) for m in candidates)
    reference = next(m for m in candidates if weight(m) == best)
    kept = [reference]
    for m in matches:
        if (m.plane_a, m.plane_b) == (reference.plane_a, reference.plane_b):
            continue
        if m.plane_a == reference.plane_a or m.plane_b == reference.plane_b:
            continue                       # its plane went back to the thesis's pair
        if abs(float(_wrap_deg(m.angle_deg - reference.angle_deg))) > tolerance_deg:
            continue
        kept.append(m)
    returned = any((m.plane_a, m.plane_b) == (reference.plane_a, reference.plane_b)
                   for m in matches)
    return kept, len(matches) - len(kept) + (not returned)


def _wrap_deg(angle: float) -> float:
    return (angle + 180.0) % 360.0 - 180.0


def trim_floor(levelled: np.ndarray, floor_faces: np.ndarray, surfaces: FrameSurfaces,
               floor: Plane, params: PipelineParams) -> np.ndarray:
    """The frame's levelled vertices with the false floor a noise's width behind a wall that
    stands on the floor there moved onto its plane (issue 19;
    :func:`mapping.merge.trim_beyond_walls`)."""
    return trim_beyond_walls(levelled, floor_faces, surfaces.planes_levelled, surfaces.walls,
                             surfaces.points, floor.offset, params.walls,
                             max_tilt_deg=params.merge.wall_max_tilt_deg)


def _extra_planes(raw_vertices: np.ndarray, planes: list[Plane], params: PipelineParams,
                  rng: np.random.Generator) -> tuple[list[Plane], list[np.ndarray]]:
    """Smaller planes than the thesis's RANSAC keeps (a side wall, a desk's side), for the pose
    only: RANSAC on an even subsample of the full-resolution frame (whose point density, unlike
    the decimated mesh's, follows the surfaces' image area) without the points on the thesis's
    planes. Returns the planes and each one's points (camera frame)."""
    p = params.pose
    if p.extra_planes == 0:
        return [], []
    sample = subsample(raw_vertices, p.extra_sample_points)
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
    return subsample(np.concatenate(chunks), params.pose.icp_max_points)


def _pose_from_planes(previous: FrameResult, height_m: float, planes_levelled: np.ndarray,
                      matches, odometry_step, params: PipelineParams, icp_points: np.ndarray,
                      ends: list | None = None, anchored: list | None = None):
    """This frame's pose in the previous used frame's levelled frame from the floor and the
    matched walls, the matched walls' physical segment ends for the translation along parallel
    walls, the odometry's step for what they leave open, refined by ICP with ``pose_source``
    icp; ``(RelativePose, source, components, dropped, refined)`` with ``components`` the translation's directions (levelled frame of
    the previous frame) and what fixed each (``"floor"``, ``"walls"``, ``"wall_ends"`` or
    ``"odometry"``), ``dropped`` the matches left out and ``refined`` whether ICP ran; ``anchored`` per match: do both its
    planes have the extent of a long wall (``WallParams.min_anchor_extent_m``; default all)."""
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
    refined = False
    if params.pose_source == "icp" and len(previous.icp_points_levelled) and len(icp_points):
        # ICP refines the translation only: with the floor and a wall fixing the rotation, on
        # the points of a few planes its heading drifts back towards the odometry's (issue
        # 19: 1.8 deg kept on a corridor step the walls fixed to 0.2); without, on the floor
        # and short faces, it turned office steps up to 1.8 deg further off than the
        # odometry's (PoseParams.icp_free_heading lets it).
        p = params.pose
        rotation, translation = refine_icp(
            icp_points[:, :3], previous.icp_points_levelled[:, :3],
            previous.icp_points_levelled[:, 3:], relative.rotation, relative.translation,
            iterations=p.icp_iterations, max_distance_m=p.icp_max_distance_m,
            trim_fraction=p.icp_trim_fraction,
            free=(False, False, source != "planes" and p.icp_free_heading, True, True, True))
        relative = dataclasses.replace(relative, rotation=rotation, translation=translation)
        refined = True
        if source != "planes" and p.icp_free_heading:
            source = "icp"
    return relative, source, components, dropped, refined


def pose_record(previous: PreviousFrame, frame: FrameInput, floor: Plane,
                rotation_cam_to_lev: np.ndarray, rotation_deg: float, translation_m,
                rotation_from: str, step: PoseStep | None, thesis_matches: list[WallMatch],
                params: PipelineParams) -> dict:
    """``FrameResult.pose`` (see :class:`mapping.results.FrameResult`)."""
    before = previous.result
    previous_levelling = levelling_rotation(np.asarray(before.floor_plane[:3]))
    yaw = rotation_deg - before.rotation_deg
    step_xy = rotation_z(-before.rotation_deg)[:2, :2] @ (
        np.asarray(translation_m) - np.asarray(before.translation_m))
    t_levelled = np.append(step_xy, floor.offset - before.sensor_height_m)
    rotation_cam = previous_levelling.T @ rotation_z(yaw) @ rotation_cam_to_lev
    translation_cam = previous_levelling.T @ t_levelled
    if previous.odometry.roll_deg or frame.roll_deg:    # back to the rolled cameras' frames
        into_a = unroll_rotation(previous.odometry.roll_deg).T
        rotation_cam = into_a @ rotation_cam @ unroll_rotation(frame.roll_deg)
        translation_cam = into_a @ translation_cam
    relative = None if step is None else step.relative
    if relative is None:
        translation_from = "odometry"
    else:
        horizontal = relative.translation_axes_from_planes - 1
        ends = any(source == "wall_ends" for _, source in step.components)
        translation_from = ("icp" if step.icp else
                            "planes" if horizontal >= 2 else
                            "planes+ends" if horizontal == 1 and ends else
                            "planes+odometry" if horizontal == 1 else "odometry")
    # walls matched and kept: not those the plane pose dropped
    n_walls = (len(step.matches) - step.dropped if relative is not None else
               len(step.matches) if step is not None and step.matches else len(thesis_matches))
    record = {"source": params.pose_source, "rotation_from": rotation_from,
              "translation_from": translation_from, "previous_file": before.file,
              "n_walls": n_walls, "anchor": _anchor_record(previous, rotation_from, step,
                                                           thesis_matches),
              "odometry": {"translation_m": [float(v) for v in frame.translation_m],
                           "rotation_deg": float(frame.rotation_deg)},
              "relative_camera": {"rotation": rotation_cam.tolist(),
                                  "translation_m": [float(v) for v in translation_cam]}}
    if step is not None and step.links:
        # what the links across the chain measured (mapping.heading_chain): the pipeline adds
        # whether each joined the chain's solve
        record["heading_links"] = [
            {"file": prior.reference.result.file, "frames_back": int(prior.frames_back),
             "heading_change_deg": float(change), "walls": int(walls),
             "translation_fixed": [{"direction": list(d), "offset_m": v} for d, v in fixed]}
            for prior, change, walls, fixed in step.links]
    if relative is not None:
        # what the planes fixed of this step (issue 19): the rotation needs the floor and a
        # wall, each horizontal axis a wall across it; walls whose normals the estimate
        # could not bring within WallParams.max_normal_residual_deg were dropped
        record["planes_constrain"] = {
            "rotation": relative.rotation_axes_from_planes == 3,
            "translation_axes": int(max(0, relative.translation_axes_from_planes - 1)),
            "walls_dropped": int(step.dropped),
            "walls_disagreeing": int(step.disagreeing)}
        record["relative_levelled"] = relative.to_dict()
        record["translation_components"] = [{"direction": direction, "from": source}
                                            for direction, source in step.components]
    return record


def _anchor_record(previous: PreviousFrame, rotation_from: str, step: PoseStep | None,
                   thesis_matches: list[WallMatch]) -> dict | None:
    """``FrameResult.pose["anchor"]``: which frame's walls fixed the step's heading, how many
    used frames back, and the wall pairs (``[plane of that frame, plane of this one]``,
    indices into the two frames' ``planes + pose_planes``); None where the heading is the
    odometry's (or its step chained)."""
    if rotation_from not in ("planes", "pose_planes", "map_walls"):
        return None
    if step is None:                               # the thesis's rotation (2.5)
        pairs, reference, frames_back = thesis_matches[:1], previous, 1
    else:
        pairs = step.matches if step.relative is not None else step.matches[:1]
        reference, frames_back = ((step.anchor.reference, step.anchor.frames_back)
                                  if step.anchor is not None else (previous, 1))
    return {"file": reference.result.file, "frames_back": int(frames_back),
            "walls": [[int(m.plane_a), int(m.plane_b)] for m in pairs]}


def moved_in_map(result: FrameResult, turn_deg: float, translation_m, closed_by: str
                 ) -> FrameResult:
    """``result`` turned by ``turn_deg`` about its sensor and put at ``translation_m``: its
    rotation and translation, its floor triangles, decimated mesh and artifacts in the map
    frame; ``pose["closure"] = {"turn_deg", "file"}`` records it, the turn summed over every
    solve of the chain that moved it and the file of the frame whose links set off the last
    (:mod:`mapping.heading_chain`)."""
    old = np.asarray(result.translation_m, dtype=np.float64)
    new = np.asarray(translation_m, dtype=np.float64)
    turn = rotation_z(turn_deg)

    def move(points):
        points = np.asarray(points, dtype=np.float64)
        shifted = points.copy()
        shifted[..., :2] = (points[..., :2] - old) @ turn[:2, :2].T + new
        return shifted

    changes = {"rotation_deg": float(result.rotation_deg + turn_deg),
               "translation_m": [float(v) for v in new],
               "floor_triangles_map": move(result.floor_triangles_map)}
    if result.mesh_map is not None:
        changes["mesh_map"] = (move(result.mesh_map[0]), result.mesh_map[1])
    if result.artifacts is not None:
        changes["artifacts"] = dataclasses.replace(result.artifacts,
                                                   vertices=move(result.artifacts.vertices))
    if result.pose is not None:
        closure = result.pose.get("closure") or {"turn_deg": 0.0}
        changes["pose"] = {**result.pose, "closure": {
            "turn_deg": float(closure["turn_deg"] + turn_deg), "file": closed_by}}
    return dataclasses.replace(result, **changes)
