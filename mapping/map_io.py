"""The map folder: ``map.json`` (everything the evaluator needs) and ``map.png`` (a picture).

map.json, schema_version 1::

    {"schema_version": 1, "kind": "floorbench-map", "map_frame": "<description>", "units": "m",
     "capture_dir": str | null,
     "params": PipelineParams.to_dict(),
     "contour_m": [[x, y], ...],                 # closed, counter-clockwise
     "floor_geometry": GeoJSON Polygon/MultiPolygon dict (shapely.geometry.mapping),
     "floor_area_m2": float,
     "raster": {"origin_m": [x_min, y_max], "pixel_size_m": float, "shape": [rows, cols],
                "convention": "...", "mask_rows": ["0110...", ...]},
     "frames": [FrameResult.to_dict(), ...],
     "n_frames": int, "n_frames_used": int,
     "timings_s": {"per_frame": [{stage: s}], "total": {stage: s, "all": s}},
     "warnings": [str, ...]}

Both files are written atomically (a temporary file in the same folder, then ``os.replace``).
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np
import shapely.geometry

from kinect_model.errors import FloorbenchError
from mapping.contour import Raster
from mapping.results import MAP_FRAME, MapResult

__all__ = ["MAP_SCHEMA_VERSION", "MAP_JSON", "MAP_PNG", "map_to_dict", "write_map", "read_map"]

MAP_SCHEMA_VERSION = 1
MAP_JSON = "map.json"
MAP_PNG = "map.png"
RASTER_CONVENTION = ("row 0 at y_max, column 0 at x_min; pixel (i, j) covers "
                     "x in [x_min + j p, x_min + (j+1) p], y in [y_max - (i+1) p, y_max - i p]")


def _write_atomically(path: Path, payload: bytes) -> None:
    handle, temp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as out:
            out.write(payload)
            out.flush()
            os.fsync(out.fileno())
        os.replace(temp, path)
    except BaseException:
        try:
            os.unlink(temp)
        except FileNotFoundError:
            pass
        raise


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


def write_map(result: MapResult, out_dir: str | Path, *, capture_dir: str | None = None
              ) -> tuple[Path, Path]:
    """Write ``map.json`` and ``map.png`` into ``out_dir`` (created if needed), atomically.

    Parameters
    ----------
    result : MapResult
    out_dir : str or Path
    capture_dir : str, optional
        Recorded in ``map.json``.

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
    _write_atomically(png_path, _render_png(result))
    _write_atomically(json_path, (payload + "\n").encode("utf-8"))
    return json_path, png_path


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
