"""The leaderboard: entrants x scenes x noise x seeds, scored the same way, in md + html tables.

Each leaderboard cell is a sweep cell (:func:`eval.sweep.canonical_cell`: scene, trajectory,
seed, sensor, noise, pipeline) plus an ``entrant`` name, so it has a hash, runs on the sweep's
backends (local processes or a Dask scheduler, :func:`eval.sweep.execute` with
``task=run_entrant_cell``), lands in a ``results.jsonl`` and is skipped when run again. A cell
captures the scene (the capture is shared by the entrants of the same scene, noise and seed
under ``OUT/captures/<key>/``), runs the entrant (capture folder in, map file out,
:mod:`eval.entrants`), and scores its map file with :func:`eval.map_import.score_floor_map`.

The tables give, per entrant, scene and noise, the mean and the spread (sample standard
deviation over the seeds) of the primary score ``boundary_error_cm``, ``iou``,
``false_floor_m2`` and the entrant's wall time per frame; the html adds each scene's maps side
by side (seed 0) over the true observed floor.
"""

from __future__ import annotations

import fcntl
import html
import importlib
import json
import math
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from kinect_model.atomic import OutputKind

__all__ = ["LEADERBOARD_FOLDER", "LEADERBOARD_METRICS", "leaderboard_cells", "capture_key",
           "run_entrant_cell", "summarise", "markdown_table", "html_page", "write_leaderboard", "map_figure"]

#: ``floorbench leaderboard --out``: resumed in place (results.jsonl is appended to).
LEADERBOARD_FOLDER = OutputKind("leaderboard folder", "results.jsonl",
                                ("results.jsonl", "leaderboard.md", "leaderboard.html",
                                 "leaderboard.json", "figures/*", "cells/*", "captures/*",
                                 ".lock"))

#: The columns of the table: (record metric, heading, format).
LEADERBOARD_METRICS = (
    ("boundary_error_cm", "boundary error (cm)", "{:.2f}"),
    ("iou", "IoU", "{:.3f}"),
    ("false_floor_m2", "false floor (m²)", "{:.3f}"),
    ("time_per_frame_s", "time / frame (s)", "{:.3f}"),
)
_SCORE_KEYS = ("boundary_error_cm", "hausdorff95_cm", "iou", "precision", "recall",
               "false_floor_m2", "mapped_area_m2", "true_area_m2", "coverage",
               "contour_error_cm")


def leaderboard_cells(entrants: list[str], scenes: list[str], noises: list[str],
                      seeds: list[int], *, sensor: dict | None = None) -> list[dict]:
    """Every (entrant, scene, noise, seed) cell, canonical, in that nesting order.

    A cell also records the noise as named here (``noise_label``: a preset shares its model's
    name). An entrant registered outside :mod:`eval.entrants` has its module recorded in the
    cell (``entrant_module``), and :func:`run_entrant_cell` imports it first, so a worker
    process (or a Dask worker) that never saw the registration finds it.

    Parameters
    ----------
    entrants : list of str
        Registered entrant names (:mod:`eval.entrants`).
    scenes : list of str
        Built-in scene names.
    noises : list of str
        Noise model or preset names (``none``, ``kinect``, ...), default parameters.
    seeds : list of int
    sensor : dict, optional
        Sweep sensor parameters, e.g. ``{"resolution": "320x240"}``.
    """
    from eval.entrants import get_entrant
    from eval.sweep import canonical_cell

    for name in entrants:
        get_entrant(name)
    if not (entrants and scenes and noises and seeds):
        raise ValueError("entrants, scenes, noises and seeds must each name at least one")
    cells = []
    for scene in scenes:
        for noise in noises:
            for seed in seeds:
                base = canonical_cell({"scene": scene, "seed": seed, "noise": {"name": noise},
                                       "sensor": dict(sensor or {})})
                for name in entrants:
                    cell = {"entrant": name, "noise_label": noise, **base}
                    module = get_entrant(name).run.__module__
                    if module != "eval.entrants":      # a worker imports it to register it
                        cell["entrant_module"] = module
                    cells.append(cell)
    return cells


def capture_key(cell: dict) -> str:
    """The hash of what the capture depends on (not the entrant, not the pipeline)."""
    from eval.sweep import cell_hash

    return cell_hash({k: cell[k] for k in ("scene", "trajectory", "seed", "sensor", "noise")})


def _capture(cell: dict, folder: Path) -> float:
    """Write the cell's capture into ``folder`` unless a finished one is there; seconds spent.

    A lock file beside it makes the entrants of one capture, running at once, wait for one
    writer instead of each writing it.
    """
    from eval.sweep import _scene
    from kinect_model.noise import noise_from_name
    from kinect_model.spec import KinectSpec
    from sim.capture import write_capture

    folder.parent.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    with open(folder.with_name(folder.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (folder / "capture.json").is_file():
            noise = dict(cell["noise"])
            write_capture(_scene(cell["scene"]), folder,
                          spec=KinectSpec.from_dict(cell["sensor"]),
                          trajectory=cell["trajectory"],
                          noise=noise_from_name(noise.pop("name"), **noise), seed=cell["seed"])
    return time.perf_counter() - started


def run_entrant_cell(cell: dict, keep_dir: str | None = None) -> dict:
    """Capture, run the entrant, score its map; never raises for the cell's own failure.

    Parameters
    ----------
    cell : dict
        A :func:`leaderboard_cells` cell.
    keep_dir : str, optional
        Keep the capture in ``keep_dir/captures/<capture_key>/`` and the entrant's output in
        ``keep_dir/cells/<hash>/``; by default both go to a temporary folder that is deleted.

    Returns
    -------
    dict
        A results.jsonl record as :func:`eval.sweep.run_cell` writes, with ``metrics`` holding
        the score's scalars, ``n_frames`` and ``time_per_frame_s`` (the entrant's wall time
        over the frames), and ``map`` the map file and frame (relative to ``keep_dir``).
    """
    from eval.entrants import get_entrant, run_entrant
    from eval.map_import import score_floor_map
    from eval.sweep import (cell_hash, finish_cell_record, finite_or_none, mark_cell_failed,
                            new_cell_record)

    key = cell_hash(cell)
    record = new_cell_record(cell)
    timings = record["timings_s"]
    started = time.perf_counter()
    scratch = None
    try:
        if keep_dir is not None:
            root = Path(keep_dir)
        else:
            root = scratch = Path(tempfile.mkdtemp(prefix=f"floorbench-entrant-{key}-"))
        capture = root / "captures" / capture_key(cell)
        timings["capture"] = _capture(cell, capture)
        work = root / "cells" / key
        if work.exists():
            shutil.rmtree(work)
        if cell.get("entrant_module"):
            importlib.import_module(cell["entrant_module"])    # registers the entrant
        reason = get_entrant(cell["entrant"]).unavailable()   # its imports, untimed
        if reason is not None:
            raise ValueError(f"entrant {cell['entrant']!r} cannot run here: {reason}")
        clock = time.perf_counter()
        result = run_entrant(cell["entrant"], capture, work, seed=cell["seed"])
        timings["map"] = time.perf_counter() - clock
        clock = time.perf_counter()
        score = score_floor_map(capture, result.path, map_frame=result.map_frame).to_dict()
        timings["score"] = time.perf_counter() - clock
        n_frames = len(json.loads((capture / "capture.json").read_text())["frames"])
        metrics = {k: finite_or_none(float(score[k])) for k in _SCORE_KEYS
                   if isinstance(score.get(k), (int, float))}
        metrics["n_frames"] = n_frames
        metrics["time_per_frame_s"] = timings["map"] / n_frames
        record["metrics"] = metrics
        record["map"] = {"path": str(Path(result.path).relative_to(root)),
                         "map_frame": result.map_frame, "capture": str(capture.relative_to(root))}
        if keep_dir is not None:
            (work / "metrics.json").write_text(json.dumps(score, indent=2, default=float) + "\n")
    except Exception as exc:  # the cell failed; the leaderboard goes on
        mark_cell_failed(record, exc)
    finally:
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
    return finish_cell_record(record, started)


# --------------------------------------------------------------------------------------------
# Tables


def _noise_label(cell: dict) -> str:
    """The noise as the user named it (a preset such as ``kinect-v1-real`` shares its model's
    ``name`` with the default model: ``noise_label`` keeps them apart)."""
    return str(cell.get("noise_label") or cell["noise"].get("name", "?"))


def summarise(records: list[dict]) -> list[dict]:
    """One row per (scene, noise, entrant), in the records' first-seen order.

    Returns
    -------
    list of dict
        ``scene``, ``noise``, ``entrant``, ``n`` (seeds scored), ``failed`` (seeds that
        failed), and per metric of :data:`LEADERBOARD_METRICS` ``{metric: {"mean", "std"}}``
        (std the sample standard deviation, ddof 1; 0 for one seed; None without a score).
    """
    groups: dict[tuple, list[dict]] = {}
    for record in records:
        cell = record["params"]
        groups.setdefault((cell["scene"], _noise_label(cell), cell["entrant"]), []).append(record)
    rows = []
    for (scene, noise, entrant), group in groups.items():
        ok = [r for r in group if r.get("status") == "ok"]
        row: dict[str, Any] = {"scene": scene, "noise": noise, "entrant": entrant, "n": len(ok),
                               "failed": len(group) - len(ok)}
        for metric, _, _ in LEADERBOARD_METRICS:
            values = np.array([r["metrics"][metric] for r in ok
                               if r["metrics"].get(metric) is not None], dtype=float)
            row[metric] = None if not len(values) else {
                "mean": float(values.mean()),
                "std": float(values.std(ddof=1)) if len(values) > 1 else 0.0}
        rows.append(row)
    return rows


def _cell_text(value: dict | None, fmt: str) -> str:
    if value is None:
        return "—"
    return f"{fmt.format(value['mean'])} ± {fmt.format(value['std'])}"


def _overall(rows: list[dict]) -> list[dict]:
    """Per (noise, entrant): the mean over scenes of the per-scene means."""
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault((row["noise"], row["entrant"]), []).append(row)
    out = []
    for (noise, entrant), group in groups.items():
        entry: dict[str, Any] = {"noise": noise, "entrant": entrant,
                                 "scenes": sum(1 for r in group if r["n"]),
                                 "failed": sum(r["failed"] for r in group)}
        for metric, _, _ in LEADERBOARD_METRICS:
            means = [r[metric]["mean"] for r in group if r[metric] is not None]
            entry[metric] = float(np.mean(means)) if means else None
        out.append(entry)
    out.sort(key=lambda e: (e["noise"], math.inf if e["boundary_error_cm"] is None
                            else e["boundary_error_cm"]))
    return out


def markdown_table(rows: list[dict], *, title: str = "Leaderboard") -> str:
    """The overall table (mean over scenes, ranked by the primary score) and the per-scene one."""
    headings = [h for _, h, _ in LEADERBOARD_METRICS]
    lines = [f"## {title}", "", "Mean over the scenes of each scene's mean over the seeds; "
             "ranked by boundary error (the primary score, lower is better).", "",
             "| noise | entrant | scenes | " + " | ".join(headings) + " |",
             "|---|---|---:|" + "---:|" * len(headings)]
    for entry in _overall(rows):
        cells = ["—" if entry[m] is None else f.format(entry[m])
                 for m, _, f in LEADERBOARD_METRICS]
        failed = f" ({entry['failed']} failed)" if entry["failed"] else ""
        lines.append(f"| {entry['noise']} | {entry['entrant']} | {entry['scenes']}{failed} | "
                     + " | ".join(cells) + " |")
    lines += ["", "Per scene: mean ± sample standard deviation over the seeds.", "",
              "| scene | noise | entrant | seeds | " + " | ".join(headings) + " |",
              "|---|---|---|---:|" + "---:|" * len(headings)]
    for row in rows:
        cells = [_cell_text(row[m], f) for m, _, f in LEADERBOARD_METRICS]
        failed = f" ({row['failed']} failed)" if row["failed"] else ""
        lines.append(f"| {row['scene']} | {row['noise']} | {row['entrant']} | "
                     f"{row['n']}{failed} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def html_page(rows: list[dict], figures: list[tuple[str, str]], *, title: str = "Leaderboard",
              note: str = "") -> str:
    """A standalone html page: the two tables and the figures (``(caption, file)`` pairs)."""
    headings = [h for _, h, _ in LEADERBOARD_METRICS]

    def table(head: list[str], body: list[list[str]]) -> str:
        out = ["<table>", "<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
        out += ["<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
                for row in body]
        return "\n".join(out + ["</table>"])

    overall = [[e["noise"], e["entrant"], str(e["scenes"])]
               + ["—" if e[m] is None else f.format(e[m]) for m, _, f in LEADERBOARD_METRICS]
               for e in _overall(rows)]
    per_scene = [[r["scene"], r["noise"], r["entrant"], str(r["n"])]
                 + [_cell_text(r[m], f) for m, _, f in LEADERBOARD_METRICS] for r in rows]
    parts = ["<!doctype html>", "<html><head><meta charset='utf-8'>",
             f"<title>{html.escape(title)}</title>",
             "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;"
             "margin:1em 0}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}"
             "td:nth-child(-n+3),th:nth-child(-n+3){text-align:left}img{max-width:100%}"
             "</style></head><body>", f"<h1>{html.escape(title)}</h1>",
             f"<p>{html.escape(note)}</p>" if note else "",
             "<h2>Overall (mean over scenes; lower boundary error is better)</h2>",
             table(["noise", "entrant", "scenes", *headings], overall),
             "<h2>Per scene (mean ± spread over seeds)</h2>",
             table(["scene", "noise", "entrant", "seeds", *headings], per_scene),
             "<h2>Maps side by side (seed 0)</h2>"]
    parts += [f"<figure><img src='{html.escape(file)}' alt='{html.escape(caption)}'>"
              f"<figcaption>{html.escape(caption)}</figcaption></figure>"
              for caption, file in figures]
    return "\n".join(parts + ["</body></html>"]) + "\n"


def map_figure(root: Path, records: list[dict], out: Path) -> Path:
    """One scene and noise, seed 0: each entrant's floor over the true observed floor.

    Parameters
    ----------
    root : Path
        The leaderboard folder (``keep_dir``) the records' ``map`` paths are relative to.
    records : list of dict
        The ok records of one (scene, noise, seed).
    out : Path
        The PNG to write.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import shapely

    from eval.map_import import read_floor_map, to_world
    from eval.score import _read_truth

    manifest, truth = _read_truth(root / records[0]["map"]["capture"])
    observed = truth["observed_floor"]
    first = manifest["frames"][0]["true_pose"]
    fig, axes = plt.subplots(1, len(records), figsize=(3.2 * len(records), 3.4), squeeze=False)
    for ax, record in zip(axes[0], records):
        floor = to_world(read_floor_map(root / record["map"]["path"]),
                         record["map"]["map_frame"], first)
        for geometry, face, edge in ((observed, "#d9d9d9", "none"),
                                     (floor, "none", "#d62728")):
            for polygon in shapely.get_parts(geometry):
                if polygon.geom_type != "Polygon":
                    continue
                x, y = polygon.exterior.xy
                ax.fill(x, y, facecolor=face, edgecolor=edge, linewidth=0.8)
                for ring in polygon.interiors:
                    ax.plot(*ring.xy, color=edge if edge != "none" else "#999", linewidth=0.6)
        metrics = record["metrics"]
        ax.set_title(f"{record['params']['entrant']}\n{metrics['boundary_error_cm']:.2f} cm, "
                     f"IoU {metrics['iou']:.3f}", fontsize=8)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
    fig.suptitle(f"{records[0]['params']['scene']}, noise {_noise_label(records[0]['params'])}"
                 " (grey: true observed floor, red: the map)", fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def write_leaderboard(root: str | os.PathLike, records: list[dict], *, note: str = "",
                      figures: bool = True) -> dict[str, Path]:
    """Write ``leaderboard.md``, ``leaderboard.html``, ``leaderboard.json`` and the figures.

    Parameters
    ----------
    root : path
        The leaderboard folder (the cells' ``keep_dir``).
    records : list of dict
        results.jsonl records of :func:`run_entrant_cell`.
    note : str
        A line under the title (the command, the machine).
    figures : bool
        Draw ``figures/<scene>_<noise>.png`` (needs the kept maps).

    Returns
    -------
    dict
        The paths written, by kind.
    """
    from eval.atomic import write_text_atomic

    root = Path(root)
    rows = summarise(records)
    drawn: list[tuple[str, str]] = []
    if figures:
        by_case: dict[tuple, list[dict]] = {}
        for record in records:
            cell = record["params"]
            if record.get("status") == "ok" and "map" in record:
                by_case.setdefault((cell["scene"], _noise_label(cell), cell["seed"]),
                                   []).append(record)
        for (scene, noise, seed), group in by_case.items():
            if seed != min(s for (sc, n, s) in by_case if sc == scene and n == noise):
                continue
            name = f"figures/{scene}_{noise}.png"
            map_figure(root, group, root / name)
            drawn.append((f"{scene}, noise {noise}, seed {seed}", name))
    text = markdown_table(rows)
    if note:
        text = text.replace("\n\n", f"\n\n{note}\n\n", 1)
    paths = {"md": root / "leaderboard.md", "html": root / "leaderboard.html",
             "json": root / "leaderboard.json"}
    write_text_atomic(paths["md"], text)
    write_text_atomic(paths["html"], html_page(rows, drawn, note=note))
    write_text_atomic(paths["json"], json.dumps({"rows": rows, "overall": _overall(rows)},
                                                indent=2) + "\n")
    return paths
