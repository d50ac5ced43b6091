"""Real frames beside simulated ones at the same poses (``floorbench realism``, issue 18).

The statistics of :mod:`eval.calibrate` are measured on the real frames of a folder and on
frames simulated at the real poses through each noise model (by default the calibrated
``kinect-v1-real`` and the old ``kinect``), against a replica of the scene:

* ``tum-cabinet``: the TUM fr3/cabinet sample's floor (world z = 0) and a box standing for the
  cabinet (:data:`TUM_CABINET`, measured from the sample's own points: the footprint is the
  minimum rotated rectangle of the readings 0.5-0.6 m above the floor near the trajectory's
  centre, the height the peak of their heights), in a 20 x 20 m room (its walls out of the
  sensor's range); rendered by the project's renderer (ray cast or GL) at the motion-capture
  poses, with their full tilt and roll (:class:`sim.render.HandheldPose`);
* ``plane``: each frame's own reference plane and nothing else (analytic; for folders with no
  replica, e.g. the held-out NYU and 7-Scenes samples).

Outputs in ``out_dir``: ``realism.json`` (every statistic and curve), ``realism.md`` (the table,
real beside each model, with the issue's targets checked) and ``realism.png`` (sd vs depth,
autocorrelation vs lag, dropout vs incidence and vs depth, the fixed pattern of the real frames
and of the first model). With ``pipeline=True`` (a TUM folder) the simulated frames are also
written as a TUM folder and mapped by :func:`eval.real_tum.run_real_tum`, beside the real run.
"""

from __future__ import annotations

import io
import math
import re
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np

from eval.atomic import write_bytes_atomic, write_json_atomic, write_text_atomic
from eval.calibrate import (BLOB_KEYS, BLOB_ROWS, RealFrames, _replica_planes,
                            blob_row_values, load_frames, measure_statistics,
                            plane_replica_frames, real_occluders, summary_row_values)

__all__ = ["TUM_CABINET", "REPLICAS", "REALISM_FOLDER", "tum_cabinet_scene", "ReplicaViews", "render_replica",
           "run_realism",
           "check_targets", "check_blob_targets", "BLOB_FLOORS", "report_markdown"]

def _realism_kind():
    from eval.outputs import OutputKind

    return OutputKind("realism folder", "realism.json",
                      ("realism.json", "realism.md", "realism.png", "pipeline_*/*", "sim_*/*"))


#: What a realism folder holds (the output rule, :mod:`eval.outputs`): ``--out`` is replaced
#: only if it is one (or with ``--force``), never if it holds the real frames.
REALISM_FOLDER = _realism_kind()

#: The replicas :func:`run_realism` knows (``auto``: ``tum-cabinet`` for a folder named
#: ``tum_fr3_cabinet``, else ``plane``).
REPLICAS = ("auto", "tum-cabinet", "plane")

#: The cabinet of TUM fr3/cabinet in the motion capture's world (z up, floor at 0), measured
#: from the sample's readings: centre (x, y), footprint (0.84 x 0.47 m), height, yaw.
TUM_CABINET = {"center": (-1.506, 0.455), "size": (0.84, 0.47), "height_m": 0.565,
               "yaw_deg": -3.6}


def tum_cabinet_scene():
    """The replica of TUM fr3/cabinet: the floor and a box, in a room 20 m across."""
    from scenes.model import BoxObstacle, Scene

    cx, cy = TUM_CABINET["center"]
    half = 10.0
    outline = ((cx - half, cy - half), (cx + half, cy - half), (cx + half, cy + half),
               (cx - half, cy + half))
    box = BoxObstacle("cabinet", center=TUM_CABINET["center"], size=TUM_CABINET["size"],
                      height_m=TUM_CABINET["height_m"], yaw_deg=TUM_CABINET["yaw_deg"])
    return Scene("tum-fr3-cabinet-replica-v1", outline, wall_height_m=2.5, obstacles=(box,),
                 description="TUM fr3/cabinet: floor and a box for the cabinet (issue 18)")


class ReplicaViews:
    """The ideal views of a replica at the frames' poses, rendered once: depth, normals and
    the projector's visibility per frame, so each noise model (or calibration round) only
    applies its noise. ``apply(noise, seed)`` gives the same bytes as
    ``renderer.render_noisy`` of each pose (the same inputs, the same stream).

    Parameters
    ----------
    frames : RealFrames
        With poses (camera-to-world of the optical frame, world z up, floor at z = 0).
    scene : scenes.model.Scene
    backend : {"raycast", "gl"}
    """

    def __init__(self, frames: RealFrames, scene, *, backend: str = "raycast") -> None:
        from sim.render import HandheldPose, make_renderer

        if frames.poses is None:
            raise ValueError(f"{frames.source}: the replica needs the frames' poses")
        self.frames = frames
        renderer = make_renderer(scene, frames.spec, backend=backend)
        views = []
        try:
            for rotation, t in frames.poses:
                pose = HandheldPose.from_optical(t, rotation)
                depth, normals = renderer.render_with_normals(pose)
                visible = renderer.projector_visibility(pose, depth)
                views.append((depth, normals, visible))
        finally:
            close = getattr(renderer, "close", None)
            if close is not None:
                close()
        self.views = tuple(views)

    def apply(self, noise, *, seed: int = 0) -> RealFrames:
        """The frames seen through ``noise`` (frame ``k`` draws from ``default_rng([seed,
        k])``), depths float64 metres."""
        needs = noise.required_inputs()
        depths = []
        for k, (depth, normals, visible) in enumerate(self.views):
            noisy = noise.apply(depth, np.random.default_rng([seed, k]), spec=self.frames.spec,
                                normals=normals if "normals" in needs else None,
                                projector_visible=visible if "projector_visible" in needs
                                else None)
            depths.append(np.asarray(noisy, dtype=np.float64))
        return replace(self.frames, depths=tuple(depths))


def render_replica(frames: RealFrames, scene, noise, *, seed: int = 0,
                   backend: str = "raycast", progress=None) -> RealFrames:
    """The frames' poses rendered in ``scene`` through ``noise`` (frame ``k`` draws from
    ``default_rng([seed, k])``). :class:`ReplicaViews` renders once for many models.

    Parameters
    ----------
    frames : RealFrames
        With poses (camera-to-world of the optical frame, world z up, floor at z = 0).
    scene : scenes.model.Scene
    noise : NoiseModel
    seed : int
    backend : {"raycast", "gl"}
    progress : callable(done, total), optional

    Returns
    -------
    RealFrames
        The same poses, the simulated depths (float64, metres).
    """
    from sim.render import HandheldPose, make_renderer

    if frames.poses is None:
        raise ValueError(f"{frames.source}: the replica needs the frames' poses")
    renderer = make_renderer(scene, frames.spec, backend=backend)
    depths = []
    try:
        for k, (rotation, t) in enumerate(frames.poses):
            pose = HandheldPose.from_optical(t, rotation)
            depth = renderer.render_noisy(pose, noise, np.random.default_rng([seed, k]))
            depths.append(np.asarray(depth, dtype=np.float64))
            if progress is not None:
                progress(k + 1, len(frames.poses))
    finally:
        close = getattr(renderer, "close", None)
        if close is not None:
            close()
    return replace(frames, depths=tuple(depths))


# --------------------------------------------------------------------------------------------
# Targets (issue 18)


def _rel(real, sim, tolerance, floor=0.0):
    """Within ``tolerance`` of ``real`` (relative), or within ``floor`` (absolute: a value
    near 0 has no useful relative tolerance)."""
    if real is None or sim is None:
        return None
    return abs(sim - real) <= max(tolerance * abs(real), floor)


def check_targets(real: dict, sim: dict, *, tolerance: float = 0.2) -> dict:
    """Which statistics of ``sim`` are within the issue's targets of ``real``.

    Relative ``tolerance`` (0.2; 0.3 held out) for amounts (or absolutely 0.1 cm for the
    height error, 0.5 mm for the sd, 0.01 px for the pattern, where the real value is near 0),
    2 points (3 held out) for shares of pixels, 0.1 at every lag for the autocorrelations, 0.3 deg for the floor normal error's
    median. Returns ``{statistic: True / False / None (not measured)}``.
    """
    points = 0.02 if tolerance <= 0.2 else 0.03
    out = {}

    def lags(key):
        a, b = real.get(key), sim.get(key)
        if not a or not b or None in a or None in b:
            return None
        return all(abs(x - y) <= 0.1 for x, y in zip(a, b))

    def share(a, b):
        if a is None or b is None:
            return None
        return abs(a - b) <= points

    out["autocorrelation_rows"] = lags("autocorrelation_rows")
    out["autocorrelation_columns"] = lags("autocorrelation_columns")
    out["pattern_sd_px"] = _rel(real.get("pattern_sd_px"), sim.get("pattern_sd_px"), tolerance,
                                0.01)
    if "normal_error_deg" in real and "normal_error_deg" in sim:
        out["normal_error_median"] = (abs(real["normal_error_deg"]["median"]
                                          - sim["normal_error_deg"]["median"]) <= 0.3)
        out["height_error_mean"] = _rel(real["height_error_cm"]["mean"],
                                        sim["height_error_cm"]["mean"], tolerance, 0.1)
    out["within_1p5cm_2p5_3p5"] = share(real.get("within_1p5cm_2p5_3p5"),
                                        sim.get("within_1p5cm_2p5_3p5"))
    for band in ("1.8-2.5", "2.5-3.5"):
        out[f"sd_{band}"] = _rel(real.get("sd_mm", {}).get(band), sim.get("sd_mm", {}).get(band),
                                 tolerance, 0.5)
    for key in ("invalid_by_incidence", "invalid_by_range"):
        for r, m in zip(real.get(key) or [], sim.get(key) or []):
            name = f"{key}_{r['low']:g}-{r['high']:g}"
            out[name] = share(r["invalid"], m["invalid"])
    out["border_share"] = share(real.get("border_share"), sim.get("border_share"))
    out["quantisation_mm_at_2m"] = _rel(real.get("quantisation_mm_at_2m"),
                                        sim.get("quantisation_mm_at_2m"), tolerance)
    out["edge_invalid"] = share(real.get("edge_invalid"), sim.get("edge_invalid"))
    return out


#: The dropout-structure statistics' absolute tolerance where the real value is small (a
#: blob count near 0, one mesh piece): per 1000 readings, pixels, per 1000 faces, pieces.
BLOB_FLOORS = {"invalid_blobs_per_1000": 0.05, "invalid_blob_px_mean": 5.0,
               "mesh_border_per_1000_faces": 2.0, "mesh_pieces_median": 2.0}


def check_blob_targets(real: dict, sim: dict, *, tolerance: float = 0.2) -> dict:
    """Which dropout-structure statistics (session 6, :data:`eval.calibrate.BLOB_KEYS`) of
    ``sim`` are within ``tolerance`` of ``real`` (relative, or the absolute
    :data:`BLOB_FLOORS`); reported apart from the issue's statistics (:func:`check_targets`),
    whose count stays comparable with earlier rounds. ``{statistic: True / False / None}``."""
    return {key: _rel(real.get(key), sim.get(key), tolerance, BLOB_FLOORS[key])
            for key in BLOB_KEYS}


# --------------------------------------------------------------------------------------------
# The experiment


def run_realism(real_dir: str | Path, out_dir: str | Path, *,
                noises: tuple[str, ...] = ("kinect-v1-real", "kinect"),
                replica: str = "auto", seed: int = 0, backend: str = "raycast",
                pipeline: bool = False, tolerance: float | None = None,
                load_options: dict | None = None, progress=None, force: bool = False) -> dict:
    """Measure real and simulated frames side by side; write the table and the figure.

    Parameters
    ----------
    real_dir : path
        A TUM, NYU or 7-Scenes folder (:func:`eval.calibrate.load_frames`).
    out_dir : path
    noises : tuple of str
        Noise names (:func:`kinect_model.noise.noise_from_name`, presets included).
    replica : {"auto", "tum-cabinet", "plane"}
    seed : int
    backend : {"raycast", "gl"}
        The renderer of the ``tum-cabinet`` replica.
    pipeline : bool
        Also map the real and the simulated frames with ``run real-tum`` (TUM layout only).
    tolerance : float, optional
        The targets' relative tolerance (0.2 for the calibration folder, 0.3 held out); 0.2 for
        a folder named ``tum_fr3_cabinet``, else 0.3, by default.
    load_options : dict, optional
        Keywords of :func:`eval.calibrate.load_frames` (``layout``, ``depth_scale``, ...).
    progress : callable(str), optional
        Told what is being done.
    force : bool
        Replace ``out_dir`` even if it is not an earlier realism folder (``realism.json`` and
        only the files this writes). ``real_dir`` is never replaced, and the folder is built
        beside ``out_dir`` and swapped in whole (:func:`eval.outputs.building_run_dir`).

    Returns
    -------
    dict
        ``{"real": stats, "sim": {noise: stats}, "targets": {noise: {...}}, ...}``, also in
        ``realism.json``.
    """
    from kinect_model.noise import noise_from_name

    if replica not in REPLICAS:
        raise ValueError(f"replica must be one of {REPLICAS}, got {replica!r}")
    if not noises:
        raise ValueError("noises must name at least one noise model")
    models = {name: noise_from_name(name) for name in noises}
    from eval.outputs import building_run_dir, check_output_dir

    say = progress or (lambda text: None)
    real_path = Path(real_dir)
    target = Path(out_dir)
    # refused before any work: never the real frames' folder, never a folder of other files
    check_output_dir(target, REALISM_FOLDER, inputs=(real_path,), force=force)
    frames = load_frames(real_path, **(load_options or {}))
    cabinet = real_path.resolve().name == "tum_fr3_cabinet"
    if replica == "auto":
        replica = "tum-cabinet" if cabinet else "plane"
    if replica == "tum-cabinet" and (frames.poses is None or frames.world_up is None):
        raise ValueError(f"{real_path}: the tum-cabinet replica needs poses with a known up")
    tolerance = (0.2 if cabinet else 0.3) if tolerance is None else float(tolerance)
    with building_run_dir(target, REALISM_FOLDER, inputs=(real_path,), force=force) as out:
        return _run_realism(frames, real_path, out, target, models, noises, replica, seed,
                            backend, pipeline, tolerance, say)


def _run_realism(frames, real_path, out, target, models, noises, replica, seed, backend,
                 pipeline, tolerance, say) -> dict:
    """:func:`run_realism`'s work, written into ``out`` (swapped in at ``target``)."""
    say(f"measuring {len(frames.depths)} real frames")
    real = measure_statistics(frames, rng=seed)
    planes = _replica_planes(frames, real["planes"])
    scene = tum_cabinet_scene() if replica == "tum-cabinet" else None
    sims, simulated = {}, {}
    # the real frames' objects a replica lacks: left out of both sides' dropout statistics
    occluded = real_occluders(frames, real["planes"])
    views = None
    if scene is not None:
        say(f"rendering the {replica} replica at {len(frames.depths)} poses")
        views = ReplicaViews(frames, scene, backend=backend)
    for name, model in models.items():
        say(f"simulating {name} ({replica} replica)")
        if views is not None:
            sim_frames = views.apply(model, seed=seed)
        else:
            sim_frames = plane_replica_frames(frames, planes, model, seed=seed)
        simulated[name] = sim_frames
        say(f"measuring {name}")
        sims[name] = measure_statistics(sim_frames, rng=seed, occluded=occluded)
        if scene is None:
            sims[name]["edge_invalid"] = None    # a lone plane has no depth edges to compare
    summary = {
        "experiment": "realism", "real_dir": str(real_path), "n_frames": len(frames.depths),
        "replica": replica, "seed": seed, "renderer": backend if scene is not None else None,
        "tolerance": tolerance, "noises": list(noises),
        "real": _public(real), "sim": {n: _public(s) for n, s in sims.items()},
        "targets": {n: check_targets(real, s, tolerance=tolerance) for n, s in sims.items()},
        "blob_targets": {n: check_blob_targets(real, s, tolerance=tolerance)
                         for n, s in sims.items()},
        "figure": str(target / "realism.png"),
    }
    if pipeline:
        summary["pipeline"] = _pipeline(real_path, frames, simulated, out, seed, say)
    _figure(real, sims, out / "realism.png")
    write_json_atomic(out / "realism.json", summary)
    write_text_atomic(out / "realism.md", report_markdown(summary) + "\n")
    return summary


def _public(stats: dict) -> dict:
    return {k: v for k, v in stats.items() if not k.startswith("_")}


def _pipeline(real_path: Path, frames: RealFrames, simulated: dict, out: Path, seed: int,
              say) -> dict:
    """``run real-tum`` on the real folder and on each simulated one (written as TUM)."""
    from PIL import Image

    from eval.real_tum import TUM_DEPTH_SCALE, run_real_tum

    poses = real_path / "groundtruth_keyframes.txt"
    if not poses.is_file():
        raise ValueError(f"{real_path}: pipeline=True needs a TUM folder "
                         "(groundtruth_keyframes.txt)")
    results = {}
    say("mapping the real frames (run real-tum)")
    results["real"] = _pipeline_summary(run_real_tum(out / "pipeline_real", data_dir=real_path,
                                                     seed=seed, n_frames=len(frames.depths)))
    for name, sim_frames in simulated.items():
        # a preset file's path names a model too: one plain folder name for it
        label = re.sub(r"[^A-Za-z0-9_.-]+", "_", Path(name).name if name.endswith(".toml")
                       else name)
        folder = out / f"sim_{label}"
        (folder / "depth").mkdir(parents=True, exist_ok=True)
        for k, depth in enumerate(sim_frames.depths):
            raw = np.clip(np.rint(depth * TUM_DEPTH_SCALE), 0, 65535).astype(np.uint16)
            buffer = io.BytesIO()
            Image.fromarray(raw).save(buffer, format="PNG")
            write_bytes_atomic(folder / "depth" / f"{k:04d}.png", buffer.getvalue())
        shutil.copyfile(poses, folder / "groundtruth_keyframes.txt")
        say(f"mapping the {name} frames (run real-tum)")
        results[name] = _pipeline_summary(run_real_tum(out / f"pipeline_{label}",
                                                       data_dir=folder, seed=seed,
                                                       n_frames=len(frames.depths)))
    return results


def _pipeline_summary(result: dict) -> dict:
    s = result["pose_source"]
    return {"floor_height_error_cm_mean": result["floor_height"]["error_cm"]["odometry"]["mean"],
            "floor_height_error_cm_max_abs": result["floor_height"]["max_abs_error_cm"]["odometry"],
            "rpe_rotation_deg_median": result["rpe"]["rotation_error_deg"][s]["median"],
            "rpe_rotation_deg_max": result["rpe"]["rotation_error_deg"][s]["max"],
            "rotation_within_1p5deg_share": result["acceptance"]["rotation_within_1p5deg_share"]}


def report_markdown(summary: dict) -> str:
    """The report's Markdown section of a :func:`run_realism` result."""
    names = summary["noises"]
    real_rows = summary_row_values(summary["real"])
    sim_rows = {n: summary_row_values(summary["sim"][n]) for n in names}
    lines = [
        f"## Realism: {Path(summary['real_dir']).name} (issue 18)",
        "",
        f"{summary['n_frames']} real frames beside the same poses simulated against the "
        f"`{summary['replica']}` replica"
        + (f" (renderer `{summary['renderer']}`)" if summary["renderer"] else "")
        + f", seed {summary['seed']}. Statistics as `eval/calibrate.py` defines them; a "
        f"model's column is marked * where it misses the target (within "
        f"{100 * summary['tolerance']:.0f} % of the real value, shares within "
        f"{2 if summary['tolerance'] <= 0.2 else 3} points, autocorrelations 0.1 per lag, the "
        "normal error's median 0.3 deg).",
        "",
        "| statistic | real | " + " | ".join(f"`{n}`" for n in names) + " |",
        "|---|---|" + "---|" * len(names),
    ]
    keys = _target_keys()
    for row, value in real_rows.items():
        cells = []
        for n in names:
            cell = sim_rows[n].get(row, "-")
            checks = [summary["targets"][n].get(k) for k in keys.get(row, ())]
            if any(c is False for c in checks):
                cell += " *"
            cells.append(cell)
        lines.append(f"| {row} | {value} | " + " | ".join(cells) + " |")
    for n in names:
        checks = [v for v in summary["targets"][n].values() if v is not None]
        lines.append("")
        lines.append(f"`{n}`: {sum(checks)} of {len(checks)} measured statistics within target.")
    if "blob_targets" in summary:
        lines += _blob_table(summary, names)
    if "pipeline" in summary:
        p = summary["pipeline"]
        lines += ["", "The pipeline (`run real-tum`, plane poses) on the real and the simulated "
                      "frames:", "",
                  "| | " + " | ".join(p) + " |", "|---|" + "---|" * len(p)]
        for key, label in (("floor_height_error_cm_mean", "floor height error, mean (cm)"),
                           ("floor_height_error_cm_max_abs", "floor height error, max abs (cm)"),
                           ("rpe_rotation_deg_median", "RPE rotation, median (deg)"),
                           ("rpe_rotation_deg_max", "RPE rotation, max (deg)")):
            lines.append(f"| {label} | " + " | ".join(
                "-" if v[key] is None else f"{v[key]:.2f}" for v in p.values()) + " |")
    lines += ["", f"![real and simulated statistics]({Path(summary['figure']).name})"]
    return "\n".join(lines)


def _blob_table(summary: dict, names: list) -> list:
    """The dropout-structure rows (session 6), a table of their own after the issue's."""
    real_rows = blob_row_values(summary["real"])
    sim_rows = {n: blob_row_values(summary["sim"][n]) for n in names}
    intro = ("The dropout's structure (not among the issue's statistics: blobs of the plane "
             "pixels without a reading, and the plane's grid mesh; within "
             f"{100 * summary['tolerance']:.0f} % or "
             + ", ".join(f"{v:g}" for v in BLOB_FLOORS.values()) + " absolutely):")
    lines = ["", intro, "",
             "| statistic | real | " + " | ".join(f"`{n}`" for n in names) + " |",
             "|---|---|" + "---|" * len(names)]
    for label, (key, _) in BLOB_ROWS.items():
        cells = []
        for n in names:
            cell = sim_rows[n][label]
            if summary["blob_targets"][n].get(key) is False:
                cell += " *"
            cells.append(cell)
        lines.append(f"| {label} | {real_rows[label]} | " + " | ".join(cells) + " |")
    for n in names:
        checks = [v for v in summary["blob_targets"][n].values() if v is not None]
        lines += ["", f"`{n}`: {sum(checks)} of {len(checks)} dropout-structure statistics "
                      "within target."]
    return lines


def _target_keys() -> dict:
    return {
        "autocorrelation along rows, lag 1/2/4/8 px": ("autocorrelation_rows",),
        "autocorrelation along columns, lag 1/2/4/8 px": ("autocorrelation_columns",),
        "fixed pattern: sd of 16-px block means of disparity (1/8 px)": ("pattern_sd_px",),
        "floor normal error vs pose, median (max), deg": ("normal_error_median",),
        "floor height error, mean (worst), cm": ("height_error_mean",),
        "plane within 1.5 cm of its frame's plane, 2.5-3.5 m, %": ("within_1p5cm_2p5_3p5",),
        "sd of plane residual, 1.8-2.5 / 2.5-3.5 m, mm": ("sd_1.8-2.5", "sd_2.5-3.5"),
        "invalid at incidence 70-75 / 75-80 / > 80 deg, %": (
            "invalid_by_incidence_70-75", "invalid_by_incidence_75-80",
            "invalid_by_incidence_80-90"),
        "invalid at 3.5-4.5 / 4.5-6 m, %": ("invalid_by_range_3.5-4.5",
                                            "invalid_by_range_4.5-6"),
        "always-invalid registration border, % of image": ("border_share",),
        "quantisation at 2 m, mm": ("quantisation_mm_at_2m",),
        "invalid near depth edges, %": ("edge_invalid",),
    }


def _figure(real: dict, sims: dict, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(15, 9), dpi=90)
    FigureCanvasAgg(figure)
    series = {"real": real, **sims}
    colours = dict(zip(series, ("black", "tab:red", "tab:blue", "tab:green", "tab:orange")))
    ax = figure.add_subplot(2, 3, 1)
    for name, stats in series.items():
        curve = [(0.5 * (e["low_m"] + e["high_m"]), e["sd_mm"])
                 for e in stats.get("curves", {}).get("sd_vs_depth", []) if e["sd_mm"] is not None]
        if curve:
            ax.plot(*zip(*curve), "o-", color=colours[name], label=name)
    ax.set(xlabel="depth (m)", ylabel="sd of plane residual (mm)", title="sd vs range")
    ax.legend(fontsize="small")
    ax = figure.add_subplot(2, 3, 2)
    for name, stats in series.items():
        for key, style in (("autocorrelation_rows", "-"), ("autocorrelation_columns", "--")):
            values = stats.get("curves", {}).get(key)
            if values:
                lags = [k + 1 for k, v in enumerate(values) if v is not None]
                ax.plot(lags, [v for v in values if v is not None], style, color=colours[name],
                        label=f"{name}, {key.split('_')[1]}")
    ax.set(xlabel="lag (px)", ylabel="autocorrelation", title="autocorrelation vs lag")
    ax.axhline(0, color="grey", linewidth=0.5)
    ax.legend(fontsize="x-small")
    for index, (key, label) in enumerate((("invalid_vs_incidence", "incidence (deg)"),
                                          ("invalid_vs_range", "depth (m)"))):
        ax = figure.add_subplot(2, 3, 3 + index)
        for name, stats in series.items():
            curve = [(0.5 * (e["low"] + e["high"]), 100 * e["invalid"])
                     for e in stats.get("curves", {}).get(key, []) if e["invalid"] is not None]
            if curve:
                ax.plot(*zip(*curve), "o-", color=colours[name], label=name, markersize=3)
        ax.set(xlabel=label, ylabel="plane pixels without a reading (%)",
               title=f"dropout vs {label.split(' ')[0]}")
        ax.legend(fontsize="small")
    first = next(iter(sims), None)
    images = [("real", real)] + ([(first, sims[first])] if first else [])
    limit = max([np.nanmax(np.abs(np.array(s.get("pattern_blocks_px", [[np.nan]]), float)))
                 for _, s in images if np.isfinite(np.array(s.get("pattern_blocks_px",
                                                                  [[np.nan]]), float)).any()]
                or [1.0])
    for index, (name, stats) in enumerate(images):
        ax = figure.add_subplot(2, 3, 5 + index)
        blocks = np.array(stats.get("pattern_blocks_px", [[np.nan]]), dtype=float)
        shown = ax.imshow(8 * blocks, cmap="RdBu_r", vmin=-8 * limit, vmax=8 * limit)
        ax.set(title=f"fixed pattern, {name} (1/8 px)", xlabel="16-px block", ylabel="block")
        figure.colorbar(shown, ax=ax, shrink=0.8)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    write_bytes_atomic(path, buffer.getvalue())


def _finite(value) -> bool:
    return value is not None and math.isfinite(value)
