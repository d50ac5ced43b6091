"""``floorbench map``: run the thesis pipeline on a capture folder."""

from __future__ import annotations

from pathlib import Path

from eval.commands.common import console, err_console, progress_bar
from eval.commands.map_options import add_map_options, map_params_from_args


def do_map(capture: Path, out: Path, params, *, quiet: bool = False, artifacts: bool = False,
           mode: str = "faithful"):
    """Map ``capture`` into ``out`` with the faithful pipeline or the fast mode."""
    from mapping.fast import map_capture_fast
    from mapping.pipeline import map_capture, write_map

    if mode not in ("faithful", "fast"):
        raise ValueError(f"mode must be 'faithful' or 'fast', got {mode!r}")
    if mode == "fast" and artifacts:
        raise ValueError("--artifacts needs --mode faithful (the fast mode keeps no meshes)")
    with progress_bar(f"map {capture.name}", 1, enabled=not quiet) as update:
        def on_frame(index: int, total: int) -> None:
            update(index + 1, total)

        if mode == "fast":
            result = map_capture_fast(capture, params, progress=on_frame)
        else:
            result = map_capture(capture, params, progress=on_frame, keep_artifacts=artifacts)
    write_map(result, out, artifacts=artifacts)
    return result


def run(args) -> int:
    result = do_map(Path(args.capture), Path(args.out), map_params_from_args(args),
                    artifacts=args.artifacts, mode=args.mode)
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
    p.add_argument("--out", required=True, help="map folder to write")
    p.add_argument("--mode", choices=["faithful", "fast"], default="faithful",
                   help="faithful: the thesis's chapter 2 step by step (decimation, RANSAC, "
                        "region growing over triangles); fast: full-resolution frames, batched "
                        "floor RANSAC, region on the raster, incremental map (default faithful)")
    p.add_argument("--artifacts", action="store_true",
                   help="also write artifacts.npz: each frame's decimated mesh in the map "
                        "frame, RANSAC labels, floor faces (for figures)")
    add_map_options(p)
    p.set_defaults(func=run)
