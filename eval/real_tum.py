"""The ``real-tum`` experiment: the pipeline on real Kinect v1 captures (TUM RGB-D fr3/cabinet).

``run_real_tum(out_dir, pose_source="planes", seed=0)`` imports the 58 keyframes of
``tum_fr3_cabinet`` (motion-capture poses, world z up, the floor near z = 0), maps them twice —
with the motion-capture poses as odometry (``pose_source="odometry"``) and with the pose from
the planes (``pose_source``, the motion capture then only the prior for what the planes leave
open) — and reports:

* the floor-plane height error per frame: the floor plane's distance from the sensor
  (``sensor_height_m``) minus the motion capture's camera height ``tz``;
* the relative pose error of the pose each frame was merged with, per consecutive pair, as evo's
  RPE reports it (delta 1 frame): ``E = (Q_a^-1 Q_b)^-1 (P_a^-1 P_b)`` with ``Q`` the motion
  capture and ``P`` the estimate; rotation error = the angle of ``E``, translation error =
  ``|t(E)|``;
* a picture of the mapped floor around the cabinet (``real_tum.png``).

Outputs in ``out_dir``: ``capture/`` (the imported frames), ``map_odometry/``,
``map_<pose_source>/``, ``real_tum.json`` (the returned dict), ``real_tum.md`` (the report
section) and ``real_tum.png``.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from eval.atomic import write_bytes_atomic, write_json_atomic, write_text_atomic

__all__ = [
    "DEFAULT_DATA_DIR",
    "TUM_INTRINSICS",
    "relative_pose_errors",
    "report_section",
    "run_real_tum",
]

#: The shared sample (README in /work/shared/realdata/).
DEFAULT_DATA_DIR = Path(__file__).resolve().parents[2] / "shared" / "realdata" / "tum_fr3_cabinet"
#: fx, fy, cx, cy of the TUM fr3 Kinect, pixels.
TUM_INTRINSICS = (535.4, 539.2, 320.1, 247.6)
TUM_DEPTH_SCALE = 5000.0

#: The acceptance limits of issue 11.
FLOOR_HEIGHT_LIMIT_CM = 3.0
ROTATION_LIMIT_DEG = 1.5
ROTATION_SHARE = 0.8

_OPTICAL_TO_KINECT = np.diag([1.0, -1.0, -1.0])


def _quaternion_matrix(q) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _angle_deg(rotation: np.ndarray) -> float:
    return math.degrees(math.acos(float(np.clip((np.trace(rotation) - 1) / 2, -1, 1))))


def relative_pose_errors(capture_frames: list[dict], map_frames: list[dict]) -> list[dict]:
    """Per consecutive used pair, the error of the relative pose the map used (evo's RPE).

    Parameters
    ----------
    capture_frames : list of dict
        ``capture.json``'s ``frames`` with ``pose_world`` (``t``, ``q``: camera-to-world of the
        optical frame).
    map_frames : list of dict
        ``map.json``'s ``frames`` (``pose.relative_camera`` in Kinect axes).

    Returns
    -------
    list of dict
        ``{"frame", "previous", "rotation_error_deg", "translation_error_m",
        "rotation_from", "translation_from", "true_rotation_deg"}``.
    """
    index = {f["file"]: k for k, f in enumerate(map_frames)}
    out = []
    for k, frame in enumerate(map_frames):
        pose = frame.get("pose")
        if pose is None or frame.get("skipped") is not None:
            continue
        j = index[pose["previous_file"]]
        worlds = []
        for m in (j, k):
            entry = capture_frames[m].get("pose_world")
            if entry is None:
                raise ValueError(f"capture frames[{m}] has no pose_world")
            worlds.append((_quaternion_matrix(entry["q"]) @ _OPTICAL_TO_KINECT,
                           np.asarray(entry["t"], dtype=np.float64)))
        (ra, ta), (rb, tb) = worlds
        r_true, t_true = ra.T @ rb, ra.T @ (tb - ta)
        r_est = np.asarray(pose["relative_camera"]["rotation"], dtype=np.float64)
        t_est = np.asarray(pose["relative_camera"]["translation_m"], dtype=np.float64)
        out.append({"frame": k, "previous": j,
                    "rotation_error_deg": _angle_deg(r_true.T @ r_est),
                    "translation_error_m": float(np.linalg.norm(r_true.T @ (t_est - t_true))),
                    "true_rotation_deg": _angle_deg(r_true),
                    "rotation_from": pose["rotation_from"],
                    "translation_from": pose["translation_from"]})
    return out


def _floor_heights(capture_frames: list[dict], map_frames: list[dict]) -> list[dict]:
    out = []
    for k, (cap, frame) in enumerate(zip(capture_frames, map_frames)):
        if frame.get("skipped") is not None or cap.get("height_m") is None:
            continue
        out.append({"frame": k, "floor_m": frame["sensor_height_m"], "tz_m": cap["height_m"],
                    "error_cm": 100.0 * (frame["sensor_height_m"] - cap["height_m"]),
                    "levelling": frame["levelling"]})
    return out


def _import(data_dir: Path, capture: Path, n_frames: int | None) -> None:
    from kinect_model.importer import import_depth, list_depth_images
    from kinect_model.spec import KinectSpec

    images = list_depth_images(data_dir / "depth")
    poses = data_dir / "groundtruth_keyframes.txt"
    if n_frames is not None:
        images = images[:n_frames]
        lines = [line for line in poses.read_text().splitlines()
                 if line.strip() and not line.startswith("#")][:n_frames]
        capture.parent.mkdir(parents=True, exist_ok=True)
        subset = capture.parent / "groundtruth_subset.txt"
        subset.write_text("\n".join(lines) + "\n")
        poses = subset
    spec = KinectSpec.from_intrinsics(640, 480, *TUM_INTRINSICS, min_range_m=0.35,
                                      max_range_m=8.0)
    import_depth(images, capture, spec=spec, depth_scale=TUM_DEPTH_SCALE, poses=poses,
                 world_up="+z")


def _summary(values: list[float]) -> dict:
    array = np.asarray(values, dtype=np.float64)
    if len(array) == 0:
        return {"n": 0, "mean": None, "median": None, "rmse": None, "max": None}
    return {"n": len(array), "mean": float(array.mean()),
            "median": float(np.median(array)), "rmse": float(np.sqrt(np.mean(array ** 2))),
            "max": float(array.max())}


def run_real_tum(out_dir: str | Path, *, pose_source: str = "planes", seed: int = 0,
                 progress: Callable[[int, int], None] | None = None,
                 data_dir: str | Path | None = None, n_frames: int | None = None,
                 params=None) -> dict:
    """Map tum_fr3_cabinet with the motion capture and with ``pose_source``; score both.

    Parameters
    ----------
    out_dir : path
    pose_source : {"planes", "icp"}
        The plane-based pose to compare with the motion capture.
    seed : int
        RANSAC's seed.
    progress : callable(done, total), optional
        Called after each mapped frame of both maps (``total`` = 2 x frames).
    data_dir : path, optional
        The ``tum_fr3_cabinet`` folder (``depth/``, ``groundtruth_keyframes.txt``);
        :data:`DEFAULT_DATA_DIR` by default.
    n_frames : int, optional
        Only the first ``n_frames`` keyframes (tests; all 58 by default).
    params : PipelineParams, optional
        Mapping parameters (the thesis's experiment 2 by default); ``pose_source`` and
        ``seed`` are set from the arguments.

    Returns
    -------
    dict
        ``{"floor_height", "rpe", "acceptance", "maps", ...}`` (also in ``real_tum.json``).
    """
    from mapping.map_io import write_map
    from mapping.params import PipelineParams
    from mapping.pipeline import map_capture

    if pose_source not in ("planes", "icp"):
        raise ValueError(f"pose_source must be 'planes' or 'icp', got {pose_source!r}")
    if n_frames is not None and (isinstance(n_frames, bool) or not isinstance(n_frames, int)
                                 or n_frames < 2):
        raise ValueError(f"n_frames must be an integer >= 2, got {n_frames!r}")
    data = Path(DEFAULT_DATA_DIR if data_dir is None else data_dir)
    if not (data / "depth").is_dir():
        from kinect_model.errors import CaptureError

        raise CaptureError(f"{data}: no depth/ folder (the tum_fr3_cabinet sample)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    capture = out / "capture"
    _import(data, capture, n_frames)
    manifest = json.loads((capture / "capture.json").read_text())
    n = len(manifest["frames"])

    base = PipelineParams() if params is None else params
    maps, results = {}, {}
    for offset, source in enumerate(("odometry", pose_source)):
        p = dataclasses.replace(base, pose_source=source, seed=seed)

        def step(k, total, offset=offset):
            if progress is not None:
                progress(offset * total + k + 1, 2 * total)

        result = map_capture(capture, p, progress=step)
        folder = out / f"map_{source}"
        write_map(result, folder, capture_dir=str(capture))
        maps[source] = json.loads((folder / "map.json").read_text())
        results[source] = result

    floor = {s: _floor_heights(manifest["frames"], maps[s]["frames"]) for s in maps}
    rpe = {s: relative_pose_errors(manifest["frames"], maps[s]["frames"]) for s in maps}
    plane_rpe = rpe[pose_source]
    rot = [r["rotation_error_deg"] for r in plane_rpe]
    from_planes = [r for r in plane_rpe if r["rotation_from"] != "odometry"]
    share = float(np.mean(np.asarray(rot) <= ROTATION_LIMIT_DEG)) if rot else 0.0
    share_planes = (float(np.mean([r["rotation_error_deg"] <= ROTATION_LIMIT_DEG
                                   for r in from_planes])) if from_planes else None)
    worst_floor = {s: max((abs(f["error_cm"]) for f in floor[s]), default=None) for s in floor}
    summary = {
        "experiment": "real-tum", "data_dir": str(data), "n_frames": n, "seed": seed,
        "pose_source": pose_source,
        "n_frames_used": {s: maps[s]["n_frames_used"] for s in maps},
        "floor_height": {"per_frame": floor,
                         "max_abs_error_cm": worst_floor,
                         "error_cm": {s: _summary([f["error_cm"] for f in floor[s]])
                                      for s in floor}},
        "rpe": {"per_pair": rpe,
                "rotation_error_deg": {s: _summary([r["rotation_error_deg"] for r in rpe[s]])
                                       for s in rpe},
                "translation_error_m": {s: _summary([r["translation_error_m"] for r in rpe[s]])
                                        for s in rpe},
                "pairs_rotation_from_planes": len(from_planes),
                "pairs": len(plane_rpe)},
        "acceptance": {
            "floor_height_within_3cm_every_frame": (worst_floor[pose_source] is not None and
                                                    worst_floor[pose_source] <= 3.0 and
                                                    worst_floor["odometry"] <= 3.0),
            "rotation_within_1p5deg_share": share,
            "rotation_within_1p5deg_share_rotation_from_planes": share_planes,
            "rotation_within_1p5deg_on_80pct": share >= ROTATION_SHARE,
        },
        "floor_area_m2": {s: maps[s]["floor_area_m2"] for s in maps},
        "maps": {s: str(out / f"map_{s}") for s in maps},
        "figure": str(out / "real_tum.png"),
    }
    _figure(results, out / "real_tum.png", pose_source)
    write_json_atomic(out / "real_tum.json", summary)
    write_text_atomic(out / "real_tum.md", report_section(summary) + "\n")
    return summary


def report_section(summary: dict) -> str:
    """The report's Markdown section for a :func:`run_real_tum` result."""
    s = summary["pose_source"]
    fh, rpe, acc = summary["floor_height"], summary["rpe"], summary["acceptance"]

    def num(value, fmt="{:.2f}"):
        return "-" if value is None else fmt.format(value)

    lines = [
        "## Real data: TUM RGB-D fr3/cabinet (issue 11)",
        "",
        f"{summary['n_frames']} real Kinect v1 keyframes, motion-capture poses; mapped with "
        f"the motion capture as odometry and with `--pose {s}` (the motion capture only as "
        "the prior for what the planes leave open). Relative pose error per consecutive pair "
        "as evo's RPE (delta 1 frame).",
        "",
        "| | motion capture | planes |",
        "|---|---|---|",
        f"| frames used | {summary['n_frames_used']['odometry']} | "
        f"{summary['n_frames_used'][s]} |",
        f"| floor height error, max abs (cm) | {num(fh['max_abs_error_cm']['odometry'])} | "
        f"{num(fh['max_abs_error_cm'][s])} |",
        f"| floor height error, mean (cm) | {num(fh['error_cm']['odometry']['mean'])} | "
        f"{num(fh['error_cm'][s]['mean'])} |",
        f"| RPE rotation, median / max (deg) | "
        f"{num(rpe['rotation_error_deg']['odometry']['median'])} / "
        f"{num(rpe['rotation_error_deg']['odometry']['max'])} | "
        f"{num(rpe['rotation_error_deg'][s]['median'])} / "
        f"{num(rpe['rotation_error_deg'][s]['max'])} |",
        f"| RPE translation, median / max (cm) | "
        f"{num(_cm(rpe['translation_error_m']['odometry']['median']))} / "
        f"{num(_cm(rpe['translation_error_m']['odometry']['max']))} | "
        f"{num(_cm(rpe['translation_error_m'][s]['median']))} / "
        f"{num(_cm(rpe['translation_error_m'][s]['max']))} |",
        f"| floor area (m²) | {num(summary['floor_area_m2']['odometry'])} | "
        f"{num(summary['floor_area_m2'][s])} |",
        "",
        f"Pairs whose rotation about the vertical came from matched walls: "
        f"{rpe['pairs_rotation_from_planes']} of {rpe['pairs']} (the others took it from the "
        "prior; their tilt and roll still come from the floor).",
        f"Rotation within {ROTATION_LIMIT_DEG} deg of the motion capture on "
        f"{100 * acc['rotation_within_1p5deg_share']:.0f} % of the pairs "
        f"(acceptance: >= {100 * ROTATION_SHARE:.0f} %; on the pairs rotated by the planes: "
        f"{num(_pct(acc['rotation_within_1p5deg_share_rotation_from_planes']), '{:.0f}')} %). "
        f"Floor height within {FLOOR_HEIGHT_LIMIT_CM:g} cm on every frame: "
        f"{'yes' if acc['floor_height_within_3cm_every_frame'] else 'no'}.",
        "",
        f"![mapped floor around the cabinet]({Path(summary['figure']).name})",
    ]
    return "\n".join(lines)


def _cm(value):
    return None if value is None else 100.0 * value


def _pct(value):
    return None if value is None else 100.0 * value


def _figure(results: dict, path: Path, pose_source: str) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure

    figure = Figure(figsize=(12, 5.5), dpi=100)
    FigureCanvasAgg(figure)
    for k, (source, label) in enumerate((("odometry", "motion-capture poses"),
                                         (pose_source, f"pose from planes ({pose_source})"))):
        result = results[source]
        axes = figure.add_subplot(1, 2, k + 1)
        axes.imshow(result.raster.mask, cmap=ListedColormap(["#f0f0f0", "#9ecae1"]),
                    extent=result.raster.extent, origin="upper", interpolation="nearest",
                    vmin=0, vmax=1)
        contour = np.asarray(result.contour_m)
        axes.plot(contour[:, 0], contour[:, 1], color="tab:red", linewidth=1.0,
                  label="floor contour")
        for h, hole in enumerate(result.contour_holes_m):
            axes.plot(hole[:, 0], hole[:, 1], color="tab:purple", linewidth=1.0,
                      label="holes (the cabinet)" if h == 0 else None)
        for w, segment in enumerate(result.wall_segments_m):
            axes.plot(segment[:, 0], segment[:, 1], color="black", linewidth=2.0,
                      label="vertical planes (merged)" if w == 0 else None)
        used = [f for f in result.frames if f.skipped is None]
        xy = np.array([f.translation_m for f in used])
        axes.plot(xy[:, 0], xy[:, 1], ".-", color="tab:green", markersize=3, linewidth=0.7,
                  label="sensor")
        axes.set_aspect("equal")
        axes.set_xlabel("x (m), map frame")
        axes.set_ylabel("y (m)")
        axes.set_title(f"{label}: {result.floor_area_m2:.2f} m², {len(used)} frames")
        axes.legend(loc="best", fontsize="x-small")
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    write_bytes_atomic(path, buffer.getvalue())
