"""Parameter sweeps: a TOML file of parameter sets, each *cell* captured, mapped and scored.

A cell is one parameter set: ``(scene, trajectory, sensor, noise, pipeline, seed)``. Its
canonical form (:func:`canonical_cell`) is a plain dict with every parameter spelled out, and its
identity is a hash of that dict (:func:`cell_hash`), so a cell is the same cell whichever sweep
file names it. :func:`run_cell` runs one cell in a fresh temporary folder and returns a JSON-ready
record; it is a module-level function of plain data, so it pickles for worker processes and for a
Dask cluster alike, and :func:`execute` submits it to either through the same code path.

Results go to ``results.jsonl``: one line per finished cell, appended, flushed and fsync'd as the
cell finishes (:class:`ResultsLog`). Re-running a sweep skips the cells already there; a torn last
line left by a kill is cut off before anything is appended.

The sweep file
--------------
::

    name = "table8"                       # optional; default the file's stem
    description = "..."
    metrics = ["contour_error_cm", "iou"] # optional: the metrics the plots show

    [base]                                # every cell starts from these
    scene = "classroom"
    seed = 0
    sensor = {resolution = "320x240"}
    noise = {name = "gaussian", sigma_m = 0.002}
    pipeline = {decimation = {target_faces = 2000}}

    [[list]]                              # optional: explicit parameter sets (each over base)
    label = "exp1"                        # optional: a name for the set (regression tables)
    scene = "corner"
    sensor = {min_range_m = 0.35, max_range_m = 8.0}

    [grid]                                # optional: the cartesian product of these axes
    "pipeline.raster.pixel_size_m" = [0.05, 0.1, 0.2]
    "pipeline.decimation.target_faces" = [1000, 3000, 6000]
    scene = ["classroom", "procedural:0..9"]   # "A:0..9" is A:0, A:1, ..., A:9
    seed = "0..3"                         # or [0, 1, 2, 3]

    [[plots]]                             # optional; default: one heatmap and line plots
    kind = "heatmap"                      # or "line" (metric vs x, spread over seeds)
    x = "pipeline.decimation.target_faces"
    y = "pipeline.raster.pixel_size_m"
    metric = "contour_error_cm"

The cells are every ``[[list]]`` entry (or ``base`` alone when there is none) times every
combination of the ``[grid]`` axes. Parameter paths: ``scene`` (a built-in scene name, ``"*"``
for every built-in scene), ``trajectory``, ``seed`` (seeds both the noise and RANSAC),
``sensor.resolution`` (``"WxH"``) and ``sensor.<KinectSpec field>``, ``noise.name`` and
``noise.<parameter>`` (setting ``noise.name`` drops the noise parameters set by earlier layers),
``pipeline.<section>.<field>`` and ``pipeline.rotation_source``. Keys may be quoted dotted paths
or nested tables. A grid axis whose values are tables replaces the section it names.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
import os
import platform
import re
import shutil
import socket
import subprocess
import tempfile
import time
import tomllib
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from kinect_model.errors import FloorbenchError

__all__ = ["SweepError", "Sweep", "PlotSpec", "load_sweep", "sweep_from_dict", "canonical_cell",
           "cell_hash", "flatten_params", "run_cell", "ResultsLog", "execute", "ExecutionReport",
           "METRIC_KEYS", "write_results_csv", "CELL_RECORD_SCHEMA"]

#: Version of a results.jsonl record's layout.
CELL_RECORD_SCHEMA = 1

#: The scalar metrics every successful cell's record carries (``MapScore`` plus summaries).
METRIC_KEYS = ("boundary_error_cm", "contour_error_cm", "contour_error_std_cm",
               "contour_error_single_cm", "contour_error_exact_cm", "gt_to_map_error_cm",
               "hausdorff95_cm", "n_pieces", "iou", "precision", "recall", "false_floor_m2",
               "mapped_area_m2", "true_area_m2", "coverage", "rotation_error_max_deg",
               "rotation_error_mean_deg", "n_frames", "n_frames_used")

_TOP_KEYS = ("scene", "trajectory", "seed", "sensor", "noise", "pipeline")
_RANGE = re.compile(r"^(?P<prefix>.*?)(?P<start>\d+)\.\.(?P<stop>\d+)$")
_SWEEP_KEYS = {"name", "description", "metrics", "base", "list", "grid", "plots", "tolerances"}
#: ``tolerances`` is read by the regression suites (eval/regress.py), ignored by sweeps.


class SweepError(FloorbenchError):
    """A bad sweep file, a bad parameter in it, or a results file that cannot be resumed."""


# ----------------------------------------------------------------------------- the sweep file

@dataclass(frozen=True)
class PlotSpec:
    """One figure of a sweep.

    Parameters
    ----------
    kind : {"heatmap", "line"}
        ``heatmap``: mean of ``metric`` over every (``x``, ``y``) pair (averaged over the other
        parameters). ``line``: mean of ``metric`` against ``x``, one line per value of ``hue``,
        with the spread over the other parameters (the seeds) as a band.
    x, y, hue : str
        Parameter paths (``y`` for heatmaps only, ``hue`` optional for lines).
    metric : str
    """

    kind: str
    x: str
    metric: str
    y: str | None = None
    hue: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("heatmap", "line"):
            raise ValueError(f"plots: kind must be 'heatmap' or 'line', got {self.kind!r}")
        if self.kind == "heatmap" and not self.y:
            raise ValueError("plots: a heatmap needs y")


@dataclass(frozen=True)
class Sweep:
    """A parsed, validated sweep: the canonical cells in file order, no duplicates.

    Parameters
    ----------
    name : str
    cells : tuple of dict
        Canonical cells (:func:`canonical_cell`).
    description : str
    metrics : tuple of str
        Metrics the default plots show.
    plots : tuple of PlotSpec
        Figures asked for by the file (empty: defaults chosen from the varying parameters).
    source : str
        The file it came from, if any.
    inputs : tuple of dict
        The parameters of each cell as the file gives them (before the defaults are filled
        in), aligned with ``cells``: a regression baseline stores these, so that a parameter
        added to the code later takes its default rather than breaking the baseline.
    labels : tuple of str or None
        The ``label`` of the ``[[list]]`` entry each cell comes from, aligned with ``cells``.
    raw : dict
        The file's content, for the regression suites (``tolerances``).
    """

    name: str
    cells: tuple[dict, ...]
    description: str = ""
    metrics: tuple[str, ...] = ("contour_error_cm", "iou")
    plots: tuple[PlotSpec, ...] = ()
    source: str = ""
    inputs: tuple[dict, ...] = ()
    labels: tuple[str | None, ...] = ()
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def hashes(self) -> list[str]:
        return [cell_hash(cell) for cell in self.cells]

    def varying(self) -> list[str]:
        """Flattened parameter paths whose value differs between cells, in a stable order."""
        flat = [flatten_params(cell) for cell in self.cells]
        keys = list(dict.fromkeys(k for f in flat for k in f))
        return [k for k in keys if k != "pipeline.seed"  # always the cell's seed
                and len({json.dumps(f.get(k), sort_keys=True) for f in flat}) > 1]


def load_sweep(path: str | os.PathLike, *, default_seed: int = 0,
               max_cells: int | None = None) -> Sweep:
    """Read and validate a sweep TOML file.

    Parameters
    ----------
    path : path
    default_seed : int
        The seed of cells whose file sets none.

    Raises
    ------
    SweepError
        ``"<file>: <what is wrong>"``: unreadable TOML, an unknown key, a bad parameter value,
        an unknown scene.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepError(f"{path}: no such sweep file") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise SweepError(f"{path}: cannot read the sweep file: {exc}") from None
    try:
        return sweep_from_dict(data, name=path.stem, source=str(path), default_seed=default_seed,
                               max_cells=max_cells)
    except SweepError as exc:
        raise SweepError(f"{path}: {exc}") from None


def sweep_from_dict(data: dict, *, name: str = "sweep", source: str = "",
                    default_seed: int = 0, max_cells: int | None = None) -> Sweep:
    """Build a :class:`Sweep` from the parsed TOML layout (see the module docstring).

    ``max_cells`` (default :data:`MAX_CELLS`) bounds the cells, counted before any is built.
    """
    if not isinstance(data, dict):
        raise SweepError(f"a sweep must be a table, got {type(data).__name__}")
    unknown = sorted(set(data) - _SWEEP_KEYS)
    if unknown:
        raise SweepError(f"unknown key {unknown[0]!r} (known: {', '.join(sorted(_SWEEP_KEYS))})")
    _check_sweep_name(data.get("name", name))
    _check_cell_count(data, MAX_CELLS if max_cells is None else max_cells)
    base = _flatten_layer(_table(data, "base", {}), "base")
    entries = data.get("list", [{}])
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise SweepError("'list' must be an array of tables ([[list]])")
    entries = entries or [{}]
    labels_in = []
    for i, entry in enumerate(entries):
        label = entry.get("label")
        if label is not None and not isinstance(label, str):
            raise SweepError(f"list[{i}].label must be a string, got {label!r}")
        labels_in.append(label)
    layers = [_flatten_layer({k: v for k, v in entry.items() if k != "label"}, f"list[{i}]")
              for i, entry in enumerate(entries)]
    axes = _grid_axes(_table(data, "grid", {}))

    start = {"seed": default_seed}
    cells, inputs, labels, seen = [], [], [], set()
    axis_names = list(axes)
    for index, ((label, layer), combo) in enumerate(itertools.product(
            zip(labels_in, layers), itertools.product(*(axes[a] for a in axis_names)))):
        params = _apply_layer(dict(start), base)
        params = _apply_layer(params, layer)
        params = _apply_layer(params, dict(zip(axis_names, combo)))
        where = f"cell {index} ({_describe(dict(zip(axis_names, combo)))})" if axis_names \
            else f"cell {index}"
        for scene in _expand_scene(params.get("scene", "classroom"), where):
            try:
                cell = canonical_cell({**params, "scene": scene})
            except (ValueError, TypeError, FloorbenchError) as exc:
                raise SweepError(f"{where}: {exc}") from None
            key = cell_hash(cell)
            if key not in seen:
                seen.add(key)
                cells.append(cell)
                inputs.append({**params, "scene": scene})
                labels.append(label)
    metrics = data.get("metrics", ["contour_error_cm", "iou"])
    if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
        raise SweepError(f"metrics must be a list of metric names, got {metrics!r}")
    plots = []
    for i, plot in enumerate(data.get("plots", [])):
        if not isinstance(plot, dict):
            raise SweepError(f"plots[{i}] must be a table")
        try:
            plots.append(PlotSpec(**plot))
        except (TypeError, ValueError) as exc:
            raise SweepError(f"plots[{i}]: {exc}") from None
    known = set(flatten_params(cells[0])) if cells else set()
    for i, plot in enumerate(plots):
        for axis in (plot.x, plot.y, plot.hue):
            if axis is not None and axis not in known:
                raise SweepError(f"plots[{i}]: unknown parameter {axis!r}")
    description = data.get("description", "")
    return Sweep(name=str(data.get("name", name)), cells=tuple(cells), inputs=tuple(inputs),
                 labels=tuple(labels),
                 description=str(description), metrics=tuple(metrics), plots=tuple(plots),
                 source=source, raw=data)


#: Most cells a sweep file may expand to unless ``max_cells`` (``--max-cells``) lifts it.
MAX_CELLS = 10_000


def _check_sweep_name(name: Any) -> None:
    """The name becomes a folder under floorbench-out/sweeps/: a plain name, as scene names."""
    if (not isinstance(name, str) or not name or name != name.strip() or name in (".", "..")
            or any(c in name for c in "/\\\0") or len(name) > 200):
        raise SweepError(f"name must be a plain name without '/', '\\', '..' or surrounding "
                         f"spaces (it names the results folder), got {name!r:.80}")


def _range_length(value: Any) -> int:
    """How many values ``"A..B"`` / ``"prefix:A..B"`` stands for (1 for anything else)."""
    match = _RANGE.match(value) if isinstance(value, str) else None
    if match is None:
        return 1
    return max(0, int(match["stop"]) - int(match["start"]) + 1)


def _check_cell_count(data: dict, max_cells: int) -> None:
    """Count the cells of a sweep from its axes' lengths, before expanding any range."""
    if isinstance(max_cells, bool) or not isinstance(max_cells, int) or max_cells < 1:
        raise ValueError(f"max_cells must be an integer >= 1, got {max_cells!r}")
    total = 1

    def walk(node: Any) -> None:
        nonlocal total
        if isinstance(node, dict):
            for value in node.values():
                walk(value)
            return
        values = node if isinstance(node, list) else [node]
        total *= max(1, sum(_range_length(v) for v in values))

    grid = data.get("grid", {})
    walk(grid if isinstance(grid, dict) else {})
    entries = data.get("list") if isinstance(data.get("list"), list) else [{}]
    base = data.get("base") if isinstance(data.get("base"), dict) else {}
    total *= max(1, sum(_range_length((e if isinstance(e, dict) else {}).get(
        "scene", base.get("scene"))) for e in entries or [{}]))
    if total > max_cells:
        raise SweepError(f"{total} cells, more than the limit {max_cells} (lift it with "
                         "--max-cells)")


def _table(data: dict, key: str, default):
    value = data.get(key, default)
    if not isinstance(value, dict):
        raise SweepError(f"{key!r} must be a table, got {value!r}")
    return value


def _flatten_layer(table: dict, where: str) -> dict[str, Any]:
    """Nested tables and quoted dotted keys -> ``{"a.b.c": value}``."""
    out: dict[str, Any] = {}

    def walk(node: dict, prefix: str) -> None:
        for key, value in node.items():
            path = f"{prefix}.{key}" if prefix else str(key)
            if isinstance(value, dict) and path not in ("noise",) and not _is_leaf_section(path):
                walk(value, path)
            else:
                out[path] = value
    walk(table, "")
    for path in out:
        _check_path(path, where)
    return out


def _is_leaf_section(path: str) -> bool:
    return path.count(".") >= 2  # pipeline.<section>.<field>: a value, even a table


def _grid_axes(grid: dict) -> dict[str, list]:
    axes: dict[str, list] = {}

    def walk(node: dict, prefix: str) -> None:
        for key, value in node.items():
            path = f"{prefix}.{key}" if prefix else str(key)
            if isinstance(value, dict):
                walk(value, path)
            else:
                _check_path(path, "grid")
                values = value if isinstance(value, list) else [value]
                if path == "seed":
                    values = _expand_seeds(values)
                if not values:
                    raise SweepError(f"grid.{path}: no values")
                axes[path] = values
    walk(grid, "")
    return axes


def _sensor_keys() -> tuple[str, ...]:
    from kinect_model.spec import KinectSpec

    return ("resolution", *(f.name for f in dataclasses.fields(KinectSpec)))


def _check_path(path: str, where: str) -> None:
    parts = path.split(".")
    top = parts[0]
    ok = top in _TOP_KEYS
    if top in ("scene", "trajectory", "seed"):
        ok = len(parts) == 1
    elif top == "sensor":
        ok = len(parts) == 1 or (len(parts) == 2 and parts[1] in _sensor_keys())
    elif top == "pipeline":
        ok = 1 <= len(parts) <= 3 and parts[1:2] != ["seed"]
    elif top == "noise":
        ok = len(parts) <= 2
    if not ok:
        hint = " (the cell's 'seed' seeds RANSAC too)" if path == "pipeline.seed" else ""
        raise SweepError(f"{where}: unknown parameter {path!r}{hint}; parameters are scene, "
                         "trajectory, seed, sensor.<field>, noise.<field>, "
                         "pipeline.<section>.<field>")


def _expand_seeds(values: list) -> list[int]:
    seeds: list[int] = []
    for value in values:
        if isinstance(value, str):
            match = _RANGE.match(value)
            if not match or match["prefix"]:
                raise SweepError(f"grid.seed: expected an integer or 'A..B', got {value!r}")
            seeds.extend(range(int(match["start"]), int(match["stop"]) + 1))
        elif isinstance(value, int) and not isinstance(value, bool):
            seeds.append(value)
        else:
            raise SweepError(f"grid.seed: expected an integer or 'A..B', got {value!r}")
    return seeds


def _expand_scene(value: Any, where: str) -> list[str]:
    from scenes.builtin import list_scenes

    if not isinstance(value, str):
        raise SweepError(f"{where}: scene must be a name, got {value!r}")
    if value == "*":
        return list_scenes()
    match = _RANGE.match(value)
    if match and match["prefix"]:
        start, stop = int(match["start"]), int(match["stop"])
        if stop < start:
            raise SweepError(f"{where}: empty scene range {value!r}")
        return [f"{match['prefix']}{k}" for k in range(start, stop + 1)]
    return [value]


def _apply_layer(params: dict, layer: dict) -> dict:
    """Set every ``path: value`` of ``layer`` on the (nested) ``params``, replacing."""
    params = json.loads(json.dumps(params))  # a deep copy of plain data
    if "noise" in layer or "noise.name" in layer:
        params.pop("noise", None)  # a new noise model starts from its own defaults
    for path, value in layer.items():
        parts = path.split(".")
        node = params
        for part in parts[:-1]:
            child = node.get(part)
            if not isinstance(child, dict):
                child = node[part] = {}
            node = child
        node[parts[-1]] = json.loads(json.dumps(value)) if isinstance(value, (dict, list)) \
            else value
    return params


def _describe(values: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in values.items())


# ----------------------------------------------------------------------------- cells

@functools.lru_cache(maxsize=64)
def _scene(name: str):
    from scenes.builtin import get_scene

    return get_scene(name)


def _scene_id(name: str) -> str:
    """The versioned id of a built-in scene (``corner`` -> ``corner-v1``) when it has one."""
    scene = _scene(name)
    if scene.name != name:
        try:
            if _scene(scene.name).name == scene.name:
                return scene.name
        except FloorbenchError:
            pass
    return name


def _resolution(value: Any) -> tuple[int, int]:
    if isinstance(value, str):
        try:
            width, height = (int(v) for v in value.lower().split("x"))
        except ValueError:
            raise ValueError(f"sensor.resolution must be 'WxH' such as '320x240', "
                             f"got {value!r}") from None
    elif isinstance(value, (list, tuple)) and len(value) == 2:
        width, height = value
    else:
        raise ValueError(f"sensor.resolution must be 'WxH' such as '320x240', got {value!r}")
    return width, height


def canonical_cell(params: dict) -> dict:
    """Every parameter of a cell spelled out and validated.

    Parameters
    ----------
    params : dict
        ``scene`` (required), ``trajectory``, ``seed``, ``sensor``, ``noise``, ``pipeline``
        (partial dicts; see the module docstring).

    Returns
    -------
    dict
        ``{"scene": id, "trajectory": name, "seed": int, "sensor": KinectSpec.to_dict(),
        "noise": NoiseModel.to_dict(), "pipeline": PipelineParams.to_dict()}``; the pipeline's
        seed is the cell's.

    Raises
    ------
    ValueError, FloorbenchError
        For an unknown key, scene or trajectory, or a bad value (the message names it).
    """
    from kinect_model.noise import noise_from_name
    from kinect_model.spec import KinectSpec
    from mapping.params import PipelineParams

    if not isinstance(params, dict):
        raise TypeError(f"params must be a dict, got {type(params).__name__}")
    unknown = sorted(set(params) - set(_TOP_KEYS))
    if unknown:
        raise ValueError(f"unknown parameter {unknown[0]!r}")
    seed = params.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    scene_name = params.get("scene")
    if not isinstance(scene_name, str):
        raise ValueError(f"scene must be a scene name, got {scene_name!r}")
    scene = _scene(scene_name)
    trajectory = scene.trajectory(params.get("trajectory")).name

    sensor = dict(params.get("sensor") or {})
    bad = sorted(set(sensor) - set(_sensor_keys()))
    if bad:
        raise ValueError(f"unknown parameter 'sensor.{bad[0]}'")
    spec = KinectSpec()
    if "resolution" in sensor:
        spec = spec.with_resolution(*_resolution(sensor.pop("resolution")))
    spec = dataclasses.replace(spec, **sensor)

    noise_params = dict(params.get("noise") or {"name": "none"})
    noise = noise_from_name(noise_params.pop("name", "none"), **noise_params)

    pipeline = json.loads(json.dumps(params.get("pipeline") or {}))
    pipeline["seed"] = seed
    pipeline = PipelineParams.from_dict(pipeline).to_dict()
    return {"scene": _scene_id(scene_name), "trajectory": trajectory, "seed": seed,
            "sensor": spec.to_dict(), "noise": noise.to_dict(), "pipeline": pipeline}


def _canonical_json(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)


def cell_hash(cell: dict) -> str:
    """16 hex digits of the SHA-256 of a canonical cell's sorted-key JSON."""
    return hashlib.sha256(_canonical_json(cell).encode("utf-8")).hexdigest()[:16]


def flatten_params(cell: dict, prefix: str = "") -> dict[str, Any]:
    """A canonical cell as ``{"pipeline.raster.pixel_size_m": 0.05, ...}`` (insertion order)."""
    flat: dict[str, Any] = {}
    for key, value in cell.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten_params(value, f"{path}."))
        else:
            flat[path] = value
    return flat


@functools.lru_cache(maxsize=1)
def _versions() -> dict[str, str]:
    from importlib import metadata

    versions = {"python": platform.python_version()}
    for package in ("floorbench", "numpy", "scipy", "mujoco", "shapely", "trimesh",
                    "fast-simplification", "scikit-image"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "absent"
    return versions


@functools.lru_cache(maxsize=1)
def source_revision() -> str:
    """``git describe --always --dirty`` of the source tree, or ``"unknown"``."""
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=12"],
                             cwd=Path(__file__).resolve().parent, capture_output=True,
                             text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "unknown"


def finite_or_none(value: Any) -> Any:
    """``value``, or ``None`` for a non-finite float (JSON has no NaN or inf)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _metrics_of(score: dict, result) -> dict[str, Any]:
    metrics = {key: finite_or_none(score.get(key)) for key in METRIC_KEYS if key in score}
    rotations = [float(r) for r in score.get("rotation_error_deg") or []]
    # absolute errors: a -5 deg error is as bad as +5 (the per-pair list keeps the sign)
    magnitudes = [abs(r) for r in rotations]
    metrics["rotation_error_max_deg"] = max(magnitudes) if magnitudes else 0.0
    metrics["rotation_error_mean_deg"] = sum(magnitudes) / len(magnitudes) if magnitudes else 0.0
    metrics["n_frames"] = len(result.frames)
    metrics["n_frames_used"] = sum(1 for f in result.frames if f.skipped is None)
    metrics["rotation_error_deg"] = rotations
    if "boundary_error_cm" in score:  # the stable primary score (regress gates on it)
        metrics["boundary_error_cm"] = finite_or_none(score["boundary_error_cm"])
    for key, value in (score.get("extra") or {}).items():
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            metrics.setdefault(key, finite_or_none(float(value)))
    metrics = {key: finite_or_none(value) for key, value in metrics.items()}
    # what each stage produced, as map.json records it (eval/regress.py compares them)
    from mapping.fingerprints import map_fingerprint
    from mapping.map_io import map_to_dict

    metrics["fingerprints"] = map_fingerprint(map_to_dict(result))
    return metrics


def run_cell(cell: dict, keep_dir: str | None = None) -> dict:
    """Capture, map and score one canonical cell; never raises for the cell's own failure.

    Parameters
    ----------
    cell : dict
        A canonical cell (:func:`canonical_cell`).
    keep_dir : str, optional
        Write the capture, map and metrics into ``keep_dir/cells/<hash>/`` and keep them;
        by default they go to a temporary folder that is deleted.

    Returns
    -------
    dict
        The results.jsonl record: ``hash``, ``params``, ``status`` (``"ok"`` or ``"failed"``),
        ``metrics`` (scalars, centimetres / square metres / degrees as named), ``timings_s``
        (``capture``, ``map``, ``score``, ``total`` and the pipeline's ``stages``),
        ``versions``, ``worker``, ``finished_at`` and ``error`` (``None`` or
        ``{"type", "message", "traceback"}``).
    """
    from eval.score import score_capture_map
    from kinect_model.noise import noise_from_name
    from kinect_model.spec import KinectSpec
    from mapping.params import PipelineParams
    from mapping.pipeline import map_capture, write_map
    from sim.capture import write_capture

    key = cell_hash(cell)
    record = new_cell_record(cell)
    timings = record["timings_s"]
    started = time.perf_counter()
    work = None
    try:
        if keep_dir is not None:
            work = Path(keep_dir) / "cells" / key
            work.mkdir(parents=True, exist_ok=True)
        else:
            # the PID lets a later sweep remove it once this worker is gone (eval/outputs.py)
            work = Path(tempfile.mkdtemp(prefix=f"floorbench-cell-{key}-{os.getpid()}-"))
        noise = dict(cell["noise"])
        clock = time.perf_counter()
        write_capture(_scene(cell["scene"]), work / "capture",
                      spec=KinectSpec.from_dict(cell["sensor"]), trajectory=cell["trajectory"],
                      noise=noise_from_name(noise.pop("name"), **noise), seed=cell["seed"])
        timings["capture"] = time.perf_counter() - clock
        clock = time.perf_counter()
        result = map_capture(work / "capture", PipelineParams.from_dict(cell["pipeline"]))
        write_map(result, work / "map")
        timings["map"] = time.perf_counter() - clock
        clock = time.perf_counter()
        score = score_capture_map(work / "capture", work / "map").to_dict()
        timings["score"] = time.perf_counter() - clock
        timings["stages"] = {k: float(v) for k, v in result.timings_s["total"].items()}
        record["metrics"] = _metrics_of(score, result)
        record["warnings"] = list(result.warnings)
        if keep_dir is not None:
            (work / "metrics.json").write_text(json.dumps(score, indent=2, default=float) + "\n")
    except Exception as exc:  # the cell failed; the sweep goes on
        mark_cell_failed(record, exc)
    finally:
        if keep_dir is None and work is not None:
            shutil.rmtree(work, ignore_errors=True)
    return finish_cell_record(record, started)


def new_cell_record(cell: dict) -> dict[str, Any]:
    """A results.jsonl record for ``cell``, status ``"ok"``, before any work.

    Shared by every runner of cells (this module's :func:`run_cell`, the leaderboard's
    entrant cells) so that their records have one shape.
    """
    return {"schema_version": CELL_RECORD_SCHEMA, "hash": cell_hash(cell), "params": cell,
            "status": "ok", "metrics": {}, "timings_s": {}, "error": None}


def mark_cell_failed(record: dict, exc: BaseException) -> None:
    """Record ``exc`` as the cell's failure (status, no metrics, the error and its traceback);
    call it inside the ``except`` block, where the traceback is the failure's."""
    record["status"] = "failed"
    record["metrics"] = {}
    record["error"] = {"type": type(exc).__name__, "message": str(exc),
                       "traceback": traceback.format_exc(limit=8)[-4000:]}


def finish_cell_record(record: dict, started: float) -> dict:
    """Stamp ``record`` with its total time since ``started`` (``time.perf_counter()``), the
    package versions, the worker and the finishing time; return it."""
    record["timings_s"]["total"] = time.perf_counter() - started
    record["versions"] = _versions()
    record["worker"] = {"host": socket.gethostname(), "pid": os.getpid()}
    record["finished_at"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    return record


# ----------------------------------------------------------------------------- results.jsonl

class ResultsLog:
    """``results.jsonl``: one JSON record per finished cell, durable as soon as it is written.

    Parameters
    ----------
    path : path
        The file; created (with its folder) on the first append.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)

    def load(self, *, repair: bool = True) -> dict[str, dict]:
        """The records by cell hash (a later line for a hash replaces an earlier one).

        Parameters
        ----------
        repair : bool
            Cut a torn last line (no newline: the writer was killed mid-line) off the file, so
            that the next append starts on a fresh line.

        Raises
        ------
        SweepError
            For a complete line that is not a JSON record (the file was edited or is not ours).
        """
        if not self.path.exists():
            return {}
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        if end < len(data) and repair:
            with open(self.path, "r+b") as handle:
                handle.truncate(end)
                handle.flush()
                os.fsync(handle.fileno())
        records: dict[str, dict] = {}
        for number, line in enumerate(data[:end].splitlines(), start=1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
                key = record["hash"]
            except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError):
                raise SweepError(f"{self.path}: line {number} is not a cell record; move the "
                                 "file away to start the sweep afresh") from None
            records[key] = record
        return records

    def append(self, record: dict) -> None:
        """Append one record as one line, then flush and fsync."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        line = json.dumps(record, allow_nan=False, separators=(",", ":"), default=_json_default)
        with open(self.path, "ab") as handle:
            handle.write(line.encode("utf-8") + b"\n")
            handle.flush()
            os.fsync(handle.fileno())

    def rewrite(self, records: Iterable[dict]) -> None:
        """Replace the file atomically with ``records`` (used to drop failed cells on retry)."""
        from eval.atomic import write_text_atomic

        write_text_atomic(self.path, "".join(
            json.dumps(r, allow_nan=False, separators=(",", ":"), default=_json_default) + "\n"
            for r in records))


def _json_default(value: Any):
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)


# ----------------------------------------------------------------------------- execution

@dataclass
class ExecutionReport:
    """What :func:`execute` did."""

    records: dict[str, dict]
    skipped: int = 0
    ran: int = 0
    failed: int = 0
    lost: list[str] = field(default_factory=list)
    interrupted: bool = False
    elapsed_s: float = 0.0


def _ignore_sigint() -> None:
    import signal

    # Ctrl-C reaches the whole process group: the main process alone decides what to do
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _start_worker(parent_pid: int) -> None:
    """A pool worker's start: Ctrl-C is the parent's; SIGTERM cleans up (the cell's temporary
    folder) on the way out; and the worker ends when its parent dies, even by SIGKILL."""
    import signal
    import threading

    from kinect_model.atomic import _raise_terminated

    _ignore_sigint()
    signal.signal(signal.SIGTERM, _raise_terminated)

    def watch_parent() -> None:
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGTERM)  # let the running cell clean up ...
        time.sleep(5.0)
        os._exit(1)                           # ... but do not outlive the parent for long

    threading.Thread(target=watch_parent, name="floorbench-parent-watch", daemon=True).start()


class _ProcessBackend:
    def __init__(self, workers: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: the parent holds threads (rich's refresh, MuJoCo's) and fork can
        # deadlock on their locks
        self.pool = ProcessPoolExecutor(max_workers=workers, initializer=_start_worker,
                                        initargs=(os.getpid(),),
                                        mp_context=multiprocessing.get_context("spawn"))
        self.description = f"{workers} local worker process{'es' if workers != 1 else ''}"

    def submit(self, fn, *args, key: str):
        return self.pool.submit(fn, *args)

    def as_completed(self, futures):
        from concurrent.futures import as_completed

        return as_completed(futures)

    def cancel(self, futures) -> list:
        """Cancel what has not started; return the rest, running or finished but not yet
        collected (to be waited for and recorded)."""
        return [f for f in futures if not f.cancel()]

    def wait(self, futures):
        from concurrent.futures import wait

        wait(futures)

    def close(self, *, abandon: bool = False) -> None:
        if abandon:
            for process in list(getattr(self.pool, "_processes", {}).values()):
                process.terminate()
        self.pool.shutdown(wait=not abandon, cancel_futures=True)


class _DaskBackend:
    def __init__(self, address: str):
        try:
            from distributed import Client
        except ImportError:
            raise SweepError("--scheduler needs the 'distributed' package: pip install "
                             "'floorbench[dask]'") from None
        try:
            self.client = Client(address, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        self.description = f"Dask scheduler {address}"

    def submit(self, fn, *args, key: str):
        # pure=False: a cell is submitted once per run; the key names it on the dashboard
        return self.client.submit(fn, *args, key=f"cell-{key}", pure=False)

    def as_completed(self, futures):
        from distributed import as_completed

        return as_completed(futures)

    def cancel(self, futures) -> list:
        """Cancel the cells no worker has started; return the running ones (to be waited for)."""
        try:
            running_keys = {key for keys in self.client.processing().values() for key in keys}
        except (OSError, TimeoutError):
            running_keys = set()
        keep = [f for f in futures if f.done() or f.key in running_keys]
        self.client.cancel([f for f in futures if not f.done() and f.key not in running_keys])
        return keep

    def wait(self, futures):
        from distributed import wait

        if futures:
            wait(futures)

    def close(self, *, abandon: bool = False) -> None:
        self.client.close()


def _backend(workers: int | None, scheduler: str | None):
    if scheduler:
        return _DaskBackend(scheduler)
    workers = workers or os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    return _ProcessBackend(workers)


def execute(cells: Iterable[dict], log: ResultsLog | None = None, *, workers: int | None = None,
            scheduler: str | None = None, keep_dir: str | os.PathLike | None = None,
            retry_failed: bool = False,
            on_start: Callable[[int, int, str], None] | None = None,
            on_record: Callable[[dict], None] | None = None,
            task: Callable[[dict, str | None], dict] | None = None) -> ExecutionReport:
    """Run the cells not yet in ``log`` on worker processes or a Dask cluster.

    Both backends get the same task, ``run_cell(cell, keep_dir)``, and its record is appended
    to ``log`` in the main process as each finishes, in the order they finish.

    Parameters
    ----------
    cells : iterable of dict
        Canonical cells.
    log : ResultsLog, optional
        Finished cells are read from it (and skipped) and new records appended to it.
    workers : int, optional
        Local worker processes (default: the core count). Ignored with ``scheduler``.
    scheduler : str, optional
        A Dask scheduler address such as ``tcp://10.0.0.5:8786``.
    keep_dir : path, optional
        Keep every cell's capture and map in ``keep_dir/cells/<hash>/``.
    retry_failed : bool
        Run again the cells recorded as failed (their old lines are dropped first).
    on_start : callable(n_to_run, n_skipped, backend_description), optional
    on_record : callable(record), optional
        Called in the main process after each record is written.
    task : callable(cell, keep_dir) -> record, optional
        A module-level function run instead of :func:`run_cell` (the leaderboard's entrant
        cells, eval/leaderboard.py); same contract: never raises for the cell's own failure.

    Returns
    -------
    ExecutionReport
        ``records`` holds the records of all ``cells`` (old and new) by hash. Cells whose
        worker was lost are listed in ``lost`` and not recorded: re-running retries them.

    Raises
    ------
    KeyboardInterrupt
        After cancelling what had not started and recording the cells that were running.
    """
    started = time.perf_counter()
    cells = list(cells)
    wanted = {cell_hash(cell): cell for cell in cells}
    previous = log.load() if log is not None else {}
    if retry_failed and any(r.get("status") != "ok" for r in previous.values()):
        previous = {k: r for k, r in previous.items() if r.get("status") == "ok"}
        log.rewrite(previous.values())
    done = {key: previous[key] for key in wanted if key in previous}
    todo = [(key, cell) for key, cell in wanted.items() if key not in done]
    report = ExecutionReport(records=dict(done), skipped=len(done))
    keep = str(keep_dir) if keep_dir is not None else None
    if not todo:
        if on_start is not None:
            on_start(0, report.skipped, "nothing to run")
        report.elapsed_s = time.perf_counter() - started
        return report

    revision = source_revision()
    backend = _backend(workers, scheduler)
    if on_start is not None:
        on_start(len(todo), report.skipped, backend.description)
    abandon = False
    try:
        futures = {backend.submit(run_cell if task is None else task, cell, keep, key=key): key
                   for key, cell in todo}
        pending = set(futures)

        def collect(future) -> None:
            pending.discard(future)
            key = futures[future]
            try:
                record = future.result()
            except Exception:  # a lost worker / broken pool: not the cell's own failure
                report.lost.append(key)
                return
            record.setdefault("versions", {})["source"] = revision
            if log is not None:
                log.append(record)
            report.records[key] = record
            report.ran += 1
            report.failed += record.get("status") != "ok"
            if on_record is not None:
                on_record(record)

        try:
            for future in backend.as_completed(list(futures)):
                collect(future)
        except KeyboardInterrupt:
            report.interrupted = True
            running = backend.cancel(list(pending))
            try:
                backend.wait(running)  # let running cells finish and keep their results
                for future in running:
                    collect(future)
            except KeyboardInterrupt:  # a second Ctrl-C: stop now
                abandon = True
            raise
    finally:
        backend.close(abandon=abandon)
        report.elapsed_s = time.perf_counter() - started
    return report


# ----------------------------------------------------------------------------- results.csv

def write_results_csv(path: str | os.PathLike, records: list[dict], *,
                      varying: list[str] | None = None) -> None:
    """Write one row per record: hash, status, the parameters, the metrics, timings, error.

    Parameters
    ----------
    path : path
    records : list of dict
        results.jsonl records.
    varying : list of str, optional
        Parameter paths to put first (the ones the sweep varies).
    """
    import csv
    import io

    flat = [flatten_params(r["params"]) for r in records]
    params: list[str] = list(varying or [])
    for row in flat:
        params.extend(k for k in row if k not in params)
    metrics: list[str] = [k for k in METRIC_KEYS if any(k in r.get("metrics", {})
                                                       for r in records)]
    for record in records:
        metrics.extend(k for k, v in record.get("metrics", {}).items()
                       if k not in metrics and not isinstance(v, (list, dict)))
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["hash", "status", *params, *metrics, "time_s", "error"])
    for record, row in zip(records, flat):
        error = record.get("error") or {}
        writer.writerow([record["hash"], record.get("status"),
                         *(_csv_value(row.get(k)) for k in params),
                         *(_csv_value(record.get("metrics", {}).get(k)) for k in metrics),
                         _csv_value(record.get("timings_s", {}).get("total")),
                         f"{error.get('type')}: {error.get('message')}" if error else ""])
    from eval.atomic import write_text_atomic

    write_text_atomic(path, buffer.getvalue())


def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return str(value)
