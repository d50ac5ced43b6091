"""``floorbench score``: a map against its capture's exact ground truth."""

from __future__ import annotations

from pathlib import Path

from eval.commands.common import console
from eval.outputs import add_force_option


def check_map_of_capture(capture_dir: Path, map_dir: Path, the_map: dict,
                         manifest: dict) -> None:
    """One clear line when ``map_dir`` was not made from ``capture_dir``.

    The map records the SHA-256 of the ``capture.json`` it was made from
    (``capture_manifest_sha256``); maps written before that are checked by their frame files.

    Raises
    ------
    CaptureError
    """
    from kinect_model.errors import CaptureError
    from mapping.map_io import capture_manifest_sha256

    recorded = the_map.get("capture_manifest_sha256")
    made_from = the_map.get("capture_dir") or "another capture"
    if recorded is not None and recorded != capture_manifest_sha256(capture_dir):
        raise CaptureError(f"{map_dir / 'map.json'}: the map was made from {made_from}, not "
                           f"from {capture_dir} (its capture.json differs); score a map "
                           "against the capture it was made from")
    files = [frame.get("file") for frame in manifest["frames"]]
    mapped = [frame.get("file") for frame in the_map.get("frames", [])
              if isinstance(frame, dict)]
    missing = [name for name in mapped if name not in files]
    if missing or len(mapped) != len(files):
        detail = (f"frame {missing[0]!r} is not in it" if missing else
                  f"{len(mapped)} frames mapped, the capture has {len(files)}")
        raise CaptureError(f"{map_dir / 'map.json'}: the map was not made from {capture_dir} "
                           f"({detail})")


def run(args) -> int:
    from eval.atomic import write_json_atomic
    from eval.outputs import check_output_file, is_json_with
    from eval.score import score_capture_map
    from mapping.capture_io import read_manifest
    from mapping.map_io import read_map

    if getattr(args, "map_file", None) is not None:
        return _run_map_file(args)
    if args.map is None:
        raise ValueError("name a map folder (MAP) or a map file (--map FILE)")
    capture, map_dir = Path(args.capture), Path(args.map)
    out = args.out if args.out is not None else str(map_dir / "metrics.json")
    inputs = [capture, map_dir / "map.json", map_dir / "map.png", map_dir / "artifacts.npz"]
    out = check_output_file(out, inputs=inputs, force=args.force,
                            is_previous=is_json_with("contour_error_cm", "iou"))
    if out.resolve().is_relative_to(capture.resolve()):
        raise ValueError(f"--out {str(out)!r} lies inside the input capture {str(capture)!r}: "
                         "write the metrics elsewhere")
    manifest = read_manifest(capture, simulated=True)
    check_map_of_capture(capture, map_dir, read_map(map_dir), manifest)
    score = score_capture_map(capture, map_dir, gt_phases=getattr(args, "gt_phases", 4),
                              rules=getattr(args, "rules", "floorbench"))
    if getattr(args, "coverage", False):
        from eval.commands.common import progress_bar
        from eval.coverage_ceiling import sensor_coverage

        with progress_bar("re-rendering the frames", len(manifest["frames"])) as bar:
            ceiling = sensor_coverage(capture, progress=bar)
        score.extra["sensor_coverage"] = ceiling.to_dict()
    write_json_atomic(out, score.to_dict())
    console.print(f"boundary_error_cm {score.boundary_error_cm:.2f}  hausdorff95_cm "
                  f"{score.hausdorff95_cm:.2f}  iou {score.iou:.3f}  contour_error_cm (2.7, "
                  f"mean of {score.contour_error_phases}x{score.contour_error_phases} grid "
                  f"placements) {score.contour_error_cm:.2f} ± {score.contour_error_std_cm:.2f}"
                  f"  -> {out}")
    if "sensor_coverage" in score.extra:
        c = score.extra["sensor_coverage"]
        console.print(f"sensor coverage {c['coverage']:.3f} of the observed floor (noise-free "
                      f"frames {c['noise_free_coverage']:.3f}): recall, and so IoU, cannot "
                      f"exceed it without filling floor never measured (recall "
                      f"{score.recall:.3f})")
    if score.thesis_rules is not None:
        t = score.thesis_rules
        console.print(f"thesis rules (outer contour): imresize "
                      f"{t['contour_error_imresize_cm']:.2f}  single placement "
                      f"{t['contour_error_single_cm']:.2f}  mean {t['contour_error_cm']:.2f}")
    return 0


def _run_map_file(args) -> int:
    """``--map FILE``: another mapper's map file (eval.map_import)."""
    from eval.atomic import write_json_atomic
    from eval.map_import import score_floor_map

    if args.map is not None:
        raise ValueError("give either a map folder (MAP) or --map FILE, not both")
    from eval.outputs import check_output_file, is_json_with

    out = Path(args.out) if args.out else Path(args.map_file).with_suffix(".metrics.json")
    out = check_output_file(out, inputs=[args.capture, args.map_file], force=args.force,
                            is_previous=is_json_with("iou"))
    score = score_floor_map(args.capture, args.map_file, map_frame=args.map_frame)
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
    p.add_argument("--gt-phases", type=int, default=4, metavar="K",
                   help="the thesis metric (2.7) is the mean over K x K placements of its 3 cm "
                        "grid, in the map's frame (default 4; 1: the single placement)")
    p.add_argument("--rules", choices=["floorbench", "thesis"], default="floorbench",
                   help="thesis: also score the outer contour by the thesis's own 2.7 (the "
                        "literal imresize metric), for a map made with --rules thesis")
    p.add_argument("--coverage", action="store_true",
                   help="also measure the sensor coverage: the share of the observed floor the "
                        "capture's noisy frames measured at all (their kept floor triangles at "
                        "true positions; frames re-rendered and checked against the PLY files), "
                        "the ceiling of recall and IoU; metrics.json extra.sensor_coverage")
    p.add_argument("--out", help="metrics file (default MAP/metrics.json); replaces only an "
                                 "earlier metrics file unless --force")
    add_force_option(p)
    p.set_defaults(func=run)
