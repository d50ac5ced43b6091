"""``floorbench export``: a capture folder as a TUM RGB-D sequence or a ROS 2 bag."""

from __future__ import annotations

from pathlib import Path

from eval.commands.common import console
from eval.outputs import add_force_option


def run(args) -> int:
    from eval.export import ROSBAG_FOLDER, TUM_FOLDER, export_capture
    from eval.outputs import check_output_dir

    kind = TUM_FOLDER if args.format == "tum" else ROSBAG_FOLDER
    check_output_dir(args.out, kind, inputs=[args.capture], force=args.force)
    options = {"start_s": args.start, "frame_period_s": args.frame_period}
    if args.format == "rosbag":
        options["depth_encoding"] = args.depth_encoding
    elif args.depth_encoding != "16UC1":
        raise ValueError("--depth-encoding applies to --format rosbag only (TUM depth is "
                         "16-bit at 5000 per metre)")
    summary = export_capture(Path(args.capture), Path(args.out), format=args.format, **options)
    console.print(f"wrote {summary.n_frames} frames of {args.capture} as {summary.format} to "
                  f"{summary.path} ({len(summary.files)} files)")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "export", help="write a capture as a TUM RGB-D sequence or a ROS 2 bag",
        description="Write a simulated capture in a format other mappers read. tum: "
                    "depth/*.png (16-bit, 5000 per metre), depth.txt, groundtruth.txt and "
                    "odometry.txt (timestamp tx ty tz qx qy qz qw, optical camera-to-world, "
                    "world z up), camera.txt and intrinsics.json (Open3D). rosbag: a ROS 2 bag "
                    "(rosbags, no ROS install; pip install 'floorbench[ros]') with "
                    "sensor_msgs/Image depth, CameraInfo, /tf (odom and ground truth), "
                    "nav_msgs/Odometry and the true pose. Depth comes from the frames' meshes "
                    "(an organized mesh keeps its pixel grid, so it is exact to the PNG's "
                    "0.2 mm step). Captures carry no timestamps: frame k is stamped "
                    "START + k * FRAME_PERIOD.")
    p.add_argument("capture", help="simulated capture folder (capture.json + frames/)")
    p.add_argument("--format", choices=["tum", "rosbag"], default="tum",
                   help="output format (default tum)")
    p.add_argument("--out", required=True,
                   help="folder to write; replaces only an earlier export of the same format "
                        "(or an empty folder) unless --force, never the capture")
    p.add_argument("--depth-encoding", choices=["16UC1", "32FC1"], default="16UC1",
                   help="rosbag depth image: 16UC1 millimetres or 32FC1 metres (default 16UC1)")
    p.add_argument("--start", type=float, default=1.0, metavar="S",
                   help="timestamp of frame 0, seconds (default 1)")
    p.add_argument("--frame-period", type=float, default=1.0, metavar="S",
                   help="seconds between frames (default 1)")
    add_force_option(p)
    p.set_defaults(func=run)
