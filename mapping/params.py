"""Parameters of the floor-mapping pipeline, named after the thesis steps they control.

Every class is a frozen dataclass checked in ``__post_init__``: a bad value raises ``ValueError``
naming the class, the field and the value. :class:`PipelineParams` bundles the others and
round-trips through plain dicts (``to_dict`` / ``from_dict``) and TOML files (``from_toml``).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

__all__ = [
    "EXPERIMENT_PARAMS",
    "RULE_PARAMS",
    "CommonPointsParams",
    "ContourParams",
    "DecimationParams",
    "FloorParams",
    "MapPlanesParams",
    "MergeParams",
    "PipelineParams",
    "RansacParams",
    "RaisedFloorParams",
    "RasterParams",
    "PoseParams",
    "RegionGrowingParams",
    "WallParams",
]

RasterFill = Literal["triangles", "points"]
RotationSource = Literal["odometry", "planes"]
PoseSource = Literal["odometry", "planes", "icp"]
LevellingFallback = Literal["manifest", "skip"]
CommonPolygon = Literal["contour_with_holes", "outer_contour"]
CommonTest = Literal["all_vertices", "centroid", "triangle", "floor"]
Direction = Literal["clockwise", "counterclockwise"]
FirstStep = Literal["N", "NE", "E", "SE", "S", "SW", "W", "NW"]
PixelToWorld = Literal["edges", "centre", "thesis"]
MappingMode = Literal["faithful", "fast"]


def _fail(cls: object, name: str, requirement: str, value: object) -> None:
    raise ValueError(f"{type(cls).__name__}.{name} must be {requirement}, got {value!r}")


def _check_positive(obj: object, name: str) -> None:
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value <= 0:
        _fail(obj, name, "a finite number > 0", value)


def _check_choice(obj: object, name: str, choices: tuple) -> None:
    value = getattr(obj, name)
    if value not in choices:
        _fail(obj, name, " or ".join(repr(c) for c in choices), value)


def _check_range(obj: object, name: str, low: float, high: float) -> None:
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not low <= value <= high:
        _fail(obj, name, f"a number in [{low:g}, {high:g}]", value)


def _check_int(obj: object, name: str, minimum: int) -> None:
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        _fail(obj, name, f"an integer >= {minimum}", value)


@dataclass(frozen=True)
class DecimationParams:
    """Triangle decimation of each frame's mesh (thesis 2.2, MatLab's ``reducepatch``).

    Parameters
    ----------
    target_faces : int
        Number of faces wanted after decimation. A mesh with no more faces is left unchanged.
    enabled : bool
        ``False`` skips decimation (every face of the frame goes on to RANSAC and region growing).
    """

    target_faces: int = 6000
    enabled: bool = True

    def __post_init__(self) -> None:
        _check_int(self, "target_faces", 4)
        if not isinstance(self.enabled, bool):
            _fail(self, "enabled", "a bool", self.enabled)


@dataclass(frozen=True)
class RansacParams:
    """RANSAC plane extraction (thesis 2.3.1 and 2.3.2).

    Parameters
    ----------
    distance_threshold_m : float, metres
        A point belongs to a plane's consensus set when its distance to the plane is below this.
    min_consensus_fraction : float in (0, 1]
        A plane is accepted ("considerably high" consensus, step 3) when its consensus set holds
        at least this fraction of the points of the whole frame.
    max_planes : int
        At most this many planes are extracted per frame (step 7's "predefined value").
    max_iterations : int
        Random three-point samples tried per plane (step 1).
    max_refits : int
        Least-squares refits on the consensus set (steps 4 and 5) before giving up on convergence.
    """

    distance_threshold_m: float = 0.015
    min_consensus_fraction: float = 0.12
    max_planes: int = 6
    max_iterations: int = 500
    max_refits: int = 20

    def __post_init__(self) -> None:
        _check_positive(self, "distance_threshold_m")
        _check_positive(self, "min_consensus_fraction")
        if self.min_consensus_fraction > 1:
            _fail(self, "min_consensus_fraction", "in (0, 1]", self.min_consensus_fraction)
        _check_int(self, "max_planes", 1)
        _check_int(self, "max_iterations", 1)
        _check_int(self, "max_refits", 1)


@dataclass(frozen=True)
class FloorParams:
    """Which plane is the floor (thesis 2.3.2) and how a frame is levelled (2.5).

    Parameters
    ----------
    max_tilt_deg : float, degrees
        A plane is a floor candidate when its normal (towards the sensor) is within this of the
        camera's up axis. 60 keeps real captures tilted 40-50 deg down; a wall then has its
        normal at least 90 - 50 = 40 deg *below* the up axis's horizon, so it never qualifies.
    parallel_tolerance_deg : float, degrees
        Among candidates within this of the best one, the lowest (largest ``D``) wins: a table
        top is parallel to the floor but higher.
    fallback : {"manifest", "skip"}
        With no floor plane, ``"manifest"`` levels the frame from its ``tilt_deg`` (and
        ``height_m``) in ``capture.json`` when present (real captures); otherwise, and with
        ``"skip"``, the frame is skipped.
    """

    max_tilt_deg: float = 60.0
    parallel_tolerance_deg: float = 5.0
    fallback: LevellingFallback = "manifest"

    def __post_init__(self) -> None:
        _check_range(self, "max_tilt_deg", 1.0, 89.0)
        _check_range(self, "parallel_tolerance_deg", 0.0, 89.0)
        _check_choice(self, "fallback", ("manifest", "skip"))


@dataclass(frozen=True)
class RegionGrowingParams:
    """Region growing over triangles seeded on the floor plane (thesis 2.4 and 2.4.1).

    Parameters
    ----------
    normal_threshold : float in (0, 1]
        A neighbouring face joins the region when ``1 - |cos|`` of the angle between its normal
        and the region's mean normal is below this (0.3 allows about 45.6 degrees).
    max_plane_distance_m : float, metres
        A face whose centroid is further than this from the floor plane is not floor (it keeps
        the region off raised surfaces that happen to be parallel or gently sloped).
    seed_box_m : float, metres
        The thesis's *value* (2.4.1): the seed point is a point of the floor's consensus set
        within this distance of the consensus mean along the plane's two dominant axes (cases
        1-3); the seed triangle is one holding it.
    noise_band : bool
        Issue 19, not in the thesis (``--rules thesis`` turns it off): a face whose three
        vertices lie within the Kinect's noise band of the floor plane joins the region even
        when its normal fails the thesis's test (beyond about 2 m, under Kinect noise, the
        normals of a third of the decimated floor faces are more than 45 degrees off while their
        vertices stay within a centimetre or two of the plane), and the floor's other patches
        of at least ``min_island_area_m2`` that lie in the band (the far floor split from the
        seed's by dropout at grazing incidence) join it too. Noise-free floor faces pass the
        thesis's test anyway, so it changes little there.
    band_base_m, band_per_m2 : float, metres and 1/metres
        The band at depth ``z`` (metres along the optical axis): ``band_base_m + band_per_m2 *
        z^2``, growing with the square of the depth as the Kinect's axial noise does (Nguyen et
        al. 2012); the defaults (3 mm + 4 mm/m^2: 7 mm at 1 m, 4 cm at 3 m) hold at least 90 %
        of the decimated floor vertices of a ``--noise kinect`` capture at 320x240 at every
        depth from 0.8 to 3.4 m (cluttered_office, frame 0), twice the 90th percentile beyond
        1.5 m, and stay below a 2 cm door sill out to 1.9 m.
    min_island_area_m2 : float, square metres
        Smallest separate patch of in-band faces added (0: none, only the seed's region).
    centroid_band_fraction : float
        With ``noise_band``, every face's centroid (the mean of three corners' noise) must
        also lie within this share of the band at its depth, tighter than
        ``max_plane_distance_m``: at 0.5 (4 mm at 1 m, 1 cm at 2 m, 2 cm at 3 m) a 2 cm door
        sill is no floor out to about 3 m (library scenes narrow_door and long_corridor at
        320x240 with Kinect noise: sill mapped as floor 0.08 -> 0.05 m^2 and 0.06 -> 0.03).
    centroid_reference_size_m : float, metres
        Issue 19 (0: off): a face larger than this (``sqrt(2 area)``) has its centroid held to
        ``centroid_band_fraction * size / reference`` of the band, up to the whole band
        (:func:`mapping.region_growing.centroid_fraction`): a coarse mesh's large floor faces
        are no longer cut off. Table 8 with ``--noise kinect``, 1000 faces at 5 cm, seeds
        0-2: boundary error 2.38 -> 1.61 cm (1.44 with the centroid test off); the library
        scenes at 6000 faces move by at most 0.003 m^2 of false floor (narrow door 0.032 ->
        0.033).
    refine_full_resolution : bool
        Issue 19, not in the thesis (``--rules thesis`` keeps it off): the floor grown on the
        decimated mesh is carried back to the frame's full-resolution mesh
        (:func:`mapping.region_growing.refine_to_full_resolution`): the full-resolution faces
        it covers, and those within ``refine_reach_m`` of it that pass the noise-band tests
        and the crease guard and connect to them, are the frame's floor. Decimation's large
        triangles at the floor's edges fail the region's tests, so without it the floor stops
        a decimated triangle short of walls and obstacles. On under floorbench's rules, off under
        the thesis's: on the five library scenes (320x240, Kinect noise, seeds 0-2, common
        points ``test = "floor"``) it raises IoU by 0.015 / 0.000 / 0.012 / 0.010 / 0.000
        (cluttered office, corridor, narrow door, T-junction, U-room; the T-junction to 0.954,
        the target's 0.95) and lowers the boundary error in four (6.32 / 0.97 / 7.05 / 5.93 /
        1.69 -> 5.48 / 0.97 / 6.96 / 5.61 / 1.63 cm), with false floor 0.052 / 0.041 / 0.036 /
        0.022 / 0.050 m^2 (0.052 / 0.039 / 0.033 / 0.027 / 0.050 without); noise-free exp1
        does not move, exp2 0.647 -> 0.644 cm; it costs about 0.35 s a frame at 640x480
        (``floorbench run exp2``: 12.7 -> 14.9 s).
    refine_reach_m : float, metres
        How far beyond the grown decimated floor (on the floor plane) the full-resolution
        floor may reach.
    refine_cell_m : float, metres
        Cell of the raster on the floor plane that tells which full-resolution faces the grown
        decimated floor covers.
    refine_min_island_area_m2 : float, square metres
        Smallest patch of full-resolution candidates not connected to the grown floor that is
        added (0: none).
    refine_raised_margin_m : float, metres
        No refined face has a corner within this distance (on the floor plane) of the foot of
        something standing on the floor: a full-resolution vertex above the noise band and at
        most ``refine_raised_max_height_m`` up (0: off). Depth noise pushes a wall's lowest
        points a centimetre or two behind it, within the band, so without it the refined
        floor reaches behind walls and obstacles where no wall plane clips it (a wall seen at
        a grazing angle, a box's face): library false floor 0.071 / 0.061 / 0.056 / 0.037 /
        0.088 m^2 without the margin, 0.052 / 0.040 / 0.035 / 0.022 / 0.049 with 2.5 cm
        (1.5 cm gives the same within 0.002).
    refine_raised_max_height_m : float, metres
        How high the margin's "standing" vertices may be (a table top's edge is not a foot).
    """

    normal_threshold: float = 0.3
    max_plane_distance_m: float = 0.05
    seed_box_m: float = 0.10
    noise_band: bool = True
    band_base_m: float = 0.003
    band_per_m2: float = 0.004
    min_island_area_m2: float = 0.01
    centroid_band_fraction: float = 0.5
    centroid_reference_size_m: float = 0.07
    refine_full_resolution: bool = True
    refine_reach_m: float = 0.15
    refine_cell_m: float = 0.01
    refine_min_island_area_m2: float = 0.0
    refine_raised_margin_m: float = 0.025
    refine_raised_max_height_m: float = 0.3

    def __post_init__(self) -> None:
        _check_positive(self, "normal_threshold")
        if self.normal_threshold > 1:
            _fail(self, "normal_threshold", "in (0, 1]", self.normal_threshold)
        _check_positive(self, "max_plane_distance_m")
        _check_positive(self, "seed_box_m")
        if not isinstance(self.noise_band, bool):
            _fail(self, "noise_band", "a bool", self.noise_band)
        _check_range(self, "band_base_m", 0.0, 1.0)
        _check_range(self, "band_per_m2", 0.0, 1.0)
        _check_range(self, "min_island_area_m2", 0.0, math.inf)
        _check_positive(self, "centroid_band_fraction")
        if not isinstance(self.refine_full_resolution, bool):
            _fail(self, "refine_full_resolution", "a bool", self.refine_full_resolution)
        _check_range(self, "refine_reach_m", 0.0, 10.0)
        _check_positive(self, "refine_cell_m")
        _check_range(self, "refine_min_island_area_m2", 0.0, math.inf)
        _check_range(self, "refine_raised_margin_m", 0.0, 1.0)
        _check_range(self, "centroid_reference_size_m", 0.0, 10.0)
        _check_positive(self, "refine_raised_max_height_m")


@dataclass(frozen=True)
class MergeParams:
    """Rotation between consecutive frames from matched wall normals (thesis 2.5).

    Parameters
    ----------
    wall_max_tilt_deg : float, degrees
        A levelled plane is a wall when its normal is within this of horizontal.
    match_gate_deg : float, degrees
        A wall of the new frame matches the previous frame's wall whose normal is nearest once
        the odometry's rotation is applied; matches further than this from the prediction are
        not the same wall.
    min_wall_fraction : float in (0, 1]
        Walls smaller than this share of their frame's largest wall are not matched.
    """

    wall_max_tilt_deg: float = 15.0
    match_gate_deg: float = 10.0
    min_wall_fraction: float = 0.05

    def __post_init__(self) -> None:
        _check_range(self, "wall_max_tilt_deg", 0.0, 89.0)
        _check_range(self, "match_gate_deg", 0.0, 180.0)
        _check_positive(self, "min_wall_fraction")
        if self.min_wall_fraction > 1:
            _fail(self, "min_wall_fraction", "in (0, 1]", self.min_wall_fraction)


@dataclass(frozen=True)
class WallParams:
    """Which vertical planes count as walls for the rotation and the pose (issue 19).

    A plane's inliers a little above the floor are binned along its horizontal direction; the
    longest run of occupied bins (gaps up to ``max_gap_m`` bridged) is its *extent*. A plane
    fitted to a pillar, or cutting across a corridor through a pillar and two wall strips, has
    a short run; a wall, a desk front or a cabinet front a long one.

    Parameters
    ----------
    min_extent_m : float, metres
        A vertical plane is a wall when its extent is at least this... Between a 0.3 m
        pillar's face (or the 0.15-0.25 m chord a plane picks up of a round one) and the
        0.4-0.45 m of a desk's or cabinet's front cut by the edge of the view: at 0.5 m those
        fronts, which the thesis's exp2 capture needs to fix the pose's second translation
        axis on frames 3-6, were dropped (boundary error 1.74 -> 3.10 cm with ``--pose icp``).
    min_points : int
        ... and at least this many of its (stored, subsampled) inliers lie in that run.
    min_anchor_extent_m : float, metres
        A step's wall matches are used (rotation and pose) only if one of them pairs two
        planes at least this long; shorter faces (``min_extent_m`` up to this) only join such
        a match, which their normals are checked against (``max_normal_residual_deg``). On the
        first pair of TUM fr3/cabinet the cabinet's 0.45 m face alone would set the rotation
        2.42 deg off where the odometry's step is 2.06 deg off.
    bin_m, max_gap_m : float, metres
        Bin width along the plane and the widest gap a run bridges.
    min_height_m : float, metres
        Inliers lower than this above the floor are not counted (the floor's strip along
        the plane's foot).
    max_normal_residual_deg : float, degrees
        The pose from planes drops the matched wall whose normal its rotation leaves further
        than this from its partner's, and estimates again (down to the odometry's step).
    trim_depth_m : float, metres
        Floor vertices less than this behind a wall, where the wall stands on the floor, are
        moved onto its plane (:func:`mapping.merge.trim_beyond_walls`); 0: off.
    trim_band_m : float, metres
        The wall stands on the floor at a place along it where its inliers reach below this
        height above the floor.
    clip_floor : bool
        Issue 19, not in the thesis (``--rules thesis`` turns it off): the map's floor polygon
        and contour pieces lose a strip ``clip_depth_m`` deep behind each used frame's walls,
        where the wall stands on the floor (:mod:`mapping.wall_clip`): the 5 cm pixels that
        straddle a wall keep about an eighth of a pixel beyond it; doorways stay open. The
        binary image is not changed.
    clip_depth_m : float, metres
        Depth of that strip, at least half a pixel (the straddle) and less than a wall is thick
        (the floor on its other side); it also starts this far in from each end of the wall's
        stretch on the floor (the last footing inliers may lie round a desk's corner).
    clip_band_m : float, metres
        A wall stands on the floor along the stretches of its inliers between ``min_height_m``
        and this height above it, ...
    clip_max_gap_m : float, metres
        ... gaps up to this bridged (a doorway is wider). Lower than ``trim_band_m``: a desk's
        modesty panel 0.3 m above the floor, with the floor seen under it, does not stand on
        the floor.
    """

    min_extent_m: float = 0.35
    min_points: int = 30
    min_anchor_extent_m: float = 0.5
    bin_m: float = 0.05
    max_gap_m: float = 0.1
    min_height_m: float = 0.05
    max_normal_residual_deg: float = 2.0
    trim_depth_m: float = 0.1
    trim_band_m: float = 0.3
    clip_floor: bool = True
    clip_depth_m: float = 0.05
    clip_band_m: float = 0.15
    clip_max_gap_m: float = 0.3

    def __post_init__(self) -> None:
        _check_range(self, "min_extent_m", 0.0, math.inf)
        _check_int(self, "min_points", 0)
        _check_range(self, "min_anchor_extent_m", 0.0, math.inf)
        _check_positive(self, "bin_m")
        _check_range(self, "max_gap_m", 0.0, math.inf)
        _check_range(self, "min_height_m", 0.0, math.inf)
        _check_positive(self, "max_normal_residual_deg")
        _check_range(self, "trim_depth_m", 0.0, math.inf)
        _check_positive(self, "trim_band_m")
        if not isinstance(self.clip_floor, bool):
            _fail(self, "clip_floor", "a bool", self.clip_floor)
        _check_positive(self, "clip_depth_m")
        _check_positive(self, "clip_band_m")
        _check_positive(self, "clip_max_gap_m")


@dataclass(frozen=True)
class PoseParams:
    """The pose between consecutive frames from their planes (thesis ch. 4's future work).

    Used when ``PipelineParams.pose_source`` is ``"planes"`` or ``"icp"`` (see
    :mod:`mapping.pose`).

    Parameters
    ----------
    min_angle_deg : float, degrees
        Plane normals closer than this to parallel fix no further rotation axis or translation
        component (two walls 10 deg apart leave the translation along them to the odometry).
    icp_iterations : int
        Point-to-plane ICP iterations (``pose_source="icp"``).
    icp_max_distance_m : float, metres
        Pairs further apart are not the same surface.
    icp_trim_fraction : float in (0, 1]
        Share of the nearest pairs kept each iteration (the frames overlap only in part).
    icp_max_points : int
        Floor and wall points per frame given to ICP (evenly subsampled).
    extra_planes : int
        Planes smaller than the thesis's RANSAC keeps looked for among the points of none of
        its planes, for the pose only (a side wall seen at an angle, the side of a desk: the
        thesis's planes in a corridor-like view are all parallel and leave the translation
        along them open).
    extra_plane_fraction : float in (0, 1]
        Share of the frame's points such a plane needs.
    extra_sample_points : int
        Those planes are looked for in an even subsample of this many points of the
        full-resolution frame.
    match_gate_deg : float, degrees
        A plane of the new frame matches the previous frame's plane whose normal is nearest
        once the odometry's rotation is applied, within this.
    match_offset_gate_m : float, metres
        ... and whose offset, both planes put into the map frame by the previous pose and the
        odometry's step, is within this (a parallel plane further away is another surface).
    heading_tolerance_deg : float, degrees
        Each matched wall pair gives its own heading change (the thesis's angle between the
        normals); pairs more than this from the best-supported pair's (the largest consensus
        sets, the thesis's own match among them) are dropped before the pose is estimated
        (issue 19: a 0.55 m face 2.8 deg off a 1.9 m wall pulled a T-junction step 1.4 deg off).
    icp_free_heading : bool
        Let ICP turn the heading where the floor and a wall did not fix it. Off by default: on
        the points of the floor and a few short faces ICP's heading was up to 1.8 deg worse
        than the odometry's step on 8 of 15 library runs (issue 19).
    rotation_extra_planes : bool
        With ``rotation_source="planes"`` (and ``pose_source="odometry"``): where the thesis's
        planes match no wall, look for the pose-only planes (``extra_planes``) and match the
        walls among them as the plane pose does; the best-supported agreeing pair's angle sets
        the heading (``rotation_from="pose_planes"``), else the odometry's step is chained. Off
        by default: the thesis's experiments keep their rotations (issue 19: the T-junction's
        side walls fall below the thesis's 12 % consensus).
    map_walls : bool
        A step whose heading the previous used frame's walls do not fix (none matched, or with
        a pose from planes none left to fix the rotation) takes it from the most recent earlier
        used frame that shares a wall with it, matched the same way with the frame predicted
        by the previous estimate and the odometry's step (``rotation_from="map_walls"``,
        ``FrameResult.pose["anchor"]``; issue 19: a frame that sees only a wall seen two or
        more frames before). On under floorbench rules, off under ``--rules thesis``.
    share_closure : bool
        With ``map_walls``: the headings of the used frames so far are solved by least squares
        over the chain each time a frame's walls link it to an earlier frame beyond the
        previous one (:mod:`mapping.heading_chain`): the odometry's steps where the walls of
        the step's two frames fix none (``odometry_heading_sigma_deg``), the walls' heading
        changes, between consecutive frames and across the chain (``wall_heading_sigma_deg``);
        the frames turn (with a pose from planes, and move) to the solved headings
        (``pose["closure"]``) and their common points are removed where they then lie.
        Replaces last round's equal shares per closure (the last closure through a step won).
    odometry_heading_sigma_deg : float, degrees
        The odometry's heading error per capture step (independent from step to step, as
        ``--odometry-noise``'s 2 deg), a link over skipped frames ``sqrt(steps)`` times it.
    wall_heading_sigma_deg : float, degrees
        The heading error of a heading change the floor and a wall fix (the normals of one
        wall seen in two frames; a quarter of ``heading_tolerance_deg``, the widest two walls
        may disagree by and both be kept).
    chain_links : {"loops", "all"}
        Which earlier frames sharing a wall link a frame across the chain: ``"loops"`` only
        those beyond the latest step whose heading change was the odometry's, ``"all"`` every
        one. A link across a chain of steps the walls fixed differences the same wall normals
        the steps do (its error is theirs, not independent) and only weights them again; and
        the farther apart the frames, the noisier (library runs: rms link error 0.12 deg two
        frames back, 0.27 six or more); across an odometry step it brings what the chain
        lacks. ``"all"`` on the library's 15 runs: mean boundary 6.72 cm against 6.96, pair
        test 13 of 15 against 14 (issue 19).
    chain_translations : bool
        With a pose from planes (``pose_source`` planes or icp) and ``share_closure``: after
        the headings, the used frames' translations are solved the same way, the odometry's
        step in the directions no wall of a step fixes (``odometry_translation_sigma_m``) and
        the directions walls fix, between consecutive frames and across the chain
        (``wall_offset_sigma_m``); off, each frame's step turns with the frame it starts from.
    odometry_translation_sigma_m : float, metres
        The odometry's translation error per capture step and axis (``--odometry-noise``'s
        5 cm).
    wall_offset_sigma_m : float, metres
        The error of a step's length across a wall both frames see (the two planes' offsets).
    link_gate_sigma : float
        A link across the chain further from what the links before it say than this many of
        its standard deviations is left out of the solve (``pose["heading_links"][k]["used"]``
        false): its walls are not the same surface.
    rotation_map_walls : bool
        Let ``map_walls`` (and so ``share_closure``) act with ``rotation_source="planes"`` and
        the odometry's translation too. Off: on the same 15 library runs it made
        ``--rotation planes`` worse on the pair test (no pair more than 0.3 deg worse than the
        odometry: 15 -> 11 of 15 with last round's equal shares, 13 without sharing; with the
        chain's least squares 15 -> 12, though the worst pair is then below the odometry's on
        15 of 15 against 13 and the boundary error no worse on 15 against 13, mean 11.91 ->
        11.11 cm: the loops' misfit goes to steps the odometry happened to get right, U-room
        seed 0 frame 14 -> 15 0.09 -> -1.23 deg, seed 2 0.28 -> 1.01), so that path keeps
        chaining the odometry's step where the previous frame's walls match none.
    """

    min_angle_deg: float = 20.0
    icp_iterations: int = 15
    icp_max_distance_m: float = 0.10
    icp_trim_fraction: float = 0.8
    icp_max_points: int = 4000
    extra_planes: int = 4
    extra_plane_fraction: float = 0.02
    extra_sample_points: int = 20000
    match_gate_deg: float = 10.0
    match_offset_gate_m: float = 0.25
    heading_tolerance_deg: float = 1.0
    icp_free_heading: bool = False
    rotation_extra_planes: bool = False
    map_walls: bool = True
    share_closure: bool = True
    rotation_map_walls: bool = False
    odometry_heading_sigma_deg: float = 2.0
    wall_heading_sigma_deg: float = 0.25
    link_gate_sigma: float = 3.0
    chain_links: str = "loops"
    chain_translations: bool = True
    odometry_translation_sigma_m: float = 0.05
    wall_offset_sigma_m: float = 0.02

    def __post_init__(self) -> None:
        _check_range(self, "min_angle_deg", 1.0, 89.0)
        _check_int(self, "icp_iterations", 1)
        _check_positive(self, "icp_max_distance_m")
        _check_positive(self, "icp_trim_fraction")
        if self.icp_trim_fraction > 1:
            _fail(self, "icp_trim_fraction", "in (0, 1]", self.icp_trim_fraction)
        _check_int(self, "icp_max_points", 10)
        _check_int(self, "extra_planes", 0)
        _check_positive(self, "extra_plane_fraction")
        if self.extra_plane_fraction > 1:
            _fail(self, "extra_plane_fraction", "in (0, 1]", self.extra_plane_fraction)
        _check_int(self, "extra_sample_points", 100)
        _check_range(self, "match_gate_deg", 0.0, 180.0)
        _check_positive(self, "match_offset_gate_m")
        _check_positive(self, "heading_tolerance_deg")
        if not isinstance(self.icp_free_heading, bool):
            _fail(self, "icp_free_heading", "a bool", self.icp_free_heading)
        if not isinstance(self.rotation_extra_planes, bool):
            _fail(self, "rotation_extra_planes", "a bool", self.rotation_extra_planes)
        if not isinstance(self.map_walls, bool):
            _fail(self, "map_walls", "a bool", self.map_walls)
        if not isinstance(self.share_closure, bool):
            _fail(self, "share_closure", "a bool", self.share_closure)
        _check_positive(self, "odometry_heading_sigma_deg")
        _check_positive(self, "wall_heading_sigma_deg")
        _check_positive(self, "link_gate_sigma")
        _check_choice(self, "chain_links", ("all", "loops"))
        if not isinstance(self.chain_translations, bool):
            _fail(self, "chain_translations", "a bool", self.chain_translations)
        _check_positive(self, "odometry_translation_sigma_m")
        _check_positive(self, "wall_offset_sigma_m")
        if not isinstance(self.rotation_map_walls, bool):
            _fail(self, "rotation_map_walls", "a bool", self.rotation_map_walls)


@dataclass(frozen=True)
class MapPlanesParams:
    """Merging the planes of all frames into the map's planes (thesis ch. 4's future work).

    Two planes (in the common map frame) are the same surface when their normals are within
    ``angle_deg`` and their offsets within ``offset_m``; they become one map plane whose extent
    covers both.

    Parameters
    ----------
    angle_deg : float, degrees
    offset_m : float, metres
    max_points_per_plane : int
        Points of each frame's plane kept for the extents (evenly subsampled).
    """

    angle_deg: float = 5.0
    offset_m: float = 0.05
    max_points_per_plane: int = 500

    def __post_init__(self) -> None:
        _check_range(self, "angle_deg", 0.0, 90.0)
        _check_positive(self, "offset_m")
        _check_int(self, "max_points_per_plane", 2)


@dataclass(frozen=True)
class CommonPointsParams:
    """Removal of common points between frames (thesis 2.8, MATLAB's ``inpolygon``).

    Parameters
    ----------
    enabled : bool
        Drop the floor of each new frame that lies inside the contour of the frames before it
        (the contour is recomputed after every frame, the thesis's steps 1-4).
    polygon : {"contour_with_holes", "outer_contour"}
        The polygon tested: the traced contour with its holes as interiors (default: floor a
        new frame sees inside an earlier frame's hole is kept) or the outer contour alone (the
        thesis's literal reading, which can lose such floor).
    test : {"all_vertices", "centroid", "triangle", "floor"}
        A floor triangle is dropped when all three vertices (``--rules thesis``: the thesis
        works on points, and a triangle is gone when its points are) or its centroid are
        inside, or
        (``"triangle"``, not the thesis's) when the whole triangle is: a triangle over a hole of
        the floor before that is smaller than itself is then kept and fills it. ``"floor"``
        (default, issue 19, not the thesis's; ``polygon`` is then unused) tests no contour: a
        triangle is dropped when the union of the floor triangles kept before covers it
        (:mod:`mapping.common_points`), so the kept floor's union, and with it the map's
        raster (centre rule), contour and score, is that of ``enabled = false``. With
        ``raster.fill = "points"`` the raster holds vertices, which a covered triangle would
        take away, so ``"floor"`` then removes by ``"all_vertices"``.
    """

    enabled: bool = True
    polygon: CommonPolygon = "contour_with_holes"
    test: CommonTest = "floor"

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            _fail(self, "enabled", "a bool", self.enabled)
        _check_choice(self, "polygon", ("contour_with_holes", "outer_contour"))
        _check_choice(self, "test", ("all_vertices", "centroid", "triangle", "floor"))


@dataclass(frozen=True)
class RasterParams:
    """Embedding the merged floor in a binary image (thesis 2.6).

    Parameters
    ----------
    pixel_size_m : float, metres
        Side of one square pixel.
    fill : {"triangles", "points"}
        ``"triangles"`` marks every pixel whose centre lies in a floor triangle; ``"points"``
        marks the pixels holding a floor vertex, as the thesis does.
    min_coverage : float in [0, 1]
        Issue 19, ``"triangles"`` fill of the faithful mode only: above 0 a pixel is floor when
        the floor triangles cover at least this share of it (``mapping.contour.rasterise``)
        instead of when its centre lies in one. 0 (default) is the centre rule; 0.75 keeps
        most pixels that straddle a wall out of the floor (false floor along an edge 1/32 of a
        pixel per pixel of edge instead of 1/8) at the price of 9/32 of a pixel of floor along
        every edge, wall or not.
    """

    pixel_size_m: float = 0.05
    fill: RasterFill = "triangles"
    min_coverage: float = 0.0

    def __post_init__(self) -> None:
        _check_positive(self, "pixel_size_m")
        if self.fill not in ("triangles", "points"):
            _fail(self, "fill", "'triangles' or 'points'", self.fill)
        _check_range(self, "min_coverage", 0.0, 1.0)


@dataclass(frozen=True)
class ContourParams:
    """Tracing the binary image's contour, as MATLAB's ``bwtraceboundary`` (thesis 2.6).

    Parameters
    ----------
    connectivity : {4, 8}
        Neighbourhood of the Moore tracer.
    first_step : {"N", "NE", "E", "SE", "S", "SW", "W", "NW"}
        ``fstep``: the first neighbour examined from the start pixel (the top row's leftmost
        floor pixel of the largest component, so ``"W"`` is background, as in MATLAB's
        examples).
    direction : {"clockwise", "counterclockwise"}
        Tracing direction on the image (row 0 at the top, which is the map's max y, so it is
        the direction in the map too). The ring is returned counter-clockwise either way.
    pixel_to_world : {"edges", "centre", "thesis"}
        The traced region back to metres: ``"edges"`` (default), along the outer edges of its
        pixels (the boundary of their union: the floor's edge on average, since a pixel is
        floor when its centre is); ``"centre"``, the boundary pixels' centres,
        ``x = x_min + (j + 1/2) p``, ``y = y_max - (i + 1/2) p``, half a pixel inside the
        floor; or the thesis's ``x = min(x) + p j``, ``y = max(y) - p i`` with its 1-based
        ``i, j``, the pixel's corner at (max x, min y).
    min_hole_pixels : int
        Holes of fewer pixels are not traced.
    subpixel : bool
        Also compute ``contour_subpixel_m``: marching squares at 0.5 on a floor-coverage
        raster (the floor rasterised at ``pixel / subpixel_supersample``, block-averaged).
    subpixel_supersample : int
    min_piece_area_m2 : float, square metres
        Every floor region at least this large is a piece of the map's contour
        (``contour_pieces_m`` of ``map.json``, all scored); the largest always is.
    """

    connectivity: int = 8
    first_step: FirstStep = "W"
    direction: Direction = "counterclockwise"
    pixel_to_world: PixelToWorld = "edges"
    min_hole_pixels: int = 1
    subpixel: bool = True
    subpixel_supersample: int = 5
    min_piece_area_m2: float = 0.05

    def __post_init__(self) -> None:
        _check_choice(self, "connectivity", (4, 8))
        _check_choice(self, "first_step", ("N", "NE", "E", "SE", "S", "SW", "W", "NW"))
        _check_choice(self, "direction", ("clockwise", "counterclockwise"))
        _check_choice(self, "pixel_to_world", ("edges", "centre", "thesis"))
        _check_int(self, "min_hole_pixels", 1)
        if not isinstance(self.subpixel, bool):
            _fail(self, "subpixel", "a bool", self.subpixel)
        _check_int(self, "subpixel_supersample", 1)
        _check_range(self, "min_piece_area_m2", 0.0, math.inf)


@dataclass(frozen=True)
class RaisedFloorParams:
    """Floor that a nearer frame saw raised, taken out of the merged map (issue 19, not in the
    thesis; :mod:`mapping.raised_floor`).

    Parameters
    ----------
    enabled : bool
        On under floorbench rules, off under ``--rules thesis``: the map's floor polygon and
        contour pieces lose each frame's raised patches (less the floor a surer frame saw).
    min_height_m, max_height_m : float, metres
        A vertex counts as raised between these heights above its frame's floor: above the
        floor's noise, below what hangs over floor (a table top, a shelf's lowest board).
    vertex_band_fraction : float
        ... and at least this share of region growing's noise band at its range
        (``RegionGrowingParams.band_base_m``, ``band_per_m2``; the share the band keeps a
        floor face's centroid within, ``centroid_band_fraction``).
    band_factor : float
        A connected patch of raised faces is evidence when its corners' mean height is at least
        this many times their mean band (the band is about 2.5 times a single reading's noise,
        so the mean of a patch's 20-40 corners is known to a few millimetres): a 2 cm sill seen
        from 2 m (band 2 cm) lies at 0.75-0.9. Library scenes, 15 runs at 320x240 with Kinect
        noise: 0.8 finds long_corridor's sill in one seed of three, 0.7 in all; 0.6 cuts no
        more true floor than 0.7 (IoU lower on no run).
    max_tilt_deg : float, degrees
        A raised face counts only when level, its normal within this of vertical (a sill's or
        a step's top; not a wall's foot or a box's face, whose points the depth noise pushes
        over the floor in front of them).
    min_patch_area_m2 : float, square metres
        Smallest edge-connected patch of raised faces (3D area) taken as evidence.
    buffer_m : float, metres
        The patch's footprint on the floor grown by this (its vertical faces have none).
    """

    enabled: bool = True
    min_height_m: float = 0.01
    max_height_m: float = 0.10
    vertex_band_fraction: float = 0.5
    band_factor: float = 0.7
    max_tilt_deg: float = 30.0
    min_patch_area_m2: float = 0.002
    buffer_m: float = 0.005

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            _fail(self, "enabled", "a bool", self.enabled)
        _check_positive(self, "min_height_m")
        _check_positive(self, "max_height_m")
        if self.max_height_m <= self.min_height_m:
            _fail(self, "max_height_m", f"above min_height_m ({self.min_height_m:g})",
                  self.max_height_m)
        _check_positive(self, "vertex_band_fraction")
        _check_positive(self, "band_factor")
        _check_range(self, "max_tilt_deg", 0.0, 90.0)
        _check_range(self, "min_patch_area_m2", 0.0, math.inf)
        _check_range(self, "buffer_m", 0.0, 1.0)


@dataclass(frozen=True)
class PipelineParams:
    """Everything :func:`mapping.pipeline.map_capture` needs besides the capture.

    Parameters
    ----------
    decimation, ransac, floor, region_growing, merge, common_points, raster, contour
        Parameters of the thesis steps 2.2, 2.3, 2.3.2, 2.4, 2.5, 2.8 and 2.6.
    rotation_source : {"odometry", "planes"}
        Where each frame's rotation about z comes from (thesis 2.5): the odometry, or the
        previous frame's rotation plus the angle between matching walls of the two frames.
        Only with ``pose_source="odometry"``.
    seed : int
        Seed of RANSAC's random sampling; frame ``k`` uses ``np.random.default_rng([seed, k])``.
    pose_source : {"odometry", "planes", "icp"}
        Where each frame's rotation *and* translation come from: the odometry (translation;
        rotation by ``rotation_source``), the planes matched with the previous frame (floor
        and walls; :mod:`mapping.pose`, the odometry for what they leave open), or those
        refined by point-to-plane ICP on the floor and wall points.
    pose, map_planes
        Parameters of the plane-based pose and of merging planes across frames.
    walls : WallParams
        Which vertical planes are walls for the rotation and the pose.
    raised_floor : RaisedFloorParams
        The floor a nearer frame saw raised, cut from the map (issue 19).
    mode : {"faithful", "fast"}
        :func:`mapping.pipeline.map_capture` runs the thesis's pipeline, or the fast mode
        (:func:`mapping.fast.map_capture_fast`, odometry rotation only: with ``"fast"``,
        ``rotation_source`` and ``pose_source`` must be ``"odometry"``).
    """

    decimation: DecimationParams = field(default_factory=DecimationParams)
    ransac: RansacParams = field(default_factory=RansacParams)
    region_growing: RegionGrowingParams = field(default_factory=RegionGrowingParams)
    raster: RasterParams = field(default_factory=RasterParams)
    rotation_source: RotationSource = "odometry"
    seed: int = 0
    floor: FloorParams = field(default_factory=FloorParams)
    merge: MergeParams = field(default_factory=MergeParams)
    common_points: CommonPointsParams = field(default_factory=CommonPointsParams)
    contour: ContourParams = field(default_factory=ContourParams)
    pose_source: PoseSource = "odometry"
    pose: PoseParams = field(default_factory=PoseParams)
    map_planes: MapPlanesParams = field(default_factory=MapPlanesParams)
    mode: MappingMode = "faithful"
    walls: WallParams = field(default_factory=WallParams)
    raised_floor: RaisedFloorParams = field(default_factory=RaisedFloorParams)

    _SECTIONS = {"decimation": DecimationParams, "ransac": RansacParams,
                 "region_growing": RegionGrowingParams, "raster": RasterParams,
                 "floor": FloorParams, "merge": MergeParams,
                 "common_points": CommonPointsParams, "contour": ContourParams,
                 "pose": PoseParams, "map_planes": MapPlanesParams, "walls": WallParams,
                 "raised_floor": RaisedFloorParams}

    def __post_init__(self) -> None:
        for name, cls in self._SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                _fail(self, name, f"a {cls.__name__}", getattr(self, name))
        if self.rotation_source not in ("odometry", "planes"):
            _fail(self, "rotation_source", "'odometry' or 'planes'", self.rotation_source)
        _check_choice(self, "pose_source", ("odometry", "planes", "icp"))
        _check_int(self, "seed", 0)
        _check_choice(self, "mode", ("faithful", "fast"))
        if self.mode == "fast" and (self.rotation_source, self.pose_source) != ("odometry",
                                                                               "odometry"):
            raise ValueError("PipelineParams: mode='fast' finds no walls and takes the rotation "
                             "and translation from the odometry; rotation_source="
                             f"{self.rotation_source!r} / pose_source={self.pose_source!r} need "
                             "mode='faithful'")

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (JSON/TOML ready)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, where: str | None = None) -> PipelineParams:
        """Build from a (possibly partial) nested dict; missing fields take their defaults.

        Parameters
        ----------
        data : dict
        where : str, optional
            Prefixed to error messages (the file the values came from).

        Raises
        ------
        ValueError
            For an unknown key or a bad value; the message names it.
        """
        if where is not None:
            try:
                return cls.from_dict(data)
            except (ValueError, TypeError) as exc:
                raise ValueError(f"{where}: {exc}") from exc
        if not isinstance(data, dict):
            raise ValueError(f"PipelineParams data must be a dict, got {type(data).__name__}")
        top_fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - top_fields)
        if unknown:
            raise ValueError(f"PipelineParams: unknown key {unknown[0]!r}")
        kwargs: dict[str, Any] = {}
        for name, value in data.items():
            section = cls._SECTIONS.get(name)
            if section is None:
                kwargs[name] = value
                continue
            if not isinstance(value, dict):
                raise ValueError(f"PipelineParams.{name} must be a dict, got {value!r}")
            known = {f.name for f in dataclasses.fields(section)}
            bad = sorted(set(value) - known)
            if bad:
                raise ValueError(f"PipelineParams.{name}: unknown key {bad[0]!r}")
            kwargs[name] = section(**value)
        return cls(**kwargs)

    @classmethod
    def from_toml(cls, path: str | Path, base: dict[str, Any] | None = None
                  ) -> PipelineParams:
        """Read a TOML file with optional tables ``[decimation]``, ``[ransac]``, ... .

        Parameters
        ----------
        path : str or Path
        base : dict, optional
            Values (``from_dict`` layout) the file's values override, e.g. an experiment's.

        Raises
        ------
        ValueError
            ``"<path>: <what is wrong>"`` for an unreadable file, bad TOML, an unknown key or a
            bad value.
        """
        return cls.from_dict(merge_params_dicts(base or {}, read_params_toml(path)),
                             where=str(path))

    @classmethod
    def for_experiment(cls, name: str) -> PipelineParams:
        """The thesis's settings for ``"exp1"`` (3.1) or ``"exp2"`` (3.2)."""
        if name not in EXPERIMENT_PARAMS:
            raise ValueError(f"name must be one of {', '.join(EXPERIMENT_PARAMS)}, got {name!r}")
        return cls.from_dict(EXPERIMENT_PARAMS[name])


def read_params_toml(path: str | Path) -> dict[str, Any]:
    """The raw dict of a parameters TOML file; ValueError ``"<path>: ..."`` when unreadable."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"{path}: cannot read parameters: {exc}") from exc


def merge_params_dicts(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``override`` one level deep (sections merge key by key)."""
    merged = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key].update(value)
        else:
            merged[key] = value
    return merged


#: Rule sets (``--rules``), as overrides in ``from_dict`` layout. ``"floorbench"`` is this
#: benchmark's defaults: a pixel is floor when its centre lies in a floor triangle and the
#: traced region goes back to metres along its pixels' outer edges. ``"thesis"`` is the
#: thesis's own rules (2.6): a pixel is floor when it holds a floor point, the traced boundary
#: pixels go back to metres as ``x = min(x) + p j``, ``y = max(y) - p i`` (1-based), and there is
#: no sub-pixel contour; it is scored on its outer contour only (``eval.score``). Region growing
#: is the thesis's normal test alone (no ``noise_band``, issue 19) under ``"thesis"``.
RULE_PARAMS: dict[str, dict[str, Any]] = {
    "floorbench": {"raster": {"fill": "triangles"},
                   "contour": {"pixel_to_world": "edges", "subpixel": True},
                   "region_growing": {"noise_band": True, "refine_full_resolution": True},
                   "walls": {"clip_floor": True},
                   "raised_floor": {"enabled": True}, "pose": {"map_walls": True},
                   "common_points": {"test": "floor"}},
    "thesis": {"raster": {"fill": "points"},
               "contour": {"pixel_to_world": "thesis", "subpixel": False},
               "region_growing": {"noise_band": False, "refine_full_resolution": False},
               "walls": {"clip_floor": False}, "raised_floor": {"enabled": False},
               "pose": {"map_walls": False}, "common_points": {"test": "all_vertices"}},
}

#: The thesis's settings per experiment (chapter 3): 6000 faces in both (3.1.1, 3.2.1);
#: RANSAC 0.8 cm / 20 % (exp1) and 1.5 cm / 12 % (exp2); normal threshold 0.3; pixels of
#: 2.5 cm (exp1) and 5 cm (exp2).
EXPERIMENT_PARAMS: dict[str, dict[str, Any]] = {
    "exp1": {"decimation": {"target_faces": 6000},
             "ransac": {"distance_threshold_m": 0.008, "min_consensus_fraction": 0.20},
             "region_growing": {"normal_threshold": 0.3},
             "raster": {"pixel_size_m": 0.025}},
    "exp2": {"decimation": {"target_faces": 6000},
             "ransac": {"distance_threshold_m": 0.015, "min_consensus_fraction": 0.12},
             "region_growing": {"normal_threshold": 0.3},
             "raster": {"pixel_size_m": 0.05}},
}
