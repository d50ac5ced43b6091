"""``floorbench calibrate``: fit the issue-18 noise model to real depth frames, write a preset."""

from __future__ import annotations

import datetime
from pathlib import Path

from eval.commands.common import console, progress_bar
from eval.outputs import add_force_option, check_output_file, is_json_with

#: What the preset file's header says about how it was made.
_HEADER = """Kinect v1 noise preset calibrated on real depth frames by `floorbench calibrate`.
Source: {source} ({n} frames{every}; layout {layout}), seed {seed}, {iterations} rounds.
Made by: floorbench calibrate {command}
The statistics (eval/calibrate.py) were measured on the real frames with the project's
plane fitting (mapping.ransac), then the model was fitted by simulating each frame's
replica ({replica}) at the frame's real pose and updating the parameters from the ratio of
real to simulated statistics; border and dropout were fitted directly first. [calibration] lists the
real and the calibrated statistics."""


def _refuse_existing_input_files(real_dir, targets) -> None:
    """An existing file inside the frames' folder is one of the inputs (a depth frame, the
    poses): never overwritten, even with ``--force``."""
    from eval.outputs import OutputError

    folder = Path(real_dir).resolve()
    for option, target in targets:
        if target is None or not Path(target).exists():
            continue
        resolved = Path(target).resolve()
        if resolved.is_relative_to(folder):
            raise OutputError(f"{option} {str(target)!r} is a file of the input folder "
                              f"{str(real_dir)!r}: an input is never overwritten; write "
                              "somewhere else")


def is_calibrated_preset(path) -> bool:
    """Whether ``path`` is a preset this command wrote: TOML with a ``[noise]`` table and a
    ``[calibration]`` table (the shipped ``kinect-v1-real.toml`` is one)."""
    import tomllib

    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False
    return isinstance(data.get("noise"), dict) and isinstance(data.get("calibration"), dict)


def _load_options(args) -> dict:
    return {"layout": args.layout, "depth_scale": args.depth_scale,
            "intrinsics": None if args.intrinsics is None else tuple(args.intrinsics),
            "world_up": "layout" if args.world_up is None else
            (None if args.world_up == "none" else args.world_up),
            "pgm_byte_order": args.pgm_byte_order, "min_range_m": args.min_range,
            "max_range_m": args.max_range, "max_frames": args.max_frames}


def _stats_table(stats: dict) -> dict:
    from eval.calibrate import BLOB_KEYS

    out = {"n_frames": stats["n_frames"], "border_share": stats["border_share"]}
    for key in ("autocorrelation_rows", "autocorrelation_columns"):
        if stats.get(key):
            out[key] = [round(v, 4) for v in stats[key]]
    for key in ("pattern_sd_px", "within_1p5cm_2p5_3p5", "quantisation_mm_at_2m",
                "edge_invalid", *BLOB_KEYS):
        if stats.get(key) is not None:
            out[key] = round(stats[key], 5)
    for band, value in (stats.get("sd_mm") or {}).items():
        if value is not None:
            out[f"sd_mm_{band}"] = round(value, 3)
    if "normal_error_deg" in stats:
        out["normal_error_deg_median"] = round(stats["normal_error_deg"]["median"], 4)
        out["height_error_cm_mean"] = round(stats["height_error_cm"]["mean"], 4)
    planes = stats.get("disparity_plane_px")
    if planes:
        for key in ("offset", "tilt_x", "tilt_y"):
            out[f"disparity_{key}_px_mean"] = round(planes[key]["mean"], 4)
            out[f"disparity_{key}_px_sd"] = round(planes[key]["sd"], 4)
    for key in ("invalid_by_incidence", "invalid_by_range"):
        for entry in stats.get(key) or []:
            if entry["invalid"] is not None:
                out[f"{key}_{entry['low']:g}-{entry['high']:g}"] = round(entry["invalid"], 4)
    return out


def run(args) -> int:
    from dataclasses import replace

    from eval.atomic import write_json_atomic, write_text_atomic
    from eval.calibrate import blob_row_values, calibrate_noise, load_frames, summary_row_values
    from kinect_model.noise import noise_to_toml

    if args.every < 1:
        raise ValueError(f"--every must be >= 1, got {args.every}")
    if args.blob_px is not None and not args.blob_px >= 0:
        raise ValueError(f"--blob-px must be >= 0 (0: independent dropout), got {args.blob_px}")
    # the output rule (eval/outputs.py), before any work: a preset replaces only an earlier
    # preset of this command (or anything with --force), never the frames it reads
    out = check_output_file(args.out, inputs=(args.real_dir,), force=args.force,
                            is_previous=is_calibrated_preset)
    json_out = None if args.json is None else check_output_file(
        args.json, inputs=(args.real_dir,), force=args.force, what="--json",
        is_previous=is_json_with("real", "simulated", "noise"))
    if json_out is not None and Path(json_out).resolve() == Path(out).resolve():
        raise ValueError(f"--json {str(args.json)!r} is the --out file: give another name")
    _refuse_existing_input_files(args.real_dir, (("--out", out), ("--json", json_out)))
    frames = load_frames(args.real_dir, **_load_options(args))
    if args.every > 1:
        frames = replace(frames, depths=frames.depths[::args.every],
                         names=frames.names[::args.every],
                         poses=None if frames.poses is None else frames.poses[::args.every])
    simulate = None
    replica = args.replica
    if replica == "auto":
        replica = ("tum-cabinet" if Path(args.real_dir).resolve().name == "tum_fr3_cabinet"
                   and frames.poses is not None and frames.world_up is not None else "plane")
    if replica == "tum-cabinet":
        from eval.realism import ReplicaViews, tum_cabinet_scene

        views = ReplicaViews(frames, tum_cabinet_scene(), backend=args.renderer)

        def simulate(model, seed=args.seed):
            return views.apply(model, seed=seed)

    with progress_bar("calibrate", args.iterations + 1) as update:
        noise, real, sim = calibrate_noise(frames, iterations=args.iterations, seed=args.seed,
                                           progress=update, simulate=simulate,
                                           dropout=args.dropout, blob_px=args.blob_px)
    out = Path(out)
    header = _HEADER.format(
        source=Path(args.real_dir).name, n=len(frames.depths),
        every=f", every {args.every}th" if args.every > 1 else "",
        layout=args.layout or "detected", seed=args.seed, iterations=args.iterations,
        replica=replica,
        command=_command_line(args))
    extra = {"calibration": {"source": str(args.real_dir), "frames": len(frames.depths),
                             "date": datetime.date.today().isoformat(),
                             "real": _stats_table(real), "simulated": _stats_table(sim)}}
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, noise_to_toml(noise, header=header, extra=extra))
    if json_out is not None:
        write_json_atomic(Path(json_out), {
            "real": {k: v for k, v in real.items() if not k.startswith("_")},
            "simulated": {k: v for k, v in sim.items() if not k.startswith("_")},
            "noise": noise.to_dict()})
    rows_real, rows_sim = summary_row_values(real), summary_row_values(sim)
    # the dropout's structure (session 6) after the statistics
    rows_real.update(blob_row_values(real))
    rows_sim.update(blob_row_values(sim))
    console.print(f"calibrated on {len(frames.depths)} frames of {args.real_dir}; wrote {out}")
    for key, value in rows_real.items():
        console.print(f"  {key}: real {value}, calibrated {rows_sim.get(key, '-')}")
    return 0


def _command_line(args) -> str:
    """The options that made the preset (paths as given, no output paths)."""
    parts = [str(args.real_dir)]
    for flag, value in (("--layout", args.layout), ("--depth-scale", args.depth_scale),
                        ("--world-up", args.world_up), ("--max-frames", args.max_frames)):
        if value is not None:
            parts += [flag, str(value)]
    if args.intrinsics is not None:
        parts += ["--intrinsics", *(f"{v:g}" for v in args.intrinsics)]
    parts += ["--every", str(args.every), "--iterations", str(args.iterations),
              "--replica", str(args.replica), "--seed", str(args.seed)]
    if args.dropout != "logistic":
        parts += ["--dropout", args.dropout]
    if args.blob_px is not None:
        parts += ["--blob-px", f"{args.blob_px:g}"]
    return " ".join(parts)


def add_common_real_options(p) -> None:
    """The frame-reading options shared with ``realism`` (import-depth's, with the layouts'
    defaults)."""
    p.add_argument("real_dir", help="a TUM (depth/ + groundtruth_keyframes.txt), NYU (depth/ + "
                                    "pose.txt) or 7-Scenes (frame-*.depth.png) folder")
    p.add_argument("--layout", choices=["tum", "nyu", "7scenes"], default=None,
                   help="folder layout (default: detected)")
    p.add_argument("--depth-scale", type=float, default=None, metavar="UNITS",
                   help="stored units per metre (default: the layout's, TUM 5000, else 1000)")
    p.add_argument("--intrinsics", type=float, nargs=4, default=None,
                   metavar=("FX", "FY", "CX", "CY"),
                   help="pinhole intrinsics, pixels (default: the layout's sample camera)")
    p.add_argument("--world-up", choices=["+x", "-x", "+y", "-y", "+z", "-z", "none"],
                   default=None, help="the pose world's up axis (default: the layout's, TUM "
                                      "+z; none: unknown, the largest plane is measured)")
    p.add_argument("--pgm-byte-order", choices=["big", "little"], default="big")
    p.add_argument("--min-range", type=float, default=0.35, metavar="M")
    p.add_argument("--max-range", type=float, default=8.0, metavar="M")
    p.add_argument("--max-frames", type=int, default=None, metavar="N",
                   help="only the first N frames")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "calibrate", help="fit the Kinect noise model to real depth frames; write a preset",
        description="Measure the statistics of issue 18 (correlated error, fixed disparity "
                    "pattern, dropout by incidence and range, registration border, ...) on real "
                    "depth frames and fit the full noise model to them; write a TOML noise "
                    "preset (the shipped kinect-v1-real was made with: floorbench calibrate "
                    "../shared/realdata/tum_fr3_cabinet --out "
                    "kinect_model/presets/kinect-v1-real.toml --iterations 6; --dropout table "
                    "fits a keep chance per incidence x range cell instead, which matched the "
                    "TUM sample no better and the held-out sequences worse).")
    add_common_real_options(p)
    p.add_argument("--out", required=True,
                   help="the preset file to write (.toml; replaces only an earlier preset of "
                        "this command, or anything with --force, never an input)")
    add_force_option(p)
    p.add_argument("--every", type=int, default=1, metavar="N",
                   help="use every Nth frame (default 1: all)")
    p.add_argument("--iterations", type=int, default=5, metavar="N",
                   help="rounds of simulate-measure-update (default 5)")
    p.add_argument("--json", default=None,
                   help="also write the statistics as JSON here (replaces only an earlier one, "
                        "or anything with --force)")
    p.add_argument("--replica", choices=["auto", "tum-cabinet", "plane"], default="auto",
                   help="what the model is simulated against: tum-cabinet (floor + box, "
                        "rendered), plane (each frame's plane, analytic); default auto: "
                        "tum-cabinet for tum_fr3_cabinet, else plane")
    p.add_argument("--renderer", choices=["raycast", "gl"], default="raycast",
                   help="depth backend of the tum-cabinet replica (default raycast)")
    p.add_argument("--dropout", choices=["logistic", "full", "table"], default="logistic",
                   help="the dropout fitted: logistic in incidence and range (default); full: "
                        "also the angle's ceiling and the image corners' fall-off; table: a "
                        "keep chance per incidence x range cell, fitted to the real frames "
                        "(cells with too few real readings keep the logistic curves' chance)")
    p.add_argument("--blob-px", type=float, default=None, metavar="PX",
                   help="the dropout's blob scale to start from, pixels (fitted to the real "
                        "frames' count of invalid blobs); 0: independent per-pixel dropout, "
                        "not fitted (default 8)")
    p.set_defaults(func=run)
