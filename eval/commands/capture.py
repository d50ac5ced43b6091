"""``floorbench capture``: render a scene's trajectory into a capture folder."""

from __future__ import annotations

from pathlib import Path

from eval.commands.common import console, load_scene, progress_bar
from eval.commands.sensor_options import (
    add_renderer_option,
    add_sensor_options,
    capture_options_from_args,
    noise_from_args,
    spec_from_args,
)


def do_capture(scene, out: Path, args, *, sensor: dict | None = None, quiet: bool = False):
    from sim.capture import write_capture

    options = capture_options_from_args(args)
    n = len(scene.trajectory(args.trajectory).poses)
    with progress_bar(f"capture {scene.name}", n, enabled=not quiet) as update:
        return write_capture(scene, out, spec=spec_from_args(args, sensor),
                             trajectory=args.trajectory, noise=noise_from_args(args),
                             seed=args.seed, progress=update, **options)


def run(args) -> int:
    scene = load_scene(args)
    summary = do_capture(scene, Path(args.out), args)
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
    p.add_argument("--out", required=True, help="capture folder to write (replaced whole)")
    add_sensor_options(p)
    add_renderer_option(p)
    p.set_defaults(func=run)
