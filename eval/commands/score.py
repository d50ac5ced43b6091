"""``floorbench score``: a map against its capture's exact ground truth."""

from __future__ import annotations

from pathlib import Path

from eval.commands.common import console

def run(args) -> int:
    from eval.atomic import write_json_atomic
    from eval.score import score_capture_map

    score = score_capture_map(args.capture, args.map)
    out = Path(args.out) if args.out else Path(args.map) / "metrics.json"
    write_json_atomic(out, score.to_dict())
    console.print(f"contour_error_cm {score.contour_error_cm:.2f}  iou {score.iou:.3f}  "
                  f"-> {out}")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("score", help="score a map against its capture's ground truth",
                       description="Compute the thesis's contour error (2.7), exact contour "
                                   "errors, IoU, precision, recall and false floor; writes "
                                   "metrics.json (default into the map folder).")
    p.add_argument("capture", help="simulated capture folder (with ground_truth.geojson)")
    p.add_argument("map", help="map folder (with map.json)")
    p.add_argument("--out", help="metrics file (default MAP/metrics.json)")
    p.set_defaults(func=run)
