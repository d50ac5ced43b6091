"""``floorbench import-depth``: real 16-bit depth images (+ poses) into a capture folder."""

from __future__ import annotations

from pathlib import Path

from eval.commands.common import console, progress_bar
from eval.outputs import add_force_option


def run(args) -> int:
    from kinect_model.fusion import FusionParams
    from kinect_model.importer import import_depth, list_depth_images
    from kinect_model.spec import KinectSpec

    from eval.outputs import CAPTURE_FOLDER, check_output_dir

    inputs = [*args.depth, *([args.poses] if args.poses else [])]
    out = check_output_dir(args.out, CAPTURE_FOLDER, inputs=inputs, force=args.force)
    images = [image for source in args.depth for image in list_depth_images(source)]
    fx, fy, cx, cy = args.intrinsics
    width, height = args.size
    spec = KinectSpec.from_intrinsics(width, height, fx, fy, cx, cy,
                                      min_range_m=args.min_range, max_range_m=args.max_range)
    fusion = None
    if args.mesh == "fusion" and args.voxels_per_metre is not None:
        fusion = FusionParams(voxels_per_metre=args.voxels_per_metre)
    with progress_bar("import depth", len(images)) as update:
        summary = import_depth(images, Path(out), spec=spec, force=args.force,
                               depth_scale=args.depth_scale, poses=args.poses,
                               world_up=args.world_up,
                               pgm_byte_order=args.pgm_byte_order, mesh=args.mesh,
                               fusion=fusion, encoding=args.ply_encoding, progress=update)
    console.print(f"wrote {summary.n_frames} real frames to {summary.path} "
                  f"({sum(summary.n_faces)} faces in all)")
    return 0


def _size(text: str) -> tuple[int, int]:
    from eval.commands.sensor_options import parse_resolution

    return parse_resolution(text)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "import-depth", help="turn real 16-bit depth images (+ poses) into a capture folder",
        description="Read 16-bit depth images (PNG, or binary PGM in either byte order), mesh "
                    "each one in the Kinect camera frame and write a capture folder (kind "
                    "'real': no true poses, no ground truth) that 'floorbench map' reads. "
                    "With --poses the odometry comes from the poses. Example (TUM RGB-D): "
                    "floorbench import-depth tum_fr3_cabinet/depth --depth-scale 5000 "
                    "--intrinsics 535.4 539.2 320.1 247.6 --poses "
                    "tum_fr3_cabinet/groundtruth_keyframes.txt --world-up +z --out cap")
    p.add_argument("depth", nargs="+",
                   help="depth images, or folders of them (*.png, *.pgm, sorted by name)")
    p.add_argument("--out", required=True,
                   help="capture folder to write: a new or empty folder, or an earlier capture "
                        "folder (replaced whole); never one holding the depth images")
    add_force_option(p)
    p.add_argument("--depth-scale", type=float, required=True, metavar="UNITS",
                   help="stored units per metre (TUM 5000, millimetres 1000)")
    p.add_argument("--intrinsics", type=float, nargs=4, required=True,
                   metavar=("FX", "FY", "CX", "CY"), help="pinhole intrinsics, pixels")
    p.add_argument("--size", type=_size, default=(640, 480), metavar="WxH",
                   help="image size (default 640x480)")
    p.add_argument("--poses", help="camera-to-world poses, one line per image: "
                                   "'[timestamp] tx ty tz qx qy qz qw' (optical frame)")
    p.add_argument("--world-up", choices=["+x", "-x", "+y", "-y", "+z", "-z"], default=None,
                   help="the pose world's up axis (TUM: +z); records tilt_deg and height_m per "
                        "frame (default: unknown, the first camera's up is the vertical)")
    p.add_argument("--pgm-byte-order", choices=["big", "little"], default="big",
                   help="byte order of 16-bit PGM samples (default big, as the format says)")
    p.add_argument("--min-range", type=float, default=0.35, metavar="M",
                   help="drop readings nearer than this (default 0.35 m)")
    p.add_argument("--max-range", type=float, default=8.0, metavar="M",
                   help="drop readings farther than this (default 8 m)")
    p.add_argument("--mesh", choices=["grid", "fusion"], default="grid",
                   help="frame mesh: grid (default) or fusion (TSDF + marching cubes)")
    p.add_argument("--voxels-per-metre", type=float, default=None, metavar="N",
                   help="TSDF voxels per metre for --mesh fusion (default 256)")
    p.add_argument("--ply-encoding", default="binary_little_endian",
                   choices=["binary_little_endian", "binary_big_endian", "ascii"],
                   help="PLY encoding (default binary_little_endian)")
    p.set_defaults(func=run)
