"""The map folder: ``map.json`` (everything the evaluator needs) and ``map.png`` (a picture).

map.json, schema_version 1::

    {"schema_version": 1, "kind": "floorbench-map", "map_frame": "<description>", "units": "m",
     "capture_dir": str | null,
     "params": PipelineParams.to_dict(),
     "contour_m": [[x, y], ...],                 # closed, counter-clockwise (thesis 2.6)
     "contour_holes_m": [[[x, y], ...], ...],    # holes, each closed, clockwise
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

Both files are written atomically (a temporary file in the same folder, then ``os.replace``).
With ``write_map(..., artifacts=True)`` a third file, ``artifacts.npz``, holds every used
frame's :class:`mapping.results.FrameArtifacts` (see :mod:`mapping.results`); read it back with
:func:`read_artifacts`.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import shapely.geometry

from kinect_model.atomic import write_bytes_atomic
from kinect_model.errors import FloorbenchError
from mapping.contour import Raster
from mapping.results import MAP_FRAME, FrameArtifacts, MapResult

__all__ = [
    "ARTIFACTS_NPZ",
    "MAP_JSON",
    "MAP_PNG",
    "MAP_SCHEMA_VERSION",
    "map_to_dict",
    "read_artifacts",
    "read_map",
    "write_map",
]

MAP_SCHEMA_VERSION = 1
MAP_JSON = "map.json"
MAP_PNG = "map.png"
ARTIFACTS_NPZ = "artifacts.npz"
_ARTIFACT_FIELDS = ("vertices", "faces", "plane_labels", "floor_faces",
                    "kept_after_common_removal")
RASTER_CONVENTION = ("row 0 at y_max, column 0 at x_min; pixel (i, j) covers "
                     "x in [x_min + j p, x_min + (j+1) p], y in [y_max - (i+1) p, y_max - i p]")


def map_to_dict(result: MapResult, *, capture_dir: str | None = None) -> dict:
    """The JSON-ready content of ``map.json`` (see the module docstring)."""
    raster = result.raster
    return {
        "schema_version": MAP_SCHEMA_VERSION,
        "kind": "floorbench-map",
        "map_frame": MAP_FRAME,
        "units": "m",
        "capture_dir": capture_dir,
        "params": result.params.to_dict(),
        "contour_m": np.asarray(result.contour_m, dtype=float).tolist(),
        "contour_holes_m": [np.asarray(h, dtype=float).tolist() for h in result.contour_holes_m],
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
              artifacts: bool = False) -> tuple[Path, Path]:
    """Write ``map.json`` and ``map.png`` into ``out_dir`` (created if needed), atomically.

    Parameters
    ----------
    result : MapResult
    out_dir : str or Path
    capture_dir : str, optional
        Recorded in ``map.json``.
    artifacts : bool
        Also write ``artifacts.npz`` (the frames' :class:`~mapping.results.FrameArtifacts`);
        needs a result of ``map_capture(..., keep_artifacts=True)``.

    Returns
    -------
    (Path, Path)
        The paths of ``map.json`` and ``map.png``.
    """
    if not isinstance(result, MapResult):
        raise TypeError(f"result must be a MapResult, got {type(result).__name__}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    json_path, png_path = out / MAP_JSON, out / MAP_PNG
    payload = json.dumps(map_to_dict(result, capture_dir=capture_dir), indent=1,
                         allow_nan=False)
    if artifacts:
        write_bytes_atomic(out / ARTIFACTS_NPZ, _artifacts_npz(result))
    write_bytes_atomic(png_path, _render_png(result))
    write_bytes_atomic(json_path, (payload + "\n").encode("utf-8"))
    return json_path, png_path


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
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FloorbenchError(f"{path}: missing") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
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
    except (KeyError, TypeError, ValueError) as exc:
        raise FloorbenchError(f"{path}: malformed map: {exc!r}") from exc
    return data
