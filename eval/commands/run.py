"""``floorbench run``: a thesis experiment end to end (the main job)."""

from __future__ import annotations

import time
from pathlib import Path

from rich.table import Table

from eval.commands.capture import do_capture
from eval.commands.common import console, fmt
from eval.commands.map_options import add_map_options, map_params_from_args
from eval.commands.sensor_options import add_sensor_options
from eval.commands.map import do_map


def run(args) -> int:
    from eval.atomic import write_json_atomic
    from eval.experiments import get_experiment
    from eval.score import score_capture_map
    from scenes.builtin import get_scene

    experiment = get_experiment(args.experiment)
    out = Path(args.out) if args.out else Path("floorbench-out") / experiment.name
    scene = get_scene(experiment.scene)
    console.print(f"[bold]{experiment.title}[/bold]")
    started = time.perf_counter()
    do_capture(scene, out / "capture", args, sensor=experiment.sensor)
    result = do_map(out / "capture", out / "map", map_params_from_args(args, experiment.map_params))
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
        table.add_row(key, fmt(value), source, fmt(ours.get(key)))
    for key in ("contour_error_exact_cm", "iou", "precision", "recall", "false_floor_m2",
                "coverage"):
        table.add_row(key, "-", "-", fmt(getattr(score, key)))
    table.add_row("rotation_error_deg", "-", "-", fmt(score.rotation_error_deg))
    console.print(table)
    console.print(f"outputs in {out}/ (capture/, map/map.json, map/map.png, metrics.json); "
                  f"{elapsed:.1f} s in all")
    return 0


# ----------------------------------------------------------------------------- the parser


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="run a thesis experiment end to end (the main job)",
                       description="Capture, map and score one of the thesis's experiments, and "
                                   "print our figures beside the thesis's.")
    p.add_argument("experiment", nargs="?", default="exp2", choices=["exp1", "exp2"],
                   help="exp1 (corner, thesis 3.1) or exp2 (classroom, thesis 3.2; default)")
    p.add_argument("--out", help="output folder (default ./floorbench-out/EXPERIMENT)")
    add_sensor_options(p)
    add_map_options(p)
    p.set_defaults(func=run)
