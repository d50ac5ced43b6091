"""Result objects of the pipeline: one per frame, one per capture (thesis chapter 2).

Artifacts for figures
---------------------
``map_capture(capture_dir, params, keep_artifacts=True)`` gives every used frame's
:class:`FrameResult` an ``artifacts`` attribute, a :class:`FrameArtifacts` (None otherwise, and
None for skipped frames): the decimated mesh in the map frame with the RANSAC label of each
vertex, the faces grown as floor and which of them survived the removal of common points
(2.8). ``write_map(result, out, artifacts=True)`` saves them beside ``map.json`` as
``artifacts.npz`` with keys ``frame{k:03d}_{field}`` (``k`` the frame's index in
``capture.json``; fields as in :class:`FrameArtifacts`; ``kept_after_common_removal`` absent
when it is None); :func:`mapping.map_io.read_artifacts` reads it back as
``{k: FrameArtifacts}``. Example (thesis Figs. 21-44)::

    result = map_capture(capture, params, keep_artifacts=True)
    art = result.frames[0].artifacts
    floor = art.faces[art.floor_faces]                       # (f, 3) vertex indices
    on_wall = art.plane_labels == 1                          # vertices of RANSAC plane 1
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from shapely.geometry import MultiPolygon, Polygon

from mapping.contour import Raster
from mapping.params import PipelineParams

__all__ = ["MAP_FRAME", "STAGES", "FrameArtifacts", "FrameResult", "MapResult", "PreviousFrame"]

MAP_FRAME = ("common map frame (thesis 2.5): origin at the first frame's sensor, levelled, z up, "
             "the first sensor's forward along -x and its left along -y; metres")

#: Keys of the per-stage timings.
STAGES = ("read", "decimate", "ransac", "region_growing", "merge", "common_points", "contour")


@dataclass(frozen=True, eq=False)
class FrameArtifacts:
    """The arrays of one frame behind the thesis's figures (kept on request only).

    Attributes
    ----------
    vertices : (n, 3) float64, metres, map frame
        The decimated mesh's vertices, levelled and merged (``R(theta) p + T``).
    faces : (m, 3) int64
        The decimated mesh's triangles (indices into ``vertices``).
    plane_labels : (n,) int64
        ``-1`` for a vertex in no RANSAC plane, else the index of its plane in
        ``FrameResult.planes``.
    floor_faces : (f,) int64
        Indices into ``faces`` of the triangles grown as floor (2.4), sorted.
    kept_after_common_removal : (f,) bool or None
        Per floor face, True when it survived the removal of common points (2.8); None when
        that step was off (all True for the first frame, which has no frames before it).
    """

    vertices: np.ndarray
    faces: np.ndarray
    plane_labels: np.ndarray
    floor_faces: np.ndarray
    kept_after_common_removal: np.ndarray | None = None

    def __post_init__(self) -> None:
        vertices = np.asarray(self.vertices, dtype=np.float64)
        faces = np.asarray(self.faces, dtype=np.int64)
        labels = np.asarray(self.plane_labels, dtype=np.int64)
        floor = np.asarray(self.floor_faces, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise ValueError(f"vertices must have shape (n, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"faces must have shape (m, 3), got {faces.shape}")
        if labels.shape != (len(vertices),):
            raise ValueError(f"plane_labels must have shape ({len(vertices)},), "
                             f"got {labels.shape}")
        if floor.ndim != 1:
            raise ValueError(f"floor_faces must be 1-D, got shape {floor.shape}")
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "faces", faces)
        object.__setattr__(self, "plane_labels", labels)
        object.__setattr__(self, "floor_faces", floor)
        if self.kept_after_common_removal is not None:
            kept = np.asarray(self.kept_after_common_removal, dtype=bool)
            if kept.shape != floor.shape:
                raise ValueError(f"kept_after_common_removal must have shape {floor.shape}, "
                                 f"got {kept.shape}")
            object.__setattr__(self, "kept_after_common_removal", kept)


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
        Seconds per stage (``read``, ``decimate``, ``ransac``, ``region_growing``, ``merge``,
        ``common_points``).
    levelling : str or None
        ``"floor_plane"`` (the floor plane's normal made +z) or ``"manifest_tilt"`` (no plane
        qualified as floor; the frame's ``tilt_deg`` / ``height_m`` from ``capture.json``).
    tilt_deg : float or None
        The sensor's tilt about its right axis measured from the floor normal (positive up,
        the Kinect motor's convention), degrees.
    seed : dict or None
        Region growing's seed (2.4.1): ``{"vertex", "face", "case", "point_m", "in_box"}``;
        ``case`` is the thesis's 1 (plane mostly along x, y), 2 (x, z) or 3 (y, z), ``in_box``
        whether a consensus point lay within *value* of the consensus mean.
    rotation_from : str or None
        Where ``rotation_deg`` came from. With ``pose_source="odometry"``: ``"planes"`` (the
        previous used frame's rotation plus the angle of the largest wall matched with it,
        thesis 2.5), ``"pose_planes"`` (``PoseParams.rotation_extra_planes``: no wall of the
        thesis's planes matched, the previous rotation plus the angle of the best-supported
        wall among the pose-only planes, issue 19), ``"odometry_step"``
        (``rotation_source="planes"`` and no wall matched: the previous frame's rotation plus
        the odometry's heading change, issue 19) or ``"odometry"`` (the odometry's heading, as
        read: ``rotation_source="odometry"`` and the first frame). With ``pose_source`` planes
        or icp, the step's rotation chained onto the previous frame's: ``"planes"`` (the floor
        and a wall fixed it; ICP then refines only the translation), ``"icp"`` (they did not,
        and ICP, with ``PoseParams.icp_free_heading``, refined the odometry's) or
        ``"odometry"`` (they did not: the odometry's heading change). With either,
        ``"map_walls"`` (``PoseParams.map_walls``, issue 19): the previous frame's walls did
        not fix the heading, a wall of an earlier used frame did (``pose["anchor"]``).
        None for a skipped frame.
    rotation_matches : list of dict
        The wall pairs matched with the previous used frame (thesis Tables 4 and 7):
        ``{"plane_previous", "plane", "angle_deg", "residual_deg", "used"}`` with plane indices
        into the two frames' ``planes`` lists, ``angle_deg`` the signed ``acos(n1 . n2)``, and
        ``residual_deg`` its distance from the odometry prior.
    n_floor_faces_kept : int or None
        Floor faces left after the removal of common points (2.8); None when it was off.
    artifacts : FrameArtifacts or None
        Only with ``map_capture(..., keep_artifacts=True)``; see the module docstring.
    pose_planes : list of [A, B, C, D]
        Smaller planes found for the pose only (``pose_source`` planes or icp), camera frame,
        among the points of none of ``planes`` (``PoseParams.extra_plane_fraction``); the map
        planes' observations index ``planes + pose_planes``.
    pose : dict or None
        How the frame was placed in the map (None for the first used frame and skipped ones):
        ``{"source"`` (``PipelineParams.pose_source``), ``"rotation_from"``,
        ``"translation_from"`` (``"planes"``: floor and non-parallel walls; ``"planes+ends"``:
        floor and parallel walls, the translation along them from the walls' segment ends seen
        in both frames; ``"planes+odometry"``: the same with no such end, along the walls the
        odometry's; ``"icp"`` or ``"odometry"``), ``"translation_components"`` (with a
        ``relative_levelled``: ``[{"direction": [x, y, z], "from": "floor" | "walls" |
        "wall_ends" | "odometry"}]``, the translation's directions in the previous frame's
        levelled frame and what fixed each, before any ICP), ``"previous_file"``, ``"n_walls"``
        (walls matched with the previous used frame, or with the anchor frame, and kept: with a
        pose from planes those the estimate used, not those it dropped; else the thesis's
        matches, ``rotation_matches``), ``"anchor"`` (which frame's walls fixed the step's
        heading: ``{"file", "frames_back"`` (1: the previous used frame; 2 or more:
        ``rotation_from="map_walls"``), ``"walls": [[plane of that frame, plane of this
        one], ...]`` with indices into ``planes + pose_planes`` of each``}``; None where the
        heading is the odometry's or its step chained), ``"heading_links"`` (with
        ``PoseParams.share_closure``, :mod:`mapping.heading_chain`: every earlier used frame
        beyond the previous one whose walls fix this frame's heading, ``[{"file",
        "frames_back", "heading_change_deg"`` (this frame's heading minus that frame's, as the
        walls give it), ``"walls"`` (the wall pairs kept), ``"used"`` (whether it joined the
        chain's least-squares headings, or the gate left it out), ``"innovation_deg",
        "sd_deg"}]`` (how far it was from the chain before it, and that misfit's standard
        deviation); absent where there is none: the step's link is then the previous frame's
        walls where ``rotation_from`` is theirs, else the odometry's step), ``"step_link"``
        (with the chain solved: ``{"source": "walls" | "odometry", "heading_change_deg",
        "sigma_deg"}``, the link to the previous used frame as measured; a step with
        ``"odometry"`` and no used ``heading_links`` on it or across it keeps the odometry's
        step), ``"closure"`` (only
        on a frame a solve of the chain turned: ``{"turn_deg", "file"}``, the turn added to
        its heading, summed over the solves, with a chained pose its translation moved with
        its steps, and the frame whose links set off the last; ``rotation_deg``,
        ``translation_m`` and the map hold the moved pose, ``relative_camera`` and
        ``relative_levelled`` the step as first estimated),
        ``"odometry": {"translation_m", "rotation_deg"}`` (the capture's, as read),
        ``"relative_levelled"`` (:meth:`mapping.pose.RelativePose.to_dict` in the previous
        frame's levelled frame, or the anchor frame's with ``rotation_from="map_walls"``, as
        are the ``translation_components``; absent with ``source="odometry"``),
        ``"planes_constrain": {"rotation", "translation_axes", "walls_dropped",
        "walls_disagreeing"}`` (with it: did the floor and a wall fix the rotation, how many
        horizontal axes of the translation walls fixed, how many matched walls the estimate
        dropped, and how many were left out before it for a heading change more than
        ``PoseParams.heading_tolerance_deg`` from the best-supported wall's) and
        ``"relative_camera": {"rotation", "translation_m"}``: this frame's camera pose in the
        previous used frame's camera frame (Kinect axes, ``p_prev = R p + t``) as the map used
        it, with the vertical from the two floor heights.``}``
    fingerprint : dict or None
        What each stage produced for this frame, for ``floorbench regress``
        (:func:`mapping.fingerprints.frame_fingerprint`: faces after decimation, the planes'
        normals and sizes, the floor plane, the region's size, the rotation used and its
        source, the triangles removed as common points); set by the pipeline.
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
    levelling: str | None = None
    tilt_deg: float | None = None
    seed: dict | None = None
    rotation_from: str | None = None
    rotation_matches: list[dict] = field(default_factory=list)
    n_floor_faces_kept: int | None = None
    artifacts: FrameArtifacts | None = field(default=None, repr=False)
    # Not serialised: the frame's floor triangles in the map frame, (k, 3, 3) metres (after the
    # removal of common points), and its planes in its own levelled frame (for the next frame's
    # rotation estimate), with each plane's consensus size.
    floor_triangles_map: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)),
                                            repr=False)
    planes_levelled: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)), repr=False)
    plane_sizes: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64),
                                    repr=False)
    pose: dict | None = None
    # Not serialised: per plane a subsample of its consensus set in the levelled frame
    # (for the map planes), the floor's index in ``planes`` (None with the manifest fallback),
    # and the floor and wall points with their plane normals, (n, 6) levelled (for ICP).
    plane_points_levelled: list = field(default_factory=list, repr=False)
    floor_index: int | None = field(default=None, repr=False)
    icp_points_levelled: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)),
                                            repr=False)
    pose_planes: list[list[float]] = field(default_factory=list)
    # The planes the pose is estimated from (``planes`` then ``pose_planes``), levelled, and
    # their consensus sizes; empty with ``pose_source="odometry"``.
    pose_planes_levelled: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)),
                                             repr=False)
    pose_plane_sizes: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64),
                                         repr=False)
    # Not serialised: the wall segment ends of those planes (mapping.pose.SegmentEnd, levelled
    # frame), for the translation along parallel walls; empty with ``pose_source="odometry"``.
    pose_plane_ends: list = field(default_factory=list, repr=False)
    # Not serialised: the decimated mesh (with any faces the full-resolution refinement added)
    # in the map frame, ``(vertices (n, 3) float64 metres, faces (m, 3) int64)``, for the
    # raised-floor evidence (mapping.raised_floor.RaisedEvidence); set only with
    # ``raised_floor.enabled``, and map_capture drops it once the evidence has read it.
    mesh_map: tuple | None = field(default=None, repr=False)
    # What each stage produced for this frame (mapping.fingerprints.frame_fingerprint), for
    # ``floorbench regress``; None until the pipeline sets it.
    fingerprint: dict | None = None

    def to_dict(self) -> dict:
        """JSON-ready dict (without the arrays)."""
        return {
            "file": self.file, "n_vertices": self.n_vertices, "n_faces": self.n_faces,
            "n_faces_decimated": self.n_faces_decimated, "planes": self.planes,
            "floor_plane": self.floor_plane, "n_floor_faces": self.n_floor_faces,
            "sensor_height_m": self.sensor_height_m, "rotation_deg": self.rotation_deg,
            "estimated_rotation_deg": self.estimated_rotation_deg,
            "translation_m": self.translation_m, "skipped": self.skipped,
            "timings_s": self.timings_s, "levelling": self.levelling,
            "tilt_deg": self.tilt_deg, "seed": self.seed, "rotation_from": self.rotation_from,
            "rotation_matches": self.rotation_matches,
            "n_floor_faces_kept": self.n_floor_faces_kept,
            "pose": self.pose, "pose_planes": self.pose_planes,
            "fingerprint": self.fingerprint,
        }


@dataclass(frozen=True, eq=False)
class PreviousFrame:
    """The previous used frame, as the next frame's step needs it (built by
    :func:`mapping.pose_step.previous_frame`).

    Attributes
    ----------
    result : FrameResult
        Its result: the thesis's planes, levelled, and their sizes, and the rotation used
        (the thesis's wall matching, 2.5); the pose planes, their points and segment ends, the
        ICP points, the pose used and the floor height (the pose extension).
    odometry : mapping.capture_io.FrameInput
        Its capture reading: the odometry's heading and translation (the wall matching's prior
        and the odometry's step).
    walls, anchors : (p,) bool
        Per plane of ``result.pose_planes_levelled``: may it be a wall, and is it long enough
        to anchor a step (``WallParams``; :func:`mapping.merge.wall_mask`).
    earlier : tuple of PreviousFrame
        The used frames before this one, the most recent first (their own ``earlier``
        empty): the walls the map already holds, which a step that shares no wall with this
        frame may take its heading from (``PoseParams.map_walls``, issue 19).
    """

    result: FrameResult
    odometry: object
    walls: np.ndarray
    anchors: np.ndarray
    earlier: tuple = ()

    @property
    def rotation_deg(self) -> float:
        """The rotation used for the frame, degrees."""
        return self.result.rotation_deg


@dataclass(frozen=True, eq=False)
class MapResult:
    """The map of a capture.

    Attributes
    ----------
    contour_m : (k, 2) float64, metres, map frame
        Outer contour, closed, counter-clockwise (thesis 2.6): the centres (or, with
        ``contour.pixel_to_world="thesis"``, the thesis's corners) of the boundary pixels traced
        by Moore-neighbour tracing as MATLAB's ``bwtraceboundary``.
    contour_holes_m : list of (h, 2) float64, metres, map frame
        The holes (obstacles inside the floor) traced the same way, each closed, clockwise.
    contour_subpixel_m : (k, 2) float64 or None, metres, map frame
        The sub-pixel contour (marching squares at 0.5 on a floor-coverage raster), closed,
        counter-clockwise; None when ``contour.subpixel`` is off.
    floor_geometry : Polygon or MultiPolygon, map frame
        Exact union of the floor pixels, with holes (less ``wall_clip``).
    floor_area_m2 : float
        Area of ``floor_geometry``, square metres.
    raster : Raster
        The binary floor image.
    frames : list of FrameResult
    timings_s : dict
        ``{"per_frame": [{stage: s}], "total": {stage: s, "all": s}}``, seconds.
    warnings : list of str
        Frames skipped or levelled from the manifest.
    params : PipelineParams
    contour_holes_m, contour_subpixel_m
        See above.
    notes : list of str
        Expected events worth knowing (a frame that shares no wall with the previous one,
        merged with the previous rotation plus the odometry's step; a pose step the planes do
        not constrain).
    map_planes : list of MapPlane
        The planes of all frames merged across frames (:mod:`mapping.map_planes`): floor,
        walls, others, each with its extent; walls with their 2D segment.
    wall_clip : Polygon or MultiPolygon or None
        The strips behind the frames' walls cut from ``floor_geometry`` and the contours
        (:mod:`mapping.wall_clip`, issue 19); None when nothing was cut.
    raised_floor : Polygon or MultiPolygon or None
        The floor a nearer frame saw raised, cut from ``floor_geometry`` and the contours
        (:mod:`mapping.raised_floor`, issue 19); None when nothing was cut.
    """

    contour_m: np.ndarray
    floor_geometry: Polygon | MultiPolygon
    floor_area_m2: float
    raster: Raster
    frames: list[FrameResult]
    timings_s: dict
    warnings: list[str]
    params: PipelineParams
    contour_holes_m: list[np.ndarray] = field(default_factory=list)
    contour_subpixel_m: np.ndarray | None = None
    notes: list[str] = field(default_factory=list)
    map_planes: list = field(default_factory=list)
    wall_clip: object = field(default=None, repr=False)
    raised_floor: object = field(default=None, repr=False)

    @functools.cached_property
    def contour_pieces_m(self) -> list[tuple[np.ndarray, list[np.ndarray]]]:
        """Every piece of the map's contour, ``[(outer (k, 2), [hole (h, 2), ...]), ...]``,
        metres, map frame, the largest (``contour_m``, ``contour_holes_m``) first: the raster's
        regions of at least ``params.contour.min_piece_area_m2``, traced with the contour
        settings (:func:`mapping.pipeline.trace_map_contours`)."""
        from mapping.pipeline import trace_map_contours

        return self.cut_pieces(trace_map_contours(self.raster, self.params).pieces_m)

    def cut_pieces(self, pieces: list) -> list:
        """Contour pieces (as :attr:`contour_pieces_m`) without what the map cut from its floor
        (``wall_clip``, ``raised_floor``): the same cuts for any raster of the same floor, such
        as :func:`eval.score.phase_averaged_contour_error`'s shifted ones."""
        if self.wall_clip is None and self.raised_floor is None:
            return pieces
        from mapping.wall_clip import clip_pieces

        for region in (self.wall_clip, self.raised_floor):
            if region is not None:
                pieces = clip_pieces(pieces, region, self.params.contour.min_piece_area_m2)
        return pieces

    @property
    def wall_segments_m(self) -> list[np.ndarray]:
        """The 2D traces of the map's walls, each (2, 2) float64, metres, map frame."""
        return [p.segment_m for p in self.map_planes if p.segment_m is not None]
