"""The map folder: ``map.json`` (everything the evaluator needs) and ``map.png`` (a picture).

map.json, schema_version 1::

    {"schema_version": 1, "kind": "floorbench-map", "map_frame": "<description>", "units": "m",
     "capture_dir": str | null,
     "capture_manifest_sha256": str | null,      # SHA-256 of the capture's capture.json
     "params": PipelineParams.to_dict(),
     "contour_m": [[x, y], ...],                 # closed, counter-clockwise (thesis 2.6)
     "contour_holes_m": [[[x, y], ...], ...],    # holes, each closed, clockwise
     "contour_pieces_m": [{"outer": [[x, y], ...], "holes": [[[x, y], ...], ...]}, ...],
                                                 # every piece above the minimum area, largest
                                                 # first (scored: eval.metrics.pieces_geometry)
     "contour_subpixel_m": [[x, y], ...] | null, # sub-pixel contour, closed, counter-clockwise
     "floor_geometry": GeoJSON Polygon/MultiPolygon dict (shapely.geometry.mapping),
     "floor_area_m2": float,
     "raster": {"origin_m": [x_min, y_max], "pixel_size_m": float, "shape": [rows, cols],
                "convention": "...", "mask_rows": ["0110...", ...]},
     "frames": [FrameResult.to_dict(), ...],
     "n_frames": int, "n_frames_used": int,
     "timings_s": {"per_frame": [{stage: s}], "total": {stage: s, "all": s}},
     "warnings": [str, ...], "notes": [str, ...],
     "map_planes": [MapPlane.to_dict(), ...],    # planes merged across frames (floor, walls)
     "wall_segments_m": [[[x0, y0], [x1, y1]], ...]}  # the walls' traces on the floor

The folder is written as a whole: built in a temporary sibling and swapped in
(:func:`kinect_model.atomic.building_dir`), so a reader finds the previous complete map or the
new one, never a new ``map.png`` beside an old ``map.json``.
With ``write_map(..., artifacts=True)`` a third file, ``artifacts.npz``, holds every used
frame's :class:`mapping.results.FrameArtifacts` (see :mod:`mapping.results`); read it back with
:func:`read_artifacts`.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
from pathlib import Path

import numpy as np
import shapely.errors
import shapely.geometry

from kinect_model.atomic import OutputKind, building_dir, json_loads_bounded
from kinect_model.errors import FloorbenchError
from mapping.contour import Raster
from mapping.results import MAP_FRAME, FrameArtifacts, MapResult

__all__ = [
    "ARTIFACTS_NPZ",
    "MAP_FOLDER",
    "MAP_JSON",
    "MAP_PNG",
    "MAP_SCHEMA_VERSION",
    "capture_manifest_sha256",
    "map_to_dict",
    "read_artifacts",
    "read_map",
    "write_map",
]

MAP_SCHEMA_VERSION = 1
MAP_JSON = "map.json"
MAP_PNG = "map.png"
ARTIFACTS_NPZ = "artifacts.npz"
#: A map folder as :func:`write_map` writes it (``metrics.json``: ``floorbench score``'s).
MAP_FOLDER = OutputKind("map folder", MAP_JSON, (MAP_JSON, MAP_PNG, ARTIFACTS_NPZ, "metrics.json"))
#: Map coordinates beyond this (metres) are not a floor map (a corrupted or hostile file).
MAX_COORDINATE_M = 1e6
_ARTIFACT_FIELDS = ("vertices", "faces", "plane_labels", "floor_faces",
                    "kept_after_common_removal")
RASTER_CONVENTION = ("row 0 at y_max, column 0 at x_min; pixel (i, j) covers "
                     "x in [x_min + j p, x_min + (j+1) p], y in [y_max - (i+1) p, y_max - i p]")


def capture_manifest_sha256(capture_dir: str | Path | None) -> str | None:
    """SHA-256 (hex) of a capture folder's ``capture.json``, or None when there is none."""
    if capture_dir is None:
        return None
    try:
        return hashlib.sha256((Path(capture_dir) / "capture.json").read_bytes()).hexdigest()
    except OSError:
        return None


def map_to_dict(result: MapResult, *, capture_dir: str | None = None) -> dict:
    """The JSON-ready content of ``map.json`` (see the module docstring)."""
    raster = result.raster
    return {
        "schema_version": MAP_SCHEMA_VERSION,
        "kind": "floorbench-map",
        "map_frame": MAP_FRAME,
        "units": "m",
        "capture_dir": None if capture_dir is None else str(capture_dir),
        "capture_manifest_sha256": capture_manifest_sha256(capture_dir),
        "params": result.params.to_dict(),
        "contour_m": np.asarray(result.contour_m, dtype=float).tolist(),
        "contour_holes_m": [np.asarray(h, dtype=float).tolist() for h in result.contour_holes_m],
        "contour_pieces_m": [{"outer": np.asarray(outer, dtype=float).tolist(),
                              "holes": [np.asarray(h, dtype=float).tolist() for h in holes]}
                             for outer, holes in result.contour_pieces_m],
        "contour_subpixel_m": (None if result.contour_subpixel_m is None else
                               np.asarray(result.contour_subpixel_m, dtype=float).tolist()),
        "floor_geometry": json.loads(json.dumps(shapely.geometry.mapping(result.floor_geometry))),
        "floor_area_m2": float(result.floor_area_m2),
        "raster": {
            "origin_m": [float(raster.origin[0]), float(raster.origin[1])],
            "pixel_size_m": float(raster.pixel_size_m),
            "shape": [int(raster.shape[0]), int(raster.shape[1])],
            "convention": RASTER_CONVENTION,
            "mask_rows": ["".join("1" if v else "0" for v in row) for row in raster.mask],
        },
        "frames": [frame.to_dict() for frame in result.frames],
        "n_frames": len(result.frames),
        "n_frames_used": sum(1 for f in result.frames if f.skipped is None),
        "timings_s": result.timings_s,
        "warnings": list(result.warnings),
        "notes": list(result.notes),
        "map_planes": [plane.to_dict() for plane in result.map_planes],
        "wall_segments_m": [np.asarray(s, dtype=float).tolist()
                            for s in result.wall_segments_m],
    }


def _render_png(result: MapResult) -> bytes:
    # Plotting stays out of the pipeline's import path: matplotlib only loads here.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure

    figure = Figure(figsize=(7, 6), dpi=100)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    axes.imshow(result.raster.mask, cmap=ListedColormap(["#e8e8e8", "#9ecae1"]),
                extent=result.raster.extent, origin="upper", interpolation="nearest",
                vmin=0, vmax=1)
    contour = np.asarray(result.contour_m)
    axes.plot(contour[:, 0], contour[:, 1], color="tab:red", linewidth=1.2,
              label="contour (floor pixels in blue)")
    for k, segment in enumerate(result.wall_segments_m):
        axes.plot(segment[:, 0], segment[:, 1], color="black", linewidth=2.0,
                  label="walls (merged planes)" if k == 0 else None)
    axes.plot([0.0], [0.0], marker="^", color="tab:blue", linestyle="none",
              label="first sensor")
    axes.set_xlabel("x (m)  [first sensor's back]")
    axes.set_ylabel("y (m)  [first sensor's right]")
    axes.set_aspect("equal")
    axes.set_title(f"floor {result.floor_area_m2:.2f} m$^2$, "
                   f"{sum(f.skipped is None for f in result.frames)}/{len(result.frames)} frames, "
                   f"pixel {100 * result.raster.pixel_size_m:g} cm")
    axes.legend(loc="best", fontsize="small")
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return buffer.getvalue()


def _artifacts_npz(result: MapResult) -> bytes:
    arrays = {}
    for k, frame in enumerate(result.frames):
        if frame.artifacts is None:
            continue
        for name in _ARTIFACT_FIELDS:
            value = getattr(frame.artifacts, name)
            if value is not None:
                arrays[f"frame{k:03d}_{name}"] = value
    if not arrays:
        raise ValueError("write_map(..., artifacts=True) needs a result of "
                         "map_capture(..., keep_artifacts=True); this one has no artifacts")
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def write_map(result: MapResult, out_dir: str | Path, *, capture_dir: str | None = None,
              artifacts: bool = False, inputs=(), force: bool = False) -> tuple[Path, Path]:
    """Write the map folder ``out_dir``: ``map.json``, ``map.png`` (and ``artifacts.npz``).

    The folder is built in a temporary sibling and swapped in whole. It replaces only an absent
    or empty folder or an earlier map folder (:data:`MAP_FOLDER`), else ``force`` is needed,
    and never one that is, holds or lies inside ``capture_dir`` or another of ``inputs``.

    Parameters
    ----------
    result : MapResult
    out_dir : str or Path
    capture_dir : str, optional
        Recorded in ``map.json`` with the SHA-256 of its ``capture.json`` (``score`` checks
        that a map belongs to the capture it is scored against); an input.
    artifacts : bool
        Also write ``artifacts.npz`` (the frames' :class:`~mapping.results.FrameArtifacts`);
        needs a result of ``map_capture(..., keep_artifacts=True)``.
    inputs : iterable of path
        More inputs ``out_dir`` must keep clear of.
    force : bool
        Replace an ``out_dir`` that is not an earlier map folder.

    Returns
    -------
    (Path, Path)
        The paths of ``map.json`` and ``map.png``.

    Raises
    ------
    kinect_model.atomic.OutputError
        For an ``out_dir`` that must not be replaced (nothing is written).
    """
    if not isinstance(result, MapResult):
        raise TypeError(f"result must be a MapResult, got {type(result).__name__}")
    payload = json.dumps(map_to_dict(result, capture_dir=capture_dir), indent=1,
                         allow_nan=False)
    npz = _artifacts_npz(result) if artifacts else None
    png = _render_png(result)
    out = Path(out_dir)
    with building_dir(out, MAP_FOLDER, inputs=[capture_dir, *inputs], force=force) as tmp:
        if npz is not None:
            (tmp / ARTIFACTS_NPZ).write_bytes(npz)
        (tmp / MAP_PNG).write_bytes(png)
        (tmp / MAP_JSON).write_bytes((payload + "\n").encode("utf-8"))
    return out / MAP_JSON, out / MAP_PNG


def read_artifacts(map_dir: str | Path) -> dict[int, FrameArtifacts]:
    """Read ``artifacts.npz`` of a map folder.

    Returns
    -------
    dict of int to FrameArtifacts
        Keyed by the frame's index in ``capture.json`` (skipped frames are absent).

    Raises
    ------
    FloorbenchError
        For a missing or malformed file.
    """
    path = Path(map_dir) / ARTIFACTS_NPZ
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except FileNotFoundError:
        raise FloorbenchError(f"{path}: missing (write it with write_map(..., "
                              "artifacts=True))") from None
    except (OSError, ValueError) as exc:
        raise FloorbenchError(f"{path}: cannot read: {exc}") from exc
    frames: dict[int, dict] = {}
    for name, value in arrays.items():
        head, _, field_name = name.partition("_")
        if not head.startswith("frame") or field_name not in _ARTIFACT_FIELDS:
            raise FloorbenchError(f"{path}: unexpected array {name!r}")
        frames.setdefault(int(head[5:]), {})[field_name] = value
    try:
        return {k: FrameArtifacts(**fields) for k, fields in sorted(frames.items())}
    except (TypeError, ValueError) as exc:
        raise FloorbenchError(f"{path}: malformed artifacts: {exc}") from exc


def read_map(map_dir: str | Path) -> dict:
    """Read ``map.json`` of a map folder (for the evaluator).

    Returns the JSON dict with three entries decoded: ``contour_m`` as a (k, 2) float64 array,
    ``floor_geometry`` as a shapely geometry, and ``raster`` gaining ``"mask"``, a (rows, cols)
    bool array (``raster_obj`` holds the same as a :class:`mapping.contour.Raster`).

    Raises
    ------
    FloorbenchError
        ``"<path>: <what is wrong>"`` for a missing or malformed file or a wrong schema version.
    """
    path = Path(map_dir) / MAP_JSON
    try:
        data = json_loads_bounded(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FloorbenchError(f"{path}: missing") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise FloorbenchError(f"{path}: cannot read: {exc}") from exc
    if not isinstance(data, dict) or data.get("schema_version") != MAP_SCHEMA_VERSION:
        version = data.get("schema_version") if isinstance(data, dict) else None
        raise FloorbenchError(f"{path}: schema_version must be {MAP_SCHEMA_VERSION}, "
                              f"got {version!r}")
    try:
        data["contour_m"] = np.asarray(data["contour_m"], dtype=np.float64).reshape(-1, 2)
        data["contour_holes_m"] = [np.asarray(h, dtype=np.float64).reshape(-1, 2)
                                   for h in data.get("contour_holes_m", [])]
        if data.get("contour_subpixel_m") is not None:
            data["contour_subpixel_m"] = np.asarray(data["contour_subpixel_m"],
                                                    dtype=np.float64).reshape(-1, 2)
        data["floor_geometry"] = shapely.geometry.shape(data["floor_geometry"])
        raster = data["raster"]
        rows, cols = raster["shape"]
        mask = np.array([[c == "1" for c in row] for row in raster["mask_rows"]], dtype=bool)
        raster["mask"] = mask.reshape(rows, cols)
        raster["raster_obj"] = Raster(mask=raster["mask"], origin=tuple(raster["origin_m"]),
                                      pixel_size_m=float(raster["pixel_size_m"]))
    except (KeyError, TypeError, ValueError, AttributeError,
            shapely.errors.ShapelyError) as exc:
        raise FloorbenchError(f"{path}: malformed map: {exc!r}") from exc
    _check_map_geometry(path, data)
    return data


def _check_map_geometry(path: Path, data: dict) -> None:
    """Finite, bounded coordinates and a valid floor polygon, before any metric meets them."""
    import shapely

    arrays = {"contour_m": data["contour_m"], "raster.origin_m": np.asarray(
        data["raster"]["origin_m"], dtype=float)}
    for k, hole in enumerate(data["contour_holes_m"]):
        arrays[f"contour_holes_m[{k}]"] = hole
    if data.get("contour_subpixel_m") is not None:
        arrays["contour_subpixel_m"] = data["contour_subpixel_m"]
    geometry = data["floor_geometry"]
    arrays["floor_geometry"] = shapely.get_coordinates(geometry)
    for name, values in arrays.items():
        if not np.all(np.isfinite(values)):
            raise FloorbenchError(f"{path}: {name} holds a coordinate that is not finite")
        if values.size and np.abs(values).max() > MAX_COORDINATE_M:
            raise FloorbenchError(f"{path}: {name} holds a coordinate beyond "
                                  f"{MAX_COORDINATE_M:g} m ({np.abs(values).max():g})")
    pixel = data["raster"]["pixel_size_m"]
    if not (isinstance(pixel, (int, float)) and math.isfinite(pixel) and pixel > 0):
        raise FloorbenchError(f"{path}: raster.pixel_size_m must be a number > 0, got {pixel!r}")
    if geometry.geom_type not in ("Polygon", "MultiPolygon", "GeometryCollection"):
        raise FloorbenchError(f"{path}: floor_geometry must be a Polygon or MultiPolygon, got "
                              f"{geometry.geom_type}")
    if not geometry.is_valid:
        reason = shapely.is_valid_reason(geometry)
        raise FloorbenchError(f"{path}: floor_geometry is not a valid polygon ({reason})")
