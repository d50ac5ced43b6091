"""``floorbench score``: a map against its capture's exact ground truth."""

from __future__ import annotations

from pathlib import Path

from eval.commands.common import console

def run(args) -> int:
    from eval.atomic import write_json_atomic
    from eval.score import score_capture_map

    if getattr(args, "map_file", None) is not None:
        return _run_map_file(args)
    if args.map is None:
        raise ValueError("name a map folder (MAP) or a map file (--map FILE)")
    score = score_capture_map(args.capture, args.map)
    out = Path(args.out) if args.out else Path(args.map) / "metrics.json"
    write_json_atomic(out, score.to_dict())
    console.print(f"contour_error_cm {score.contour_error_cm:.2f}  iou {score.iou:.3f}  "
                  f"-> {out}")
    return 0


def _run_map_file(args) -> int:
    """``--map FILE``: another mapper's map file (eval.map_import)."""
    from eval.atomic import write_json_atomic
    from eval.map_import import score_floor_map

    if args.map is not None:
        raise ValueError("give either a map folder (MAP) or --map FILE, not both")
    score = score_floor_map(args.capture, args.map_file, map_frame=args.map_frame)
    out = Path(args.out) if args.out else Path(args.map_file).with_suffix(".metrics.json")
    write_json_atomic(out, score.to_dict())
    console.print(f"boundary_error_cm {score.boundary_error_cm:.2f}  "
                  f"hausdorff95_cm {score.hausdorff95_cm:.2f}  iou {score.iou:.3f}  "
                  f"false_floor_m2 {score.false_floor_m2:.3f}  -> {out}")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("score", help="score a map against its capture's ground truth",
                       description="Compute the thesis's contour error (2.7), exact contour "
                                   "errors, IoU, precision, recall and false floor; writes "
                                   "metrics.json (default into the map folder).")
    p.add_argument("capture", help="simulated capture folder (with ground_truth.geojson)")
    p.add_argument("map", nargs="?", default=None, help="map folder (with map.json)")
    p.add_argument("--map", dest="map_file", metavar="FILE", default=None,
                   help="instead of a map folder, another mapper's map: a ROS map_server "
                        "YAML (+ PGM; free cells are floor), a GeoJSON polygon, a floor mesh "
                        "(.ply) or an OctoMap (.bt, needs floorbench[octomap]); metrics go to "
                        "FILE's name with the suffix .metrics.json unless --out")
    p.add_argument("--map-frame", choices=["world", "first-pose"], default="world",
                   help="frame of --map: world (the capture's world, as a TUM export's "
                        "groundtruth.txt) or first-pose (origin at the first sensor on the "
                        "floor, x along its heading, y to its left); default world")
    p.add_argument("--out", help="metrics file (default MAP/metrics.json)")
    p.set_defaults(func=run)
