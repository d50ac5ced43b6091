"""``floorbench map``: run the thesis pipeline on a capture folder."""

from __future__ import annotations

import contextlib
import dataclasses
import os
from pathlib import Path

from eval.commands.common import console, err_console, progress_bar
from eval.commands.map_options import add_map_options, map_params_from_args
from eval.outputs import add_force_option


def do_map(capture: Path, out: Path, params, *, quiet: bool = False, artifacts: bool = False,
           mode: str = "faithful", force: bool = False, strict: bool = False):
    """Map ``capture`` into ``out`` with the faithful pipeline or the fast mode.

    ``out`` is checked first (:func:`eval.outputs.check_output_dir`); vertices beyond the
    capture's declared range are an error with ``strict``, else dropped with a warning.
    """
    import tempfile

    from eval.outputs import (IN_RANGE_DIR_PREFIX, MAP_FOLDER, check_output_dir,
                              clean_stale_cell_dirs, terminate_as_interrupt)
    from kinect_model.errors import CaptureError
    from mapping.capture_io import drop_points_beyond_range, points_beyond_range
    from mapping.fast import map_capture_fast
    from mapping.pipeline import map_capture, write_map

    if mode not in ("faithful", "fast"):
        raise ValueError(f"mode must be 'faithful' or 'fast', got {mode!r}")
    if mode == "fast" and artifacts:
        raise ValueError("--artifacts needs --mode faithful (the fast mode keeps no meshes)")
    capture = Path(capture)
    out = check_output_dir(out, MAP_FOLDER, inputs=[capture], force=force)
    beyond = points_beyond_range(capture)
    if beyond and strict:
        file, count = next(iter(beyond.items()))
        raise CaptureError(f"{capture / file}: {count} vertices beyond the capture's declared "
                           "range (sensor.max_range_m in capture.json); drop --strict to map "
                           "without them")
    extra_warnings = [f"{file}: {count} vertices beyond the declared range "
                      "(sensor.max_range_m) dropped" for file, count in beyond.items()]
    with contextlib.ExitStack() as stack:
        stack.enter_context(terminate_as_interrupt())  # SIGTERM removes the copy too
        source = capture
        if beyond:
            clean_stale_cell_dirs()
            source = Path(stack.enter_context(tempfile.TemporaryDirectory(
                prefix=f"{IN_RANGE_DIR_PREFIX}{os.getpid()}-"))) / "capture"
            drop_points_beyond_range(capture, source)
        with progress_bar(f"map {capture.name}", 1, enabled=not quiet) as update:
            def on_frame(index: int, total: int) -> None:
                update(index + 1, total)

            if mode == "fast":
                result = map_capture_fast(source, params, progress=on_frame)
            else:
                result = map_capture(source, params, progress=on_frame,
                                     keep_artifacts=artifacts)
    if extra_warnings:
        result = dataclasses.replace(result, warnings=[*extra_warnings, *result.warnings])
    write_map(result, out, artifacts=artifacts, capture_dir=str(capture), force=force)
    return result


def run(args) -> int:
    result = do_map(Path(args.capture), args.out, map_params_from_args(args),
                    artifacts=args.artifacts, mode=args.mode, force=args.force,
                    strict=args.strict)
    console.print(f"mapped {len(result.frames)} frames: floor area {result.floor_area_m2:.2f} m², "
                  f"contour of {len(result.contour_m)} points -> {args.out}/map.json, map.png")
    for warning in result.warnings:
        err_console.print(f"warning: {warning}")
    for note in result.notes:
        err_console.print(f"note: {note}")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("map", help="map the floor of a capture folder",
                       description="Run the thesis pipeline (decimation, RANSAC, region growing, "
                                   "merging, contour) on a capture folder; writes map.json and "
                                   "map.png into --out.")
    p.add_argument("capture", help="capture folder (capture.json + frames/)")
    p.add_argument("--out", required=True,
                   help="map folder to write: a new or empty folder, or an earlier map folder "
                        "(replaced whole)")
    add_force_option(p)
    p.add_argument("--strict", action="store_true",
                   help="refuse a capture with points beyond its declared range (default: "
                        "drop them with a warning)")
    p.add_argument("--mode", choices=["faithful", "fast"], default="faithful",
                   help="faithful: the thesis's chapter 2 step by step (decimation, RANSAC, "
                        "region growing over triangles); fast: full-resolution frames, batched "
                        "floor RANSAC, region on the raster, incremental map (default faithful)")
    p.add_argument("--artifacts", action="store_true",
                   help="also write artifacts.npz: each frame's decimated mesh in the map "
                        "frame, RANSAC labels, floor faces (for figures)")
    add_map_options(p)
    p.set_defaults(func=run)
