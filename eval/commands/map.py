"""``floorbench map``: run the thesis pipeline on a capture folder."""

from __future__ import annotations

from pathlib import Path

from eval.commands.common import console, err_console, progress_bar
from eval.commands.map_options import add_map_options, map_params_from_args

def do_map(capture: Path, out: Path, params, *, quiet: bool = False):
    from mapping.pipeline import map_capture, write_map

    with progress_bar(f"map {capture.name}", 1, enabled=not quiet) as update:
        result = map_capture(capture, params, progress=update)
    write_map(result, out)
    return result


def run(args) -> int:
    result = do_map(Path(args.capture), Path(args.out), map_params_from_args(args))
    console.print(f"mapped {len(result.frames)} frames: floor area {result.floor_area_m2:.2f} m², "
                  f"contour of {len(result.contour_m)} points -> {args.out}/map.json, map.png")
    for warning in result.warnings:
        err_console.print(f"warning: {warning}")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("map", help="map the floor of a capture folder",
                       description="Run the thesis pipeline (decimation, RANSAC, region growing, "
                                   "merging, contour) on a capture folder; writes map.json and "
                                   "map.png into --out.")
    p.add_argument("capture", help="capture folder (capture.json + frames/)")
    p.add_argument("--out", required=True, help="map folder to write")
    add_map_options(p)
    p.set_defaults(func=run)
