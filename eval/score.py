"""``floorbench score``: a map folder against its capture's exact ground truth.

Reads the capture's ``capture.json`` (true poses) and ``ground_truth.geojson``, the map's
``map.json``, brings the map into the world frame through the first frame's true pose, and
computes :class:`eval.metrics.MapScore`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import shape

from eval.metrics import THESIS_GT_PIXEL_SIZE_M, MapScore, contour_error_cm, map_to_world, score_map
from kinect_model.errors import CaptureError
from mapping.contour import rasterise
from mapping.pipeline import (
    merged_floor_triangles,
    raster_geometry,
    read_map,
    trace_map_contours,
)
from scenes.ground_truth import load_ground_truth

__all__ = ["phase_averaged_contour_error", "score_capture_map"]


def _read_manifest(capture_dir: Path) -> dict:
    path = capture_dir / "capture.json"
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise CaptureError(f"{path}: no such file (is {capture_dir} a capture folder?)") from None
    except json.JSONDecodeError as exc:
        raise CaptureError(f"{path}: invalid JSON at line {exc.lineno}: {exc.msg}") from None
    frames = manifest.get("frames")
    if not isinstance(frames, list) or not frames:
        raise CaptureError(f"{path}: field 'frames' missing or empty")
    for k, frame in enumerate(frames):
        if "true_pose" not in frame:
            raise CaptureError(f"{path}: frames[{k}].true_pose missing; only simulated captures "
                               "carry the true poses that scoring needs")
    return manifest


def _read_truth(capture_dir: Path) -> tuple[dict, dict]:
    """A simulated capture's manifest (checked for true poses) and ground truth."""
    manifest = _read_manifest(capture_dir)
    gt_path = capture_dir / "ground_truth.geojson"
    if not gt_path.exists():
        raise CaptureError(f"{gt_path}: no such file; only simulated captures can be scored")
    return manifest, load_ground_truth(gt_path)


def score_capture_map(capture_dir: str | os.PathLike, map_dir: str | os.PathLike, *,
                      gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M) -> MapScore:
    """Score the map in ``map_dir`` against the ground truth of ``capture_dir``.

    The map is brought into the world frame through the first frame's true pose. A map whose
    ``map.json`` holds ``contour_subpixel_m`` has that contour scored too (the ``*_subpixel_*``
    fields of :class:`MapScore`).

    Raises
    ------
    CaptureError
        For a capture without true poses or ground truth.
    FloorbenchError
        For a missing or malformed ``map.json``.
    """
    capture_dir, map_dir = Path(capture_dir), Path(map_dir)
    manifest, truth = _read_truth(capture_dir)
    the_map = read_map(map_dir)

    first_pose = manifest["frames"][0]["true_pose"]

    def to_world(geometry):
        return shapely.transform(geometry, lambda xy: map_to_world(xy, first_pose))

    contour_world = map_to_world(np.asarray(the_map["contour_m"], dtype=float), first_pose)
    # the sub-pixel contour beside the thesis's pixel contour, when the mapper wrote one
    subpixel = the_map.get("contour_subpixel_m")
    subpixel_world = None
    if subpixel is not None and len(subpixel) >= 3:
        subpixel_world = map_to_world(np.asarray(subpixel, dtype=float).reshape(-1, 2),
                                      first_pose)
    mapped_world = to_world(shape(the_map["floor_geometry"]))
    # frames the mapper skipped (no floor found) carry no rotation: compare the ones it used
    used_frames = [frame for frame in the_map["frames"] if not frame.get("skipped")]
    used = [frame["rotation_deg"] for frame in used_frames]
    by_file = {frame["file"]: frame["true_pose"]["yaw_deg"] for frame in manifest["frames"]}
    true_yaw = [by_file[frame["file"]] for frame in used_frames]
    return score_map(contour_world, mapped_world, truth["observed_floor"], truth["free_floor"],
                     used_rotation_deg=used, true_yaw_deg=true_yaw,
                     timings_s=the_map.get("timings_s", {}), gt_pixel_size_m=gt_pixel_size_m,
                     contour_subpixel_world=subpixel_world)


def phase_averaged_contour_error(capture_dir: str | os.PathLike, result, *, samples: int = 3,
                                 gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M) -> dict:
    """The thesis's contour error (2.7) of a map's pixel contour, averaged over grid placements.

    The thesis's binary image starts at the floor's ``min(x)`` and ``max(y)``, so a pixel edge
    falls on the floor's extreme points; where the other edges fall is luck, and at 10-20 cm
    pixels that luck (up to half a pixel on a whole wall) outweighs a centimetre of better floor.
    Here the merged floor of ``result`` is rasterised again with its grid shifted by
    ``(u, v)`` for ``u, v`` in ``{0, 1/samples, ..., (samples - 1)/samples}`` of a pixel
    (:func:`mapping.contour.rasterise`'s ``phase``), each raster's contour traced with the
    map's own contour settings and scored; the mean is the error to expect from an arbitrary
    grid placement, the spread how much the placement alone moves it.

    Parameters
    ----------
    capture_dir : path
        The simulated capture the map was made from (true poses and ground truth).
    result : mapping.results.MapResult
        As :func:`mapping.pipeline.map_capture` returns it (its frames hold the merged floor
        triangles after common-point removal).
    samples : int >= 1
        Phases per axis; ``samples ** 2`` rasters in all (``(0, 0)`` is the thesis's own).
    gt_pixel_size_m : float, metres

    Returns
    -------
    dict
        ``mean_cm``, ``std_cm``, ``min_cm``, ``max_cm`` over the phases, and ``samples``.
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ValueError(f"samples must be an integer >= 1, got {samples!r}")
    manifest, truth = _read_truth(Path(capture_dir))
    truth = truth["observed_floor"]
    first_pose = manifest["frames"][0]["true_pose"]
    params = result.params
    xy = raster_geometry(merged_floor_triangles(result), params)
    errors = []
    for v in range(samples):
        for u in range(samples):
            raster = rasterise(xy, params.raster.pixel_size_m, phase=(u / samples, v / samples))
            outer = trace_map_contours(raster, params).outer_m
            errors.append(contour_error_cm(map_to_world(outer, first_pose), truth,
                                           gt_pixel_size_m=gt_pixel_size_m))
    errors = np.asarray(errors)
    return {"mean_cm": float(errors.mean()), "std_cm": float(errors.std()),
            "min_cm": float(errors.min()), "max_cm": float(errors.max()),
            "samples": int(samples)}
