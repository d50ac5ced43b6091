"""``floorbench capture``: render a scene's trajectory into a capture folder."""

from __future__ import annotations

from pathlib import Path

from eval.commands.common import console, load_scene, progress_bar
from eval.outputs import CAPTURE_FOLDER, add_force_option, check_output_dir
from eval.commands.sensor_options import (
    add_renderer_option,
    add_sensor_options,
    capture_options_from_args,
    noise_from_args,
    spec_from_args,
)


def do_capture(scene, out: Path, args, *, sensor: dict | None = None, quiet: bool = False,
               inputs=(), force: bool = False):
    from sim.capture import MAX_FRAMES, MAX_PIXELS, write_capture

    options = capture_options_from_args(args)
    options["max_pixels"] = getattr(args, "max_pixels", None) or MAX_PIXELS
    options["max_frames"] = getattr(args, "max_frames", None) or MAX_FRAMES
    n = len(scene.trajectory(args.trajectory).poses)
    with progress_bar(f"capture {scene.name}", n, enabled=not quiet) as update:
        return write_capture(scene, out, spec=spec_from_args(args, sensor),
                             trajectory=args.trajectory, noise=noise_from_args(args),
                             seed=args.seed, progress=update, inputs=inputs, force=force,
                             **options)


def add_limit_options(p) -> None:
    """``--max-pixels`` and ``--max-frames``: the limits checked before a capture starts
    (defaults: sim.capture.MAX_PIXELS and MAX_FRAMES, not imported here: MuJoCo loads slowly)."""
    p.add_argument("--max-pixels", type=int, default=None, metavar="N",
                   help="refuse a sensor image of more than N pixels (default 2048x2048)")
    p.add_argument("--max-frames", type=int, default=None, metavar="N",
                   help="refuse a trajectory of more than N poses (default 2000)")


def run(args) -> int:
    inputs = [args.scene_file] if args.scene_file else []
    out = check_output_dir(args.out, CAPTURE_FOLDER, inputs=inputs, force=args.force)
    scene = load_scene(args)
    try:
        summary = do_capture(scene, Path(out), args, inputs=inputs, force=args.force)
    except MemoryError:  # a limit lifted past what the machine holds
        raise ValueError(f"not enough memory for this capture ({args.out}); lower "
                         "--resolution or --max-pixels") from None
    console.print(f"wrote {summary.n_frames} frames of {scene.name} to {summary.path} "
                  f"({sum(summary.n_faces)} faces in all)")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("capture", help="render a scene's trajectory into a capture folder",
                       description="Render every pose of a scene's trajectory with the simulated "
                                   "Kinect and write PLY frames, capture.json and "
                                   "ground_truth.geojson into --out.")
    p.add_argument("scene", nargs="?", default="classroom",
                   help="built-in scene name (see 'floorbench scenes'; default classroom)")
    p.add_argument("--scene-file", help="a scene JSON file instead of a built-in scene")
    p.add_argument("--out", required=True,
                   help="capture folder to write: a new or empty folder, or an earlier capture "
                        "folder (replaced whole)")
    add_force_option(p)
    add_limit_options(p)
    add_sensor_options(p)
    add_renderer_option(p)
    p.set_defaults(func=run)
