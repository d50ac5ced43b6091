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
    "map_to_world",
    "contour_error_cm",
    "contour_error_exact_cm",
    "area_scores",
    "rotation_errors_deg",
    "MapScore",
    "score_map",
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


def contour_error_cm(contour_xy: np.ndarray, truth: BaseGeometry, *,
                     gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M) -> float:
    """The thesis's contour error (2.7): distance transform of the rasterised true contour.

    The boundary of ``truth`` is drawn into a binary image of ``gt_pixel_size_m`` pixels; its
    Euclidean distance transform (MATLAB's ``bwdist``) is sampled at the output contour, taken at
    points every ``gt_pixel_size_m`` along it so the mean is a mean over length; the mean distance
    in pixels times the pixel size is the error.

    Parameters
    ----------
    contour_xy : (n, 2) float, metres
        The output contour, world frame, closed implicitly.
    truth : shapely Polygon or MultiPolygon
        The true floor region, world frame.
    gt_pixel_size_m : float
        3 cm in the thesis.

    Returns
    -------
    float
        Mean error, centimetres.
    """
    contour_xy = _check_contour(contour_xy)
    if not gt_pixel_size_m > 0:
        raise ValueError(f"gt_pixel_size_m must be > 0, got {gt_pixel_size_m!r}")
    if truth.is_empty:
        raise ValueError("truth is an empty geometry")
    samples = _densify(contour_xy, gt_pixel_size_m)
    truth_pts = np.asarray(shapely.get_coordinates(
        shapely.segmentize(truth.boundary, max_segment_length=gt_pixel_size_m / 2.0)))
    lo = np.minimum(samples.min(axis=0), truth_pts.min(axis=0)) - 2 * gt_pixel_size_m
    hi = np.maximum(samples.max(axis=0), truth_pts.max(axis=0)) + 2 * gt_pixel_size_m
    shape = np.ceil((hi - lo) / gt_pixel_size_m).astype(int) + 1  # (columns, rows) as x, y

    def to_pixel(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        col = np.floor((xy[:, 0] - lo[0]) / gt_pixel_size_m).astype(int)
        row = np.floor((hi[1] - xy[:, 1]) / gt_pixel_size_m).astype(int)
        return np.clip(row, 0, shape[1] - 1), np.clip(col, 0, shape[0] - 1)

    true_contour = np.zeros((shape[1], shape[0]), dtype=bool)
    true_contour[to_pixel(truth_pts)] = True
    distance_px = ndimage.distance_transform_edt(~true_contour)
    return float(distance_px[to_pixel(samples)].mean() * gt_pixel_size_m * 100.0)


def contour_error_exact_cm(contour_xy: np.ndarray, truth: BaseGeometry, *,
                           spacing_m: float = 0.01) -> dict[str, float]:
    """Contour errors without a raster: exact distances to the true boundary.

    Returns
    -------
    dict
        ``map_to_gt_cm``: mean distance from the output contour to the true boundary;
        ``gt_to_map_cm``: mean distance from the true boundary to the output contour;
        ``hausdorff95_cm``: the 95th percentile of both directions pooled.
    """
    contour_xy = _check_contour(contour_xy)
    ours = _densify(contour_xy, spacing_m)
    ring = LineString(np.vstack([contour_xy, contour_xy[:1]]))
    theirs = np.asarray(shapely.get_coordinates(
        shapely.segmentize(truth.boundary, max_segment_length=spacing_m)))
    d_ours = shapely.distance(shapely.points(ours), truth.boundary)
    d_theirs = shapely.distance(shapely.points(theirs), ring)
    return {
        "map_to_gt_cm": float(d_ours.mean() * 100.0),
        "gt_to_map_cm": float(d_theirs.mean() * 100.0),
        "hausdorff95_cm": float(np.percentile(np.concatenate([d_ours, d_theirs]), 95) * 100.0),
    }


def area_scores(mapped: BaseGeometry, truth: BaseGeometry,
                free_floor: BaseGeometry | None = None) -> dict[str, float]:
    """Area agreement of the mapped floor with the true observed floor.

    Returns
    -------
    dict
        ``iou``, ``precision`` (share of the mapped area that is truly observed floor),
        ``recall`` (share of the observed floor that was mapped), ``false_floor_m2`` (mapped area
        that is not free floor at all, the dangerous error for a robot; measured against
        ``free_floor`` when given, else against ``truth``), ``mapped_area_m2``, ``true_area_m2``.
    """
    mapped = shapely.make_valid(mapped)
    inter = mapped.intersection(truth).area
    union = mapped.union(truth).area
    not_floor = mapped.difference(free_floor if free_floor is not None else truth).area
    return {
        "iou": float(inter / union) if union > 0 else 0.0,
        "precision": float(inter / mapped.area) if mapped.area > 0 else 0.0,
        "recall": float(inter / truth.area) if truth.area > 0 else 0.0,
        "false_floor_m2": float(not_floor),
        "mapped_area_m2": float(mapped.area),
        "true_area_m2": float(truth.area),
    }


def rotation_errors_deg(used_rotation_deg: list[float], true_yaw_deg: list[float]) -> list[float]:
    """Per consecutive frame pair, the error of the rotation the map used, degrees.

    ``used_rotation_deg[k]`` is frame k's rotation into the map frame; ``true_yaw_deg[k]`` its true
    heading. The error of pair (k-1, k) is the difference of the relative rotations, wrapped to
    (-180, 180].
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
    """Everything ``floorbench score`` measures; saved as ``metrics.json``."""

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
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"schema_version": 1, **asdict(self)}


def score_map(contour_world: np.ndarray, mapped_world: BaseGeometry, observed: BaseGeometry,
              free_floor: BaseGeometry, *, used_rotation_deg: list[float],
              true_yaw_deg: list[float], timings_s: dict[str, float],
              gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M) -> MapScore:
    """Score one map; all geometry in the world frame.

    Parameters
    ----------
    contour_world : (n, 2) float, metres
        The map's outer contour.
    mapped_world : Polygon or MultiPolygon
        The mapped floor region (with holes).
    observed : Polygon or MultiPolygon
        The true floor the sensor could see over the capture.
    free_floor : Polygon
        The scene's whole free floor.
    """
    exact = contour_error_exact_cm(contour_world, observed)
    areas = area_scores(mapped_world, observed, free_floor)
    coverage = shapely.make_valid(mapped_world).intersection(free_floor).area / free_floor.area
    return MapScore(
        contour_error_cm=contour_error_cm(contour_world, observed,
                                          gt_pixel_size_m=gt_pixel_size_m),
        contour_error_exact_cm=exact["map_to_gt_cm"],
        gt_to_map_error_cm=exact["gt_to_map_cm"],
        hausdorff95_cm=exact["hausdorff95_cm"],
        iou=areas["iou"], precision=areas["precision"], recall=areas["recall"],
        false_floor_m2=areas["false_floor_m2"], mapped_area_m2=areas["mapped_area_m2"],
        true_area_m2=areas["true_area_m2"], coverage=float(coverage),
        rotation_error_deg=rotation_errors_deg(used_rotation_deg, true_yaw_deg),
        timings_s=dict(timings_s), gt_pixel_size_m=gt_pixel_size_m,
    )
