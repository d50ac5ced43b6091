"""Scoring a mapped floor against exact ground truth.

Pure computation on arrays and shapely geometries: no file I/O, no plotting, no CLI. Every metric
leaves its inputs unchanged. :func:`score_map` bundles them into one :class:`MapScore`, which is
what ``metrics.json`` holds.

All geometries here are in the world frame, metres; errors are reported in centimetres because
the thesis reports them so (Table 8).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
import shapely
from scipy import ndimage
from shapely.geometry import LineString
from shapely.geometry.base import BaseGeometry

__all__ = [
    "THESIS_GT_PIXEL_SIZE_M",
    "MapScore",
    "area_scores",
    "contour_error_cm",
    "contour_error_exact_cm",
    "coverage",
    "map_to_world",
    "rotation_errors_deg",
    "score_map",
    "summarise_scores",
    "world_to_map",
]

#: Pixel size of the rasterised ground-truth contour in the thesis (2.7: "3cm pixel size").
THESIS_GT_PIXEL_SIZE_M = 0.03


def map_to_world(xy_map: np.ndarray, first_pose: dict) -> np.ndarray:
    """Bring map-frame points into the world frame.

    The common map frame (thesis 2.5, DESIGN.md) has its origin at the first sensor, its -x along
    that sensor's forward and its -y along its left.

    Parameters
    ----------
    xy_map : (n, 2) float, metres
    first_pose : dict
        The first frame's ``true_pose`` from ``capture.json`` (keys ``x``, ``y``, ``yaw_deg``).

    Returns
    -------
    xy_world : (n, 2) float, metres
    """
    xy_map = np.asarray(xy_map, dtype=float).reshape(-1, 2)
    yaw = math.radians(float(first_pose["yaw_deg"]))
    forward = np.array([math.cos(yaw), math.sin(yaw)])
    left = np.array([-math.sin(yaw), math.cos(yaw)])
    origin = np.array([float(first_pose["x"]), float(first_pose["y"])])
    return origin - xy_map[:, :1] * forward - xy_map[:, 1:2] * left


def world_to_map(xy_world: np.ndarray, first_pose: dict) -> np.ndarray:
    """Bring world-frame points into the map frame (the inverse of :func:`map_to_world`).

    Parameters
    ----------
    xy_world : (n, 2) float, metres
    first_pose : dict
        The first frame's ``true_pose`` (keys ``x``, ``y``, ``yaw_deg``).

    Returns
    -------
    xy_map : (n, 2) float, metres
    """
    xy_world = np.asarray(xy_world, dtype=float).reshape(-1, 2)
    yaw = math.radians(float(first_pose["yaw_deg"]))
    forward = np.array([math.cos(yaw), math.sin(yaw)])
    left = np.array([-math.sin(yaw), math.cos(yaw)])
    relative = xy_world - np.array([float(first_pose["x"]), float(first_pose["y"])])
    return np.column_stack([-(relative @ forward), -(relative @ left)])


def _densify(contour_xy: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points every ``spacing_m`` (or closer) along a closed contour, (n, 2)."""
    contour_xy = np.asarray(contour_xy, dtype=float)
    ring = LineString(np.vstack([contour_xy, contour_xy[:1]]))
    dense = shapely.segmentize(ring, max_segment_length=spacing_m)
    return np.asarray(dense.coords)[:-1]


def _check_contour(contour_xy: np.ndarray) -> np.ndarray:
    contour_xy = np.asarray(contour_xy, dtype=float)
    if contour_xy.ndim != 2 or contour_xy.shape[1] != 2 or len(contour_xy) < 3:
        raise ValueError(f"contour_xy must be (n >= 3, 2), got shape {contour_xy.shape}")
    if not np.all(np.isfinite(contour_xy)):
        raise ValueError("contour_xy holds non-finite coordinates")
    return contour_xy


def _outer_boundary(truth: BaseGeometry) -> BaseGeometry:
    """The exterior rings of ``truth``'s polygons (the output contour is an outer contour only)."""
    if truth.is_empty:
        raise ValueError("truth is an empty geometry")
    polygons = [g for g in shapely.get_parts(shapely.make_valid(truth))
                if g.geom_type == "Polygon" and not g.is_empty]
    if not polygons:
        raise ValueError(f"truth must be a Polygon or MultiPolygon, got {truth.geom_type}")
    return shapely.union_all([shapely.get_exterior_ring(g) for g in polygons])


def contour_error_cm(contour_xy: np.ndarray, truth: BaseGeometry, *,
                     gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M) -> float:
    """The thesis's contour error (2.7): distance transform of the rasterised true contour.

    As the thesis does it: the true contour (the exterior boundary of ``truth``) is embedded in a
    binary image of ``gt_pixel_size_m`` pixels; MATLAB's ``bwdist`` (here
    ``scipy.ndimage.distance_transform_edt``) gives every pixel its distance, in pixels, to the
    nearest true-contour pixel; the output contour is drawn into the same pixel grid (the
    thesis's ``imresize`` of the output contour image to the true image's size), and the mean of
    the distance image over the output contour's pixels, each pixel counted once, times the
    pixel size is the error.

    Parameters
    ----------
    contour_xy : (n, 2) float, metres
        The output contour, world frame, closed implicitly (a repeated last point is harmless).
    truth : shapely Polygon or MultiPolygon
        The true floor region, world frame; only its exterior rings are the true contour.
    gt_pixel_size_m : float
        Pixel of the true contour image, metres; 3 cm in the thesis.

    Returns
    -------
    float
        Mean error, centimetres.
    """
    contour_xy = _check_contour(contour_xy)
    if not (isinstance(gt_pixel_size_m, (int, float)) and math.isfinite(gt_pixel_size_m)
            and gt_pixel_size_m > 0):
        raise ValueError(f"gt_pixel_size_m must be a finite number > 0, got {gt_pixel_size_m!r}")
    boundary = _outer_boundary(truth)
    # a quarter pixel between samples leaves no gap in a drawn line
    samples = _densify(contour_xy, gt_pixel_size_m / 4.0)
    truth_pts = np.asarray(shapely.get_coordinates(
        shapely.segmentize(boundary, max_segment_length=gt_pixel_size_m / 4.0)))
    lo = np.minimum(samples.min(axis=0), truth_pts.min(axis=0)) - 2 * gt_pixel_size_m
    hi = np.maximum(samples.max(axis=0), truth_pts.max(axis=0)) + 2 * gt_pixel_size_m
    n_cols, n_rows = np.ceil((hi - lo) / gt_pixel_size_m).astype(int) + 1

    def to_pixel(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        col = np.floor((xy[:, 0] - lo[0]) / gt_pixel_size_m).astype(int)
        row = np.floor((hi[1] - xy[:, 1]) / gt_pixel_size_m).astype(int)
        return np.clip(row, 0, n_rows - 1), np.clip(col, 0, n_cols - 1)

    true_contour = np.zeros((n_rows, n_cols), dtype=bool)
    true_contour[to_pixel(truth_pts)] = True
    output_contour = np.zeros_like(true_contour)
    output_contour[to_pixel(samples)] = True
    distance_px = ndimage.distance_transform_edt(~true_contour)
    return float(distance_px[output_contour].mean() * gt_pixel_size_m * 100.0)


def contour_error_exact_cm(contour_xy: np.ndarray, truth: BaseGeometry, *,
                           spacing_m: float = 0.01) -> dict[str, float]:
    """Contour errors without a raster: exact distances to the true contour.

    Both curves are sampled every ``spacing_m`` (so each mean is a mean over length) and each
    sample's exact distance to the other curve is taken.

    Parameters
    ----------
    contour_xy : (n, 2) float, metres
        The output contour, world frame, closed implicitly.
    truth : shapely Polygon or MultiPolygon
        The true floor region, world frame; its exterior rings are the true contour.
    spacing_m : float
        Sampling step along both curves, metres.

    Returns
    -------
    dict
        ``map_to_gt_cm``: mean distance from the output contour to the true contour;
        ``gt_to_map_cm``: mean distance from the true contour to the output contour;
        ``hausdorff95_cm``: the 95th percentile of both directions pooled; all centimetres.
    """
    contour_xy = _check_contour(contour_xy)
    if not (isinstance(spacing_m, (int, float)) and math.isfinite(spacing_m) and spacing_m > 0):
        raise ValueError(f"spacing_m must be a finite number > 0, got {spacing_m!r}")
    boundary = _outer_boundary(truth)
    ours = _densify(contour_xy, spacing_m)
    ring = LineString(np.vstack([contour_xy, contour_xy[:1]]))
    theirs = np.asarray(shapely.get_coordinates(
        shapely.segmentize(boundary, max_segment_length=spacing_m)))
    d_ours = shapely.distance(shapely.points(ours), boundary)
    d_theirs = shapely.distance(shapely.points(theirs), ring)
    return {
        "map_to_gt_cm": float(d_ours.mean() * 100.0),
        "gt_to_map_cm": float(d_theirs.mean() * 100.0),
        "hausdorff95_cm": float(np.percentile(np.concatenate([d_ours, d_theirs]), 95) * 100.0),
    }


def _check_geometry(name: str, geometry: object) -> BaseGeometry:
    if not isinstance(geometry, BaseGeometry):
        raise TypeError(f"{name} must be a shapely geometry, got {type(geometry).__name__}")
    return shapely.make_valid(geometry)


def area_scores(mapped: BaseGeometry, truth: BaseGeometry,
                free_floor: BaseGeometry | None = None) -> dict[str, float]:
    """Area agreement of the mapped floor with the true observed floor.

    Parameters
    ----------
    mapped : Polygon or MultiPolygon, world frame, metres
        The mapped floor (with holes).
    truth : Polygon or MultiPolygon, world frame, metres
        The floor the sensor could see (the exact observed floor).
    free_floor : Polygon or MultiPolygon, optional
        The scene's whole free floor; false floor is measured against it (floor the sensor did
        not see is still floor a robot may drive on), else against ``truth``.

    Returns
    -------
    dict
        ``iou``, ``precision`` (share of the mapped area that is truly observed floor),
        ``recall`` (share of the observed floor that was mapped), ``false_floor_m2`` (mapped area
        that is not free floor at all, the dangerous error for a robot), ``mapped_area_m2``,
        ``true_area_m2``.
    """
    mapped = _check_geometry("mapped", mapped)
    truth = _check_geometry("truth", truth)
    reference = truth if free_floor is None else _check_geometry("free_floor", free_floor)
    inter = mapped.intersection(truth).area
    union = mapped.union(truth).area
    not_floor = mapped.difference(reference).area
    return {
        "iou": float(inter / union) if union > 0 else 0.0,
        "precision": float(inter / mapped.area) if mapped.area > 0 else 0.0,
        "recall": float(inter / truth.area) if truth.area > 0 else 0.0,
        "false_floor_m2": float(not_floor),
        "mapped_area_m2": float(mapped.area),
        "true_area_m2": float(truth.area),
    }


def coverage(mapped: BaseGeometry, free_floor: BaseGeometry) -> float:
    """Share of the scene's free floor that the map holds, in [0, 1].

    Parameters
    ----------
    mapped, free_floor : Polygon or MultiPolygon, world frame, metres
    """
    mapped = _check_geometry("mapped", mapped)
    free_floor = _check_geometry("free_floor", free_floor)
    if free_floor.area <= 0:
        raise ValueError("free_floor has no area")
    return float(mapped.intersection(free_floor).area / free_floor.area)


def rotation_errors_deg(used_rotation_deg: list[float], true_yaw_deg: list[float]) -> list[float]:
    """Per consecutive frame pair, the error of the rotation the map used, degrees.

    ``used_rotation_deg[k]`` is frame k's rotation into the map frame; ``true_yaw_deg[k]`` its true
    heading. The error of pair (k-1, k) is the used relative rotation minus the true one, wrapped
    to [-180, 180).

    Returns
    -------
    list of float, length ``len(true_yaw_deg) - 1``, degrees (signed)
    """
    if len(used_rotation_deg) != len(true_yaw_deg):
        raise ValueError("used_rotation_deg and true_yaw_deg differ in length: "
                         f"{len(used_rotation_deg)} vs {len(true_yaw_deg)}")
    errors = []
    for k in range(1, len(true_yaw_deg)):
        used = used_rotation_deg[k] - used_rotation_deg[k - 1]
        true = true_yaw_deg[k] - true_yaw_deg[k - 1]
        errors.append(float((used - true + 180.0) % 360.0 - 180.0))
    return errors


@dataclass
class MapScore:
    """Everything ``floorbench score`` measures; saved as ``metrics.json``.

    Errors in centimetres, areas in square metres, angles in degrees. The ``*_subpixel_*``
    fields score the map's sub-pixel contour (``contour_subpixel_m`` of ``map.json``) the same
    way as the thesis's pixel contour; they are None for a map without one.
    """

    contour_error_cm: float
    contour_error_exact_cm: float
    gt_to_map_error_cm: float
    hausdorff95_cm: float
    iou: float
    precision: float
    recall: float
    false_floor_m2: float
    mapped_area_m2: float
    true_area_m2: float
    coverage: float
    rotation_error_deg: list[float]
    timings_s: dict[str, float]
    gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M
    rotation_error_max_deg: float = 0.0
    contour_error_subpixel_cm: float | None = None
    contour_error_exact_subpixel_cm: float | None = None
    gt_to_map_error_subpixel_cm: float | None = None
    hausdorff95_subpixel_cm: float | None = None
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"schema_version": 1, **asdict(self)}


def score_map(contour_world: np.ndarray, mapped_world: BaseGeometry, observed: BaseGeometry,
              free_floor: BaseGeometry, *, used_rotation_deg: list[float],
              true_yaw_deg: list[float], timings_s: dict[str, float],
              gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M,
              contour_subpixel_world: np.ndarray | None = None) -> MapScore:
    """Score one map; all geometry in the world frame.

    Parameters
    ----------
    contour_world : (n, 2) float, metres
        The map's outer contour (the thesis's pixel contour).
    mapped_world : Polygon or MultiPolygon
        The mapped floor region (with holes).
    observed : Polygon or MultiPolygon
        The true floor the sensor could see over the capture.
    free_floor : Polygon or MultiPolygon
        The scene's whole free floor.
    used_rotation_deg, true_yaw_deg : list of float, degrees
        Per used frame, the rotation the map used and the true heading.
    timings_s : dict
        Copied into the score.
    gt_pixel_size_m : float
        Pixel of the true contour image for :func:`contour_error_cm`.
    contour_subpixel_world : (k, 2) float, metres, optional
        A sub-pixel contour of the same map, scored into the ``*_subpixel_*`` fields.
    """
    exact = contour_error_exact_cm(contour_world, observed)
    areas = area_scores(mapped_world, observed, free_floor)
    rotation_errors = rotation_errors_deg(used_rotation_deg, true_yaw_deg)
    subpixel: dict[str, float | None] = {}
    if contour_subpixel_world is not None:
        exact_sub = contour_error_exact_cm(contour_subpixel_world, observed)
        subpixel = {
            "contour_error_subpixel_cm": contour_error_cm(
                contour_subpixel_world, observed, gt_pixel_size_m=gt_pixel_size_m),
            "contour_error_exact_subpixel_cm": exact_sub["map_to_gt_cm"],
            "gt_to_map_error_subpixel_cm": exact_sub["gt_to_map_cm"],
            "hausdorff95_subpixel_cm": exact_sub["hausdorff95_cm"],
        }
    return MapScore(
        contour_error_cm=contour_error_cm(contour_world, observed,
                                          gt_pixel_size_m=gt_pixel_size_m),
        contour_error_exact_cm=exact["map_to_gt_cm"],
        gt_to_map_error_cm=exact["gt_to_map_cm"],
        hausdorff95_cm=exact["hausdorff95_cm"],
        iou=areas["iou"], precision=areas["precision"], recall=areas["recall"],
        false_floor_m2=areas["false_floor_m2"], mapped_area_m2=areas["mapped_area_m2"],
        true_area_m2=areas["true_area_m2"], coverage=coverage(mapped_world, free_floor),
        rotation_error_deg=rotation_errors, timings_s=dict(timings_s),
        gt_pixel_size_m=gt_pixel_size_m,
        rotation_error_max_deg=max((abs(e) for e in rotation_errors), default=0.0),
        **subpixel,
    )


def summarise_scores(scores: list[dict]) -> dict[str, dict]:
    """Mean and spread of the numeric entries of several seeds' ``MapScore.to_dict()``.

    Parameters
    ----------
    scores : list of dict
        One score dict per seed (at least one).

    Returns
    -------
    dict
        ``{key: {"mean": m, "std": s, "min": lo, "max": hi, "n": n}}`` for every key whose value
        is a number in every score (None in some: those are left out of its statistics; all None:
        the key is left out); lists of numbers of one length give element-wise lists. ``std`` is
        the sample standard deviation (ddof 1; 0 for one seed).
    """
    if not scores:
        raise ValueError("scores must hold at least one score, got none")
    summary: dict[str, dict] = {}
    for key in scores[0]:
        values = [s.get(key) for s in scores]
        present = [v for v in values if v is not None]
        if not present or key == "schema_version":
            continue
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present) or all(isinstance(v, list) and v and all(isinstance(x, (int, float)) for x in v)
                 for v in present) and len({len(v) for v in present}) == 1:
            data = np.asarray(present, dtype=float)
        else:
            continue
        std = data.std(axis=0, ddof=1) if len(data) > 1 else np.zeros_like(data[0])
        summary[key] = {"mean": data.mean(axis=0).tolist(), "std": np.asarray(std).tolist(),
                        "min": data.min(axis=0).tolist(), "max": data.max(axis=0).tolist(),
                        "n": len(data)}
    return summary
