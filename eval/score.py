"""``floorbench score``: a map folder against its capture's exact ground truth.

Reads the capture's ``capture.json`` (true poses) and ``ground_truth.geojson`` and the map's
``map.json``, and computes :class:`eval.metrics.MapScore` in the map's own frame (the truth
brought into it through the first frame's true pose).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import shape

from eval.metrics import (
    THESIS_GT_PHASES,
    THESIS_GT_PIXEL_SIZE_M,
    MapScore,
    contour_error_cm,
    pieces_geometry,
    score_map,
    thesis_rules_scores,
    world_to_map,
)
from kinect_model.errors import CaptureError
from mapping.contour import rasterise
from mapping.pipeline import (
    merged_floor_triangles,
    raster_geometry,
    read_map,
    trace_map_contours,
)
from scenes.ground_truth import load_ground_truth

__all__ = ["RULES", "contour_pixel_mask", "phase_averaged_contour_error", "score_capture_map"]

#: The rule sets a map can be made and scored by: this benchmark's, and the thesis's own.
RULES = ("floorbench", "thesis")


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


def _map_pieces(the_map: dict) -> list:
    """``contour_pieces_m`` of a read ``map.json``; for a map written before it was listed,
    traced again from its raster with its own contour settings."""
    pieces = the_map.get("contour_pieces_m")
    if pieces:
        return pieces
    from mapping.params import PipelineParams

    params = PipelineParams.from_dict(the_map["params"]) if the_map.get("params") \
        else PipelineParams()
    return trace_map_contours(the_map["raster"]["raster_obj"], params).pieces_m


def score_capture_map(capture_dir: str | os.PathLike, map_dir: str | os.PathLike, *,
                      gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M,
                      gt_phases: int = THESIS_GT_PHASES, rules: str = "floorbench") -> MapScore:
    """Score the map in ``map_dir`` against the ground truth of ``capture_dir``.

    Everything is scored in the map's own frame: the truth is brought into it through the
    first frame's true pose (so no score depends on where the world's axes lie, and the
    thesis metric's grid is aligned with the map's). Every piece of the map's contour
    (``contour_pieces_m``) with its holes is scored against every ring of the true observed
    floor. A map whose ``map.json`` holds ``contour_subpixel_m`` has that contour scored too
    (the ``*_subpixel_*`` fields of :class:`MapScore`).

    Parameters
    ----------
    capture_dir, map_dir : path
    gt_pixel_size_m : float, metres
        Pixel of the thesis metric's true contour image.
    gt_phases : int >= 1
        Placements per axis of that image's grid (1: the single placement).
    rules : {"floorbench", "thesis"}
        ``"thesis"`` also fills ``MapScore.thesis_rules`` with the thesis's own metric of the
        outer contour (:func:`eval.metrics.thesis_rules_scores`); meant for a map made with
        the thesis's rules (``--rules thesis``).

    Raises
    ------
    CaptureError
        For a capture without true poses or ground truth.
    FloorbenchError
        For a missing or malformed ``map.json``.
    """
    if rules not in RULES:
        raise ValueError(f"rules must be one of {', '.join(RULES)}, got {rules!r}")
    capture_dir, map_dir = Path(capture_dir), Path(map_dir)
    manifest, truth = _read_truth(capture_dir)
    the_map = read_map(map_dir)

    first_pose = manifest["frames"][0]["true_pose"]

    def to_map(geometry):
        return shapely.transform(geometry, lambda xy: world_to_map(xy, first_pose))

    observed, free_floor = to_map(truth["observed_floor"]), to_map(truth["free_floor"])
    contour = np.asarray(the_map["contour_m"], dtype=float)
    # the sub-pixel contour beside the thesis's pixel contour, when the mapper wrote one
    subpixel = the_map.get("contour_subpixel_m")
    if subpixel is not None and len(subpixel) >= 3:
        subpixel = np.asarray(subpixel, dtype=float).reshape(-1, 2)
    else:
        subpixel = None
    mapped = shape(the_map["floor_geometry"])
    # frames the mapper skipped (no floor found) carry no rotation: compare the ones it used
    used_frames = [frame for frame in the_map["frames"] if not frame.get("skipped")]
    used = [frame["rotation_deg"] for frame in used_frames]
    by_file = {frame["file"]: frame["true_pose"]["yaw_deg"] for frame in manifest["frames"]}
    true_yaw = [by_file[frame["file"]] for frame in used_frames]
    score = score_map(contour, mapped, observed, free_floor,
                      used_rotation_deg=used, true_yaw_deg=true_yaw,
                      timings_s=the_map.get("timings_s", {}), gt_pixel_size_m=gt_pixel_size_m,
                      contour_subpixel_world=subpixel, contour_pieces=_map_pieces(the_map),
                      gt_phases=gt_phases)
    if rules == "thesis":
        raster = the_map["raster"]["raster_obj"]
        score.thesis_rules = thesis_rules_scores(
            contour, contour_pixel_mask(raster, the_map["params"]), mapped, observed,
            gt_pixel_size_m=gt_pixel_size_m, gt_phases=gt_phases)
    return score


def contour_pixel_mask(raster, params: dict | None = None) -> np.ndarray:
    """The traced outer contour's pixels in a map's binary image, ``(rows, cols)`` bool (the
    thesis's output contour image, 2.6 - 2.7), traced with the map's contour settings."""
    from mapping.params import PipelineParams

    traced = trace_map_contours(raster, PipelineParams.from_dict(params) if params
                                else PipelineParams())
    mask = np.zeros(raster.shape, dtype=bool)
    mask[traced.outer_px[:, 0], traced.outer_px[:, 1]] = True
    return mask


def phase_averaged_contour_error(capture_dir: str | os.PathLike, result, *, samples: int = 3,
                                 gt_pixel_size_m: float = THESIS_GT_PIXEL_SIZE_M,
                                 gt_phases: int = THESIS_GT_PHASES) -> dict:
    """The thesis's contour error (2.7) of a map's contours, averaged over grid placements of
    the map's raster as well as of the truth's.

    The thesis's binary image starts at the floor's ``min(x)`` and ``max(y)``, so a pixel edge
    falls on the floor's extreme points; where the other edges fall is luck, and at 10-20 cm
    pixels that luck (up to half a pixel on a whole wall) outweighs a centimetre of better floor.
    Here the merged floor of ``result`` is rasterised again with its grid shifted by
    ``(u, v)`` for ``u, v`` in ``{0, 1/samples, ..., (samples - 1)/samples}`` of a pixel
    (:func:`mapping.contour.rasterise`'s ``phase``), each raster's contour pieces traced with
    the map's own contour settings and scored by :func:`eval.metrics.contour_error_phases`
    (itself the mean over ``gt_phases ** 2`` placements of the truth's 3 cm grid), in the
    map's frame; the mean is the error to expect from an arbitrary grid placement, the spread
    how much the map raster's placement alone moves it.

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
    gt_phases : int >= 1

    Returns
    -------
    dict
        ``mean_cm``, ``std_cm``, ``min_cm``, ``max_cm`` over the map raster's phases, and
        ``samples``.
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ValueError(f"samples must be an integer >= 1, got {samples!r}")
    manifest, truth = _read_truth(Path(capture_dir))
    first_pose = manifest["frames"][0]["true_pose"]
    truth = shapely.transform(truth["observed_floor"], lambda xy: world_to_map(xy, first_pose))
    params = result.params
    xy = raster_geometry(merged_floor_triangles(result), params)
    errors = []
    for v in range(samples):
        for u in range(samples):
            raster = rasterise(xy, params.raster.pixel_size_m, phase=(u / samples, v / samples))
            # the map's own cuts (behind walls, raised floor) on every placement's pieces
            pieces = result.cut_pieces(trace_map_contours(raster, params).pieces_m)
            errors.append(contour_error_cm(pieces_geometry(pieces), truth,
                                           gt_pixel_size_m=gt_pixel_size_m, phases=gt_phases))
    errors = np.asarray(errors)
    return {"mean_cm": float(errors.mean()), "std_cm": float(errors.std()),
            "min_cm": float(errors.min()), "max_cm": float(errors.max()),
            "samples": int(samples)}
