"""The ``floorbench`` command line: one entry point, a sub-command per job.

Errors a user can cause (a bad file, a bad parameter) are :class:`FloorbenchError` or
``ValueError``; each becomes one line on stderr and exit code 2. Anything else is a bug: exit
code 1 and a hint to re-run with ``--debug`` for the traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

from rich.console import Console  # noqa: E402
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn  # noqa: E402
from rich.progress import TimeElapsedColumn  # noqa: E402
from rich.table import Table  # noqa: E402

from kinect_model.errors import FloorbenchError  # noqa: E402

__all__ = ["main", "build_parser"]

console = Console(stderr=False, highlight=False)
err_console = Console(stderr=True, highlight=False)

EXIT_USAGE = 2
EXIT_BUG = 1


def _resolution(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}")
    if width < 2 or height < 2:
        raise argparse.ArgumentTypeError(f"resolution must be at least 2x2, got {text!r}")
    return width, height


@contextmanager
def _progress(description: str, total: int, *, enabled: bool = True):
    """A progress bar; yields ``update(done, total)``."""
    if not enabled:
        yield lambda done, total: None
        return
    columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn()]
    with Progress(*columns, console=err_console, transient=True) as progress:
        task = progress.add_task(description, total=total)
        yield lambda done, total_: progress.update(task, completed=done, total=total_)


# ----------------------------------------------------------------------------- sub-commands

def _load_scene(args):
    from scenes.builtin import get_scene
    from scenes.io import load_scene_file

    if getattr(args, "scene_file", None):
        return load_scene_file(args.scene_file)
    return get_scene(args.scene)


def _noise(args):
    from kinect_model.noise import noise_from_name

    if args.noise == "gaussian":
        return noise_from_name("gaussian", sigma_m=args.noise_sigma)
    return noise_from_name(args.noise)


def _spec(args, overrides: dict | None = None):
    from dataclasses import replace

    from kinect_model.spec import KinectSpec

    width, height = args.resolution
    return replace(KinectSpec().with_resolution(width, height), **(overrides or {}))


def cmd_scenes(args) -> int:
    from scenes.builtin import get_scene, list_scenes

    table = Table(title="Built-in scenes")
    for column in ("name", "frames", "obstacles", "description"):
        table.add_column(column)
    for name in list_scenes():
        scene = get_scene(name)
        table.add_row(scene.name, str(len(scene.trajectory().poses)), str(len(scene.obstacles)),
                      scene.description)
    console.print(table)
    return 0


def _do_capture(scene, out: Path, args, *, sensor: dict | None = None, quiet: bool = False):
    from sim.capture import write_capture

    n = len(scene.trajectory(args.trajectory).poses)
    with _progress(f"capture {scene.name}", n, enabled=not quiet) as update:
        return write_capture(scene, out, spec=_spec(args, sensor), trajectory=args.trajectory,
                             noise=_noise(args), seed=args.seed,
                             encoding="ascii" if args.ascii else "binary_little_endian",
                             progress=update)


def cmd_capture(args) -> int:
    scene = _load_scene(args)
    summary = _do_capture(scene, Path(args.out), args)
    console.print(f"wrote {summary.n_frames} frames of {scene.name} to {summary.path} "
                  f"({sum(summary.n_faces)} faces in all)")
    return 0


def _map_params(args, base: dict | None = None):
    from mapping.params import PipelineParams

    data = PipelineParams().to_dict()
    for section, values in (base or {}).items():
        data[section].update(values)
    overrides = {
        ("decimation", "target_faces"): getattr(args, "faces", None),
        ("ransac", "distance_threshold_m"): getattr(args, "ransac_threshold", None),
        ("ransac", "min_consensus_fraction"): getattr(args, "ransac_fraction", None),
        ("region_growing", "normal_threshold"): getattr(args, "normal_threshold", None),
        ("raster", "pixel_size_m"): getattr(args, "pixel_size", None),
    }
    for (section, key), value in overrides.items():
        if value is not None:
            data[section][key] = value
    if getattr(args, "rotation", None):
        data["rotation_source"] = args.rotation
    data["seed"] = args.seed
    return PipelineParams.from_dict(data)


def _do_map(capture: Path, out: Path, params, *, quiet: bool = False):
    from mapping.pipeline import map_capture, write_map

    with _progress(f"map {capture.name}", 1, enabled=not quiet) as update:
        result = map_capture(capture, params, progress=update)
    write_map(result, out)
    return result


def cmd_map(args) -> int:
    result = _do_map(Path(args.capture), Path(args.out), _map_params(args))
    console.print(f"mapped {len(result.frames)} frames: floor area {result.floor_area_m2:.2f} m², "
                  f"contour of {len(result.contour_m)} points -> {args.out}/map.json, map.png")
    for warning in result.warnings:
        err_console.print(f"warning: {warning}")
    return 0


def cmd_score(args) -> int:
    from eval.atomic import write_json_atomic
    from eval.score import score_capture_map

    score = score_capture_map(args.capture, args.map)
    out = Path(args.out) if args.out else Path(args.map) / "metrics.json"
    write_json_atomic(out, score.to_dict())
    console.print(f"contour_error_cm {score.contour_error_cm:.2f}  iou {score.iou:.3f}  "
                  f"-> {out}")
    return 0


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3f}" if abs(value) < 10 else f"{value:.2f}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


def cmd_run(args) -> int:
    from eval.atomic import write_json_atomic
    from eval.experiments import get_experiment
    from eval.score import score_capture_map
    from scenes.builtin import get_scene

    experiment = get_experiment(args.experiment)
    out = Path(args.out) if args.out else Path("floorbench-out") / experiment.name
    scene = get_scene(experiment.scene)
    console.print(f"[bold]{experiment.title}[/bold]")
    started = time.perf_counter()
    _do_capture(scene, out / "capture", args, sensor=experiment.sensor)
    result = _do_map(out / "capture", out / "map", _map_params(args, experiment.map_params))
    score = score_capture_map(out / "capture", out / "map")
    write_json_atomic(out / "metrics.json", score.to_dict())
    elapsed = time.perf_counter() - started

    ours = {
        "contour_error_cm": score.contour_error_cm,
        "n_frames": len(result.frames),
        "planes_per_frame": [len(frame.planes) for frame in result.frames],
        "estimated_rotation_deg": [
            frame.estimated_rotation_deg for frame in result.frames[1:]],
    }
    table = Table(title=f"{experiment.name}: thesis vs floorbench")
    for column in ("figure", "thesis", "source", "floorbench"):
        table.add_column(column)
    for key, (value, source) in experiment.thesis.items():
        table.add_row(key, _fmt(value), source, _fmt(ours.get(key)))
    for key in ("contour_error_exact_cm", "iou", "precision", "recall", "false_floor_m2",
                "coverage"):
        table.add_row(key, "-", "-", _fmt(getattr(score, key)))
    table.add_row("rotation_error_deg", "-", "-", _fmt(score.rotation_error_deg))
    console.print(table)
    console.print(f"outputs in {out}/ (capture/, map/map.json, map/map.png, metrics.json); "
                  f"{elapsed:.1f} s in all")
    return 0


# ----------------------------------------------------------------------------- the parser

def _add_sensor_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("sensor")
    group.add_argument("--resolution", type=_resolution, default=(640, 480), metavar="WxH",
                       help="depth image size (default 640x480, the Kinect v1's)")
    group.add_argument("--noise", choices=["none", "gaussian"], default="none",
                       help="depth noise model (default none)")
    group.add_argument("--noise-sigma", type=float, default=0.002, metavar="M",
                       help="sigma of the gaussian noise, metres (default 0.002)")
    group.add_argument("--trajectory", default=None, help="the scene's trajectory (default its first)")
    group.add_argument("--ascii", action="store_true", help="write ASCII PLY (default binary)")


def _add_map_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("mapping (defaults: the thesis's experiment 2)")
    group.add_argument("--faces", type=int, metavar="N",
                       help="decimate each frame to N faces (thesis 2.2; default 6000)")
    group.add_argument("--ransac-threshold", type=float, metavar="M",
                       help="RANSAC inlier distance, metres (thesis 2.3; default 0.015)")
    group.add_argument("--ransac-fraction", type=float, metavar="F",
                       help="share of points a plane needs (thesis 2.3; default 0.12)")
    group.add_argument("--normal-threshold", type=float, metavar="T",
                       help="region growing: 1 - |cos| limit (thesis 2.4; default 0.3)")
    group.add_argument("--pixel-size", type=float, metavar="M",
                       help="raster pixel size, metres (thesis 2.6; default 0.05)")
    group.add_argument("--rotation", choices=["odometry", "planes"],
                       help="rotation between frames from the odometry or from plane normals "
                            "(thesis 2.5; default odometry)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="floorbench",
        description="Map the navigable floor of simulated rooms from Kinect depth frames, as the "
                    "2016 thesis 'Robot navigation and mapping using depth sensor' does, and score "
                    "the map against exact ground truth.",
        epilog="Start with 'floorbench run' (experiment 2 of the thesis, end to end).")
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an error instead of one line")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the noise and of RANSAC; same seed, same result (default 0)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("scenes", help="list the built-in scenes")
    p.set_defaults(func=cmd_scenes)

    p = sub.add_parser("capture", help="render a scene's trajectory into a capture folder",
                       description="Render every pose of a scene's trajectory with the simulated "
                                   "Kinect and write PLY frames, capture.json and "
                                   "ground_truth.geojson into --out.")
    p.add_argument("scene", nargs="?", default="classroom",
                   help="built-in scene name (see 'floorbench scenes'; default classroom)")
    p.add_argument("--scene-file", help="a scene JSON file instead of a built-in scene")
    p.add_argument("--out", required=True, help="capture folder to write (replaced whole)")
    _add_sensor_options(p)
    p.set_defaults(func=cmd_capture)

    p = sub.add_parser("map", help="map the floor of a capture folder",
                       description="Run the thesis pipeline (decimation, RANSAC, region growing, "
                                   "merging, contour) on a capture folder; writes map.json and "
                                   "map.png into --out.")
    p.add_argument("capture", help="capture folder (capture.json + frames/)")
    p.add_argument("--out", required=True, help="map folder to write")
    _add_map_options(p)
    p.set_defaults(func=cmd_map)

    p = sub.add_parser("score", help="score a map against its capture's ground truth",
                       description="Compute the thesis's contour error (2.7), exact contour "
                                   "errors, IoU, precision, recall and false floor; writes "
                                   "metrics.json (default into the map folder).")
    p.add_argument("capture", help="simulated capture folder (with ground_truth.geojson)")
    p.add_argument("map", help="map folder (with map.json)")
    p.add_argument("--out", help="metrics file (default MAP/metrics.json)")
    p.set_defaults(func=cmd_score)

    p = sub.add_parser("run", help="run a thesis experiment end to end (the main job)",
                       description="Capture, map and score one of the thesis's experiments, and "
                                   "print our figures beside the thesis's.")
    p.add_argument("experiment", nargs="?", default="exp2", choices=["exp1", "exp2"],
                   help="exp1 (corner, thesis 3.1) or exp2 (classroom, thesis 3.2; default)")
    p.add_argument("--out", help="output folder (default ./floorbench-out/EXPERIMENT)")
    _add_sensor_options(p)
    _add_map_options(p)
    p.set_defaults(func=cmd_run)
    return parser


def _error_line(message: str) -> None:
    """One unwrapped line on stderr (rich would wrap it at the terminal's width)."""
    print(" ".join(message.split()), file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args.func(args) or 0)
    except (FloorbenchError, ValueError, OSError) as exc:
        if args.debug:
            raise
        _error_line(f"floorbench {args.command}: error: {exc}")
        return EXIT_USAGE
    except KeyboardInterrupt:
        _error_line("interrupted; finished outputs are kept, nothing half-written")
        return 130
    except Exception as exc:  # a bug, not the user's mistake
        if args.debug:
            raise
        _error_line(f"floorbench {args.command}: internal error: {type(exc).__name__}: {exc} "
                    "(re-run with --debug for the traceback)")
        return EXIT_BUG


if __name__ == "__main__":
    sys.exit(main())
