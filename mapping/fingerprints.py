"""Per-stage fingerprints of a map: what each pipeline step produced, small enough for map.json.

A regression check that only compares the final scores misses a stage that changed without
moving them (a looser normal threshold on a flat floor, a rotation taken from the odometry
where the thesis takes it from the walls). A fingerprint records, per frame and stage, the few
numbers that stage decides, so that ``floorbench regress`` (:mod:`eval.regress`) can say *which*
stage changed.

Per frame (``FrameResult.fingerprint``, in map.json's ``frames[k]["fingerprint"]``)::

    {"decimate":       {"faces": int},                      # faces after decimation (2.2)
     "ransac":         {"planes": int,                      # planes found (2.3)
                        "normals": [[a, b, c], ...],        # their unit normals, camera frame
                        "sizes": [int, ...] | null},        # their consensus sizes
     "floor":          {"plane": int | null,                # index of the floor among them (2.3.2)
                        "normal": [a, b, c] | null, "height_m": float | null},
     "region_growing": {"faces": int},                      # faces grown as floor (2.4)
     "rotation":       {"used_deg": float | null,           # rotation the frame was merged with
                        "source": "planes" | "odometry" | ... | null,   # where it came from
                        "estimated_deg": float | null},     # the wall-normal estimate (2.5)
     "common_points":  {"removed": int | null},             # triangles removed (2.8); null: off
     "raster":         {"cells": int}}                      # fast mode only: the frame's cells

A skipped frame has ``decimate`` and ``ransac`` only. Per map (:func:`map_fingerprint`, from
map.json's own ``raster`` and contour fields, so nothing beyond map.json is needed)::

    {"raster":  {"cells": int, "shape": [rows, cols]},       # floor pixels filled (2.6)
     "contour": {"pieces": int,                             # outer contour + holes
                 "area_m2": float,                          # area inside the outer contour
                 "hole_areas_m2": [float, ...]}}            # each hole's area, descending

:func:`compare_fingerprints` sets two such fingerprints side by side with the tolerances of
:data:`FINGERPRINT_TOLERANCES` and names the stage of every difference.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

__all__ = ["FINGERPRINT_TOLERANCES", "STAGE_ORDER", "StageChange", "compare_fingerprints",
           "frame_fingerprint", "map_fingerprint", "with_fingerprint"]

#: The stages in pipeline order (a report lists the earliest changed stage first).
STAGE_ORDER = ("decimate", "ransac", "floor", "region_growing", "rotation", "common_points",
               "raster", "contour")

#: How far a fingerprint value may move (either way) before its stage counts as changed:
#: ``("exact",)`` for counts of things and labels; ``("relative", r, m)`` for sizes (a share
#: ``r`` of the baseline, at least ``m``: one face for counts); ``("absolute", a)`` in the
#: value's unit; ``("angle", deg)`` for unit normals. Sizes get a little room so that a
#: platform's last-bit float differences (a RANSAC inlier on the threshold) do not fail a
#: check; every mutation the issue lists moves them by far more (tests/mutants/run_mutants.py).
FINGERPRINT_TOLERANCES: dict[tuple[str, str], tuple] = {
    ("decimate", "faces"): ("relative", 0.002, 1),
    ("ransac", "planes"): ("exact",),
    ("ransac", "normals"): ("angle", 0.25),
    ("ransac", "sizes"): ("relative", 0.01, 1),
    ("floor", "plane"): ("exact",),
    ("floor", "normal"): ("angle", 0.25),
    ("floor", "height_m"): ("absolute", 0.002),
    ("region_growing", "faces"): ("relative", 0.002, 1),
    ("rotation", "used_deg"): ("absolute", 0.005),
    ("rotation", "source"): ("exact",),
    ("rotation", "estimated_deg"): ("absolute", 0.005),
    ("common_points", "removed"): ("relative", 0.005, 1),
    ("raster", "cells"): ("relative", 0.002, 1),
    ("raster", "shape"): ("exact",),
    ("contour", "pieces"): ("exact",),
    ("contour", "area_m2"): ("relative", 0.002, 0.0),
    ("contour", "hole_areas_m2"): ("relative", 0.01, 0.0),
}


def _floats(values, digits: int = 6) -> list[float]:
    return [round(float(v), digits) for v in values]


def frame_fingerprint(result, *, floor_index: int | None = None,
                      raster_cells: int | None = None) -> dict[str, dict]:
    """The fingerprint of one frame's result (see the module docstring).

    Parameters
    ----------
    result : mapping.results.FrameResult
    floor_index : int, optional
        The floor's index in ``result.planes`` when the result does not carry it
        (``FrameResult.floor_index``, the faithful pipeline's).
    raster_cells : int, optional
        The frame's own raster cells (the fast mode's per-frame raster).
    """
    normals = [_floats(p[:3]) for p in result.planes]
    sizes = [int(s) for s in result.plane_sizes] if len(result.plane_sizes) else None
    out: dict[str, dict] = {
        "decimate": {"faces": int(result.n_faces_decimated)},
        "ransac": {"planes": len(result.planes), "normals": normals, "sizes": sizes},
    }
    if result.skipped is not None:
        return out
    index = result.floor_index if floor_index is None else floor_index
    floor = result.floor_plane
    out["floor"] = {"plane": index,
                    "normal": None if floor is None else _floats(floor[:3]),
                    "height_m": None if floor is None else round(float(floor[3]), 6)}
    out["region_growing"] = {"faces": int(result.n_floor_faces)}
    out["rotation"] = {
        "used_deg": None if result.rotation_deg is None else round(float(result.rotation_deg), 6),
        "source": result.rotation_from,
        "estimated_deg": (None if result.estimated_rotation_deg is None
                          else round(float(result.estimated_rotation_deg), 6))}
    kept = result.n_floor_faces_kept
    out["common_points"] = {"removed": None if kept is None else int(result.n_floor_faces - kept)}
    if raster_cells is not None:
        out["raster"] = {"cells": int(raster_cells)}
    return out


def with_fingerprint(result, **kwargs):
    """``result`` (a FrameResult) with its ``fingerprint`` set (:func:`frame_fingerprint`)."""
    return dataclasses.replace(result, fingerprint=frame_fingerprint(result, **kwargs))


def _ring_area(ring) -> float:
    ring = np.asarray(ring, dtype=np.float64).reshape(-1, 2)
    if len(ring) < 3:
        return 0.0
    x, y = ring.T
    return abs(0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def map_fingerprint(document: dict) -> dict[str, Any]:
    """The fingerprint of a whole map from its map.json content.

    Parameters
    ----------
    document : dict
        map.json as read (or :func:`mapping.map_io.map_to_dict` of a result).

    Returns
    -------
    dict
        ``{"frames": [per-frame fingerprint or None, ...], "raster": {...}, "contour": {...}}``.
    """
    rows = document["raster"]["mask_rows"]
    holes = document.get("contour_holes_m") or []
    return {
        "frames": [frame.get("fingerprint") for frame in document["frames"]],
        "raster": {"cells": int(sum(row.count("1") for row in rows)),
                   "shape": [int(v) for v in document["raster"]["shape"]]},
        "contour": {"pieces": 1 + len(holes),
                    "area_m2": round(_ring_area(document["contour_m"]), 6),
                    "hole_areas_m2": sorted((round(_ring_area(h), 6) for h in holes),
                                            reverse=True)},
    }


@dataclasses.dataclass(frozen=True)
class StageChange:
    """One fingerprint value that moved beyond its tolerance.

    Attributes
    ----------
    stage : str
        One of :data:`STAGE_ORDER`.
    field : str
        The fingerprint key within the stage (``"faces"``, ``"normals"``, ...).
    frame : int or None
        The frame's index in the capture; None for the map's own stages.
    baseline, now : object
        The values (for normals: the largest angle between them, in ``note``).
    note : str
        What moved, in words.
    """

    stage: str
    field: str
    frame: int | None
    baseline: Any
    now: Any
    note: str = ""

    def describe(self) -> str:
        where = "map" if self.frame is None else f"frame {self.frame}"
        return f"{self.stage}.{self.field} ({where}): {self.note}"


def _allowed(rule: tuple, baseline: float) -> float:
    kind = rule[0]
    if kind == "exact":
        return 0.0
    if kind == "relative":
        return max(rule[1] * abs(baseline), rule[2])
    return float(rule[1])


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list) and len(value) > 6:
        return f"[{len(value)} values]"
    return repr(value)


def _compare_value(stage: str, key: str, frame: int | None, before: Any, now: Any
                   ) -> StageChange | None:
    rule = FINGERPRINT_TOLERANCES.get((stage, key), ("exact",))
    if before is None or now is None or isinstance(before, str) or isinstance(now, str) \
            or isinstance(before, bool) or rule[0] == "exact" and not isinstance(before, list):
        if before != now:
            return StageChange(stage, key, frame, before, now, f"{_short(before)} -> {_short(now)}")
        return None
    if rule[0] == "angle":  # a unit normal or a list of them
        a = np.asarray(before, dtype=float).reshape(-1, 3)
        b = np.asarray(now, dtype=float).reshape(-1, 3)
        if a.shape != b.shape:
            return StageChange(stage, key, frame, before, now,
                               f"{len(a)} normals -> {len(b)}")
        if not len(a):
            return None
        # the angle from the cross and dot products (arccos alone loses precision near 0)
        a = a / np.linalg.norm(a, axis=1, keepdims=True)
        b = b / np.linalg.norm(b, axis=1, keepdims=True)
        angles = np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1),
                                       np.sum(a * b, axis=1)))
        worst = int(np.argmax(angles))
        if angles[worst] > rule[1]:
            return StageChange(stage, key, frame, before, now,
                               f"normal {worst} turned {angles[worst]:.3g} deg "
                               f"(allowed {rule[1]:g})")
        return None
    if isinstance(before, list) or isinstance(now, list):
        if not isinstance(before, list) or not isinstance(now, list) or len(before) != len(now):
            return StageChange(stage, key, frame, before, now,
                               f"{_short(before)} -> {_short(now)}")
        for k, (x, y) in enumerate(zip(before, now)):
            change = _compare_value(stage, key, frame, x, y)
            if change is not None:
                return dataclasses.replace(change, note=f"[{k}] {change.note}")
        return None
    before_f, now_f = float(before), float(now)
    allowed = _allowed(rule, before_f)
    if not math.isfinite(now_f) or abs(now_f - before_f) > allowed + 1e-12:
        return StageChange(stage, key, frame, before, now,
                           f"{_short(before)} -> {_short(now)} (allowed +-{allowed:.3g})")
    return None


def _compare_stages(before: dict, now: dict, frame: int | None) -> list[StageChange]:
    changes = []
    stages = [s for s in STAGE_ORDER if s in before or s in now]
    for stage in stages:
        a, b = before.get(stage), now.get(stage)
        if a is None or b is None:
            changes.append(StageChange(stage, "-", frame, a, b,
                                       "stage ran in one and not the other"))
            continue
        for key in list(a) + [k for k in b if k not in a]:
            change = _compare_value(stage, key, frame, a.get(key), b.get(key))
            if change is not None:
                changes.append(change)
    return changes


def compare_fingerprints(before: dict, now: dict) -> list[StageChange]:
    """Every stage whose fingerprint moved beyond its tolerance, in pipeline order.

    Parameters
    ----------
    before, now : dict
        :func:`map_fingerprint` outputs (the baseline's and a fresh run's).

    Returns
    -------
    list of StageChange
        Per frame, then the map's own stages; sorted by :data:`STAGE_ORDER`, then frame.
    """
    changes: list[StageChange] = []
    frames_a, frames_b = before.get("frames") or [], now.get("frames") or []
    if len(frames_a) != len(frames_b):
        changes.append(StageChange("decimate", "frames", None, len(frames_a), len(frames_b),
                                   f"{len(frames_a)} frames -> {len(frames_b)}"))
    for k, (a, b) in enumerate(zip(frames_a, frames_b)):
        changes += _compare_stages(a or {}, b or {}, k)
    changes += _compare_stages({s: before[s] for s in ("raster", "contour") if s in before},
                               {s: now[s] for s in ("raster", "contour") if s in now}, None)
    order = {s: i for i, s in enumerate(STAGE_ORDER)}
    return sorted(changes, key=lambda c: (order.get(c.stage, len(order)),
                                          -1 if c.frame is None else c.frame))
