"""A capture folder out in the formats other mappers read: a TUM RGB-D sequence, a ROS 2 bag.

A capture's frames are PLY meshes in the Kinect camera frame (x right, y up, -z forward); no
depth image is stored. An organized (``grid``) mesh keeps its pixel grid: each vertex is one
pixel's reading, so projecting the vertices through the capture's intrinsics and rounding gives
back the pixel and its depth exactly (:func:`capture_depth`). A ``fusion`` mesh has no grid; its
vertices are projected the same way with a z-buffer (the nearest vertex per pixel wins), which
leaves gaps where the mesh is coarser than the image.

Poses are written camera-to-world in the *optical* camera frame of TUM RGB-D and ROS (x right,
y down, z forward), world z up with the floor at z = 0 (the simulated world):

- ``groundtruth``: each frame's ``true_pose``;
- ``odometry``: the pose the mapper is told, i.e. the first true pose moved by the frame's
  (possibly noisy) 2-D ``odometry`` (translation on the floor, heading about z); the height
  and tilt, which odometry does not measure, are the true ones.

Timing: captures are still frames without timestamps; frame ``k`` is stamped
``start_s + k * frame_period_s`` (a real capture's ``frames[k].timestamp_s`` is used when
present).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinect_model.atomic import OutputKind, replace_dir
from kinect_model.errors import CaptureError
from kinect_model.ply import read_ply
from kinect_model.spec import KinectSpec
from mapping.capture_io import read_manifest

__all__ = ["TUM_DEPTH_SCALE", "EXPORT_FORMATS", "TUM_FOLDER", "ROSBAG_FOLDER", "ExportSummary", "capture_depth",
           "camera_poses", "matrix_to_quaternion", "frame_times", "export_tum", "export_rosbag",
           "export_capture"]

#: Stored units per metre of a TUM RGB-D depth PNG.
TUM_DEPTH_SCALE = 5000.0
EXPORT_FORMATS = ("tum", "rosbag")
#: What ``floorbench export --format tum`` writes (issue 15's output rule: only such a folder,
#: an empty one or a new one is replaced without --force).
TUM_FOLDER = OutputKind("TUM export folder", "export.json",
                        ("export.json", "depth.txt", "groundtruth.txt", "odometry.txt",
                         "camera.txt", "intrinsics.json", "depth/*.png"))
#: What ``floorbench export --format rosbag`` writes.
ROSBAG_FOLDER = OutputKind("ROS 2 bag folder", "metadata.yaml", ("metadata.yaml", "*.db3"))
#: Kinect camera frame (x right, y up, z back) <-> optical frame (x right, y down, z forward).
_KINECT_TO_OPTICAL = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class ExportSummary:
    """What an export wrote."""

    path: Path
    format: str
    n_frames: int
    files: tuple[str, ...]


# --------------------------------------------------------------------------------------------
# Reading a capture


def _manifest(capture_dir: Path) -> dict:
    """The capture's manifest, checked against the one schema (:mod:`mapping.capture_io`)."""
    return read_manifest(capture_dir)


def _spec(manifest: dict, capture_dir: Path) -> KinectSpec:
    try:
        return KinectSpec.from_dict(manifest["sensor"])
    except (TypeError, ValueError) as exc:
        raise CaptureError(f"{capture_dir / 'capture.json'}: sensor: {exc}") from None


def capture_depth(vertices: np.ndarray, spec: KinectSpec) -> np.ndarray:
    """The depth image a frame's mesh vertices came from.

    Parameters
    ----------
    vertices : (n, 3) float, metres, Kinect camera frame (points in front have z < 0)
    spec : KinectSpec
        The capture's sensor (image size and intrinsics).

    Returns
    -------
    depth : (H, W) float64, metres along the optical axis, 0 = no reading
        Vertices of an organized mesh land on their own pixel centres; when several land on
        one pixel (a fusion mesh) the nearest is kept; vertices behind the sensor or outside
        the image are dropped.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must have shape (n, 3), got {vertices.shape}")
    depth = np.zeros((spec.height, spec.width))
    d = -vertices[:, 2]
    front = d > 0
    vertices, d = vertices[front], d[front]
    u = np.rint(spec.fx * vertices[:, 0] / d + spec.cx).astype(np.int64)
    v = np.rint(spec.cy - spec.fy * vertices[:, 1] / d).astype(np.int64)
    inside = (u >= 0) & (u < spec.width) & (v >= 0) & (v < spec.height)
    u, v, d = u[inside], v[inside], d[inside]
    # nearest first, so the first write per pixel is the one kept
    order = np.argsort(d, kind="stable")[::-1]
    depth[v[order], u[order]] = d[order]
    return depth


def _pose_matrix(x: float, y: float, z: float, yaw_deg: float, tilt_deg: float,
                 roll_deg: float = 0.0) -> np.ndarray:
    """(4, 4) optical camera-to-world of a sensor pose (see ``scenes.model.Pose``)."""
    from scenes.model import Pose

    pose = Pose(x=x, y=y, yaw_deg=yaw_deg, height_m=z, tilt_deg=tilt_deg, roll_deg=roll_deg)
    matrix = np.eye(4)
    matrix[:3, :3] = pose.camera_to_world() @ _KINECT_TO_OPTICAL
    matrix[:3, 3] = pose.position
    return matrix


def camera_poses(manifest: dict, which: str = "groundtruth") -> list[np.ndarray]:
    """Optical camera-to-world poses of every frame of a simulated capture.

    Parameters
    ----------
    manifest : dict
        ``capture.json``.
    which : {"groundtruth", "odometry"}
        The true poses, or the odometry the mapper reads (see the module docstring).

    Returns
    -------
    list of (4, 4) float64
        World z up, metres.
    """
    if which not in ("groundtruth", "odometry"):
        raise ValueError(f"which must be 'groundtruth' or 'odometry', got {which!r}")
    frames = manifest["frames"]
    for k, frame in enumerate(frames):
        if not isinstance(frame.get("true_pose"), dict):
            raise CaptureError(f"capture.json: frames[{k}].true_pose missing; only simulated "
                               "captures carry the poses an export needs")
    first = frames[0]["true_pose"]
    yaw0 = math.radians(float(first["yaw_deg"]))
    forward0 = np.array([math.cos(yaw0), math.sin(yaw0)])
    left0 = np.array([-math.sin(yaw0), math.cos(yaw0)])
    out = []
    for frame in frames:
        true = frame["true_pose"]
        if which == "groundtruth":
            x, y, yaw = float(true["x"]), float(true["y"]), float(true["yaw_deg"])
        else:
            tx, ty = frame["odometry"]["translation_m"]
            # the map frame's x is -forward, its y -left (thesis 2.5)
            x, y = np.array([first["x"], first["y"]], float) - tx * forward0 - ty * left0
            yaw = float(first["yaw_deg"]) + float(frame["odometry"]["rotation_deg"])
        out.append(_pose_matrix(x, y, float(true["z"]), yaw, float(true["tilt_deg"]),
                                float(true.get("roll_deg", 0.0))))  # a missing roll is 0
    return out


def matrix_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[qx, qy, qz, qw]`` of a rotation matrix, ``qw >= 0``.

    Parameters
    ----------
    rotation : (3, 3) float
    """
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(np.asarray(rotation, dtype=float)).as_quat()
    return -q if q[3] < 0 else q


def frame_times(manifest: dict, *, start_s: float = 1.0, frame_period_s: float = 1.0
                ) -> list[float]:
    """Timestamps of the frames, seconds (see the module docstring)."""
    if not (math.isfinite(frame_period_s) and frame_period_s > 0):
        raise ValueError(f"frame_period_s must be a number > 0, got {frame_period_s!r}")
    if not (math.isfinite(start_s) and start_s >= 0):
        raise ValueError(f"start_s must be a number >= 0, got {start_s!r}")
    frames = manifest["frames"]
    if all(isinstance(f.get("timestamp_s"), (int, float)) for f in frames):
        return [float(f["timestamp_s"]) for f in frames]
    return [start_s + k * frame_period_s for k in range(len(frames))]


def _depths(capture_dir: Path, manifest: dict, spec: KinectSpec):
    for k, frame in enumerate(manifest["frames"]):
        file = frame.get("file")
        if not isinstance(file, str):
            raise CaptureError(f"{capture_dir / 'capture.json'}: frames[{k}].file missing")
        yield capture_depth(read_ply(capture_dir / file).vertices, spec)


# --------------------------------------------------------------------------------------------
# TUM RGB-D


def _pose_lines(times: list[float], poses: list[np.ndarray], title: str) -> str:
    lines = [f"# {title}", "# camera-to-world of the optical frame (x right, y down, z "
             "forward); world z up, floor at z = 0", "# timestamp tx ty tz qx qy qz qw"]
    for t, pose in zip(times, poses):
        q = matrix_to_quaternion(pose[:3, :3])
        values = [*pose[:3, 3], *q]
        lines.append(f"{t:.6f} " + " ".join(f"{v:.9f}" for v in values))
    return "\n".join(lines) + "\n"


def export_tum(capture_dir: str | os.PathLike, out_dir: str | os.PathLike, *,
               start_s: float = 1.0, frame_period_s: float = 1.0) -> ExportSummary:
    """Write a capture as a TUM RGB-D sequence (depth only).

    The folder holds ``depth/<timestamp>.png`` (16-bit, 5000 per metre, 0 = no reading; the
    timestamp zero-padded to 10 digits before the point, so names sort in time order),
    ``depth.txt`` (``timestamp filename``), ``groundtruth.txt`` and ``odometry.txt``
    (``timestamp tx ty tz qx qy qz qw``, optical camera-to-world), ``camera.txt``
    (``fx fy cx cy width height``), ``intrinsics.json`` (Open3D's ``PinholeCameraIntrinsic``
    layout) and ``export.json`` (what was exported from where).

    Parameters
    ----------
    capture_dir : path
        A simulated capture folder (true poses needed).
    out_dir : path
        Replaced as a whole (written in a temporary sibling).
    start_s, frame_period_s : float, seconds

    Returns
    -------
    ExportSummary
    """
    from PIL import Image

    capture_dir, out_dir = Path(capture_dir), Path(out_dir)
    manifest = _manifest(capture_dir)
    spec = _spec(manifest, capture_dir)
    truth = camera_poses(manifest, "groundtruth")
    odometry = camera_poses(manifest, "odometry")
    times = frame_times(manifest, start_s=start_s, frame_period_s=frame_period_s)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", suffix=".tmp", dir=out_dir.parent))
    try:
        (tmp / "depth").mkdir()
        listing = ["# depth maps", "# 16-bit PNG, 5000 units per metre, 0 = no reading",
                   "# timestamp filename"]
        for t, depth in zip(times, _depths(capture_dir, manifest, spec)):
            raw = np.rint(depth * TUM_DEPTH_SCALE)
            if raw.max(initial=0) > 65535:
                raise CaptureError(f"{capture_dir}: a depth beyond {65535 / TUM_DEPTH_SCALE} m "
                                   "does not fit a TUM depth PNG")
            # zero-padded, so that sorting by name (import-depth, most readers) keeps time order
            name = f"depth/{t:017.6f}.png"
            Image.fromarray(raw.astype(np.uint16)).save(tmp / name)
            listing.append(f"{t:.6f} {name}")
        (tmp / "depth.txt").write_text("\n".join(listing) + "\n")
        (tmp / "groundtruth.txt").write_text(_pose_lines(times, truth, "ground truth"))
        (tmp / "odometry.txt").write_text(_pose_lines(times, odometry, "odometry"))
        (tmp / "camera.txt").write_text(
            "# fx fy cx cy width height (pixels; pixel centres at integer coordinates)\n"
            f"{spec.fx:.9f} {spec.fy:.9f} {spec.cx:.9f} {spec.cy:.9f} {spec.width} "
            f"{spec.height}\n")
        (tmp / "intrinsics.json").write_text(json.dumps(_open3d_intrinsics(spec), indent=2)
                                             + "\n")
        (tmp / "export.json").write_text(json.dumps({
            "format": "tum", "capture": str(capture_dir), "depth_scale": TUM_DEPTH_SCALE,
            "sensor": spec.to_dict(), "n_frames": len(times), "start_s": start_s,
            "frame_period_s": frame_period_s, "world_up": "+z",
            "import_depth": _import_hint(spec),
        }, indent=2) + "\n")
        files = tuple(sorted(str(p.relative_to(tmp)) for p in tmp.rglob("*") if p.is_file()))
        replace_dir(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return ExportSummary(out_dir, "tum", len(times), files)


def _open3d_intrinsics(spec: KinectSpec) -> dict:
    # column-major, as Open3D's io.read_pinhole_camera_intrinsic reads it
    return {"width": spec.width, "height": spec.height,
            "intrinsic_matrix": [spec.fx, 0.0, 0.0, 0.0, spec.fy, 0.0, spec.cx, spec.cy, 1.0]}


def _import_hint(spec: KinectSpec) -> str:
    return (f"floorbench import-depth OUT/depth --depth-scale 5000 --intrinsics {spec.fx!r} "
            f"{spec.fy!r} {spec.cx!r} {spec.cy!r} --size {spec.width}x{spec.height} "
            f"--min-range {spec.min_range_m!r} --max-range {spec.max_range_m!r} "
            "--poses OUT/groundtruth.txt --world-up +z --out CAPTURE")


# --------------------------------------------------------------------------------------------
# ROS 2 bag


def export_rosbag(capture_dir: str | os.PathLike, out_dir: str | os.PathLike, *,
                  depth_encoding: str = "16UC1", start_s: float = 1.0,
                  frame_period_s: float = 1.0, camera_frame: str = "camera_depth_optical_frame"
                  ) -> ExportSummary:
    """Write a capture as a ROS 2 bag (sqlite3 storage) with ``rosbags``; no ROS install.

    Topics, one message per frame at the frame's timestamp:

    - ``/camera/depth/image_raw`` (``sensor_msgs/msg/Image``): ``16UC1`` millimetres or
      ``32FC1`` metres (0 = no reading);
    - ``/camera/depth/camera_info`` (``sensor_msgs/msg/CameraInfo``): plumb-bob, no distortion;
    - ``/tf``: ``odom -> camera_frame`` from the odometry, ``world -> ground_truth`` from the
      true pose (``tf2_msgs/msg/TFMessage``);
    - ``/odom`` (``nav_msgs/msg/Odometry``): the odometry pose of the camera in ``odom``;
    - ``/ground_truth/pose`` (``geometry_msgs/msg/PoseStamped``): the true pose in ``world``.

    Parameters
    ----------
    capture_dir : path
    out_dir : path
        The bag folder (``metadata.yaml`` + the ``.db3``); replaced as a whole.
    depth_encoding : {"16UC1", "32FC1"}
    start_s, frame_period_s : float, seconds
    camera_frame : str
        The image's ``header.frame_id``.

    Raises
    ------
    ImportError
        Naming the extra when ``rosbags`` is not installed.
    """
    if depth_encoding not in ("16UC1", "32FC1"):
        raise ValueError(f"depth_encoding must be '16UC1' or '32FC1', got {depth_encoding!r}")
    try:
        from rosbags.rosbag2 import Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise CaptureError("a ROS 2 bag needs the 'rosbags' package: pip install "
                           "'floorbench[ros]'") from None
    capture_dir, out_dir = Path(capture_dir), Path(out_dir)
    manifest = _manifest(capture_dir)
    spec = _spec(manifest, capture_dir)
    truth = camera_poses(manifest, "groundtruth")
    odometry = camera_poses(manifest, "odometry")
    times = frame_times(manifest, start_s=start_s, frame_period_s=frame_period_s)

    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    Header, Time = t["std_msgs/msg/Header"], t["builtin_interfaces/msg/Time"]
    Vector3, Quaternion = t["geometry_msgs/msg/Vector3"], t["geometry_msgs/msg/Quaternion"]
    Point, Pose = t["geometry_msgs/msg/Point"], t["geometry_msgs/msg/Pose"]

    def stamp(seconds: float):
        ns = int(round(seconds * 1e9))
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def quaternion(matrix):
        qx, qy, qz, qw = matrix_to_quaternion(matrix[:3, :3])
        return Quaternion(x=qx, y=qy, z=qz, w=qw)

    def transform(seconds, parent, child, matrix):
        x, y, z = matrix[:3, 3]
        return t["geometry_msgs/msg/TransformStamped"](
            header=Header(stamp=stamp(seconds), frame_id=parent), child_frame_id=child,
            transform=t["geometry_msgs/msg/Transform"](translation=Vector3(x=x, y=y, z=z),
                                                       rotation=quaternion(matrix)))

    def pose(matrix):
        x, y, z = matrix[:3, 3]
        return Pose(position=Point(x=x, y=y, z=z), orientation=quaternion(matrix))

    K = np.array([spec.fx, 0, spec.cx, 0, spec.fy, spec.cy, 0, 0, 1], dtype=np.float64)
    P = np.array([spec.fx, 0, spec.cx, 0, 0, spec.fy, spec.cy, 0, 0, 0, 1, 0], np.float64)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp_parent = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", suffix=".tmp",
                                       dir=out_dir.parent))
    bag = tmp_parent / "bag"
    try:
        with Writer(bag, version=8) as writer:
            topics = {
                "/camera/depth/image_raw": "sensor_msgs/msg/Image",
                "/camera/depth/camera_info": "sensor_msgs/msg/CameraInfo",
                "/tf": "tf2_msgs/msg/TFMessage",
                "/odom": "nav_msgs/msg/Odometry",
                "/ground_truth/pose": "geometry_msgs/msg/PoseStamped",
            }
            conns = {name: writer.add_connection(name, kind, typestore=store)
                     for name, kind in topics.items()}
            for k, depth in enumerate(_depths(capture_dir, manifest, spec)):
                seconds = times[k]
                ns = int(round(seconds * 1e9))
                header = Header(stamp=stamp(seconds), frame_id=camera_frame)
                if depth_encoding == "16UC1":
                    data = np.rint(depth * 1000.0).clip(0, 65535).astype("<u2")
                else:
                    data = depth.astype("<f4")
                image = t["sensor_msgs/msg/Image"](
                    header=header, height=spec.height, width=spec.width, encoding=depth_encoding,
                    is_bigendian=0, step=spec.width * data.itemsize,
                    data=np.frombuffer(data.tobytes(), dtype=np.uint8))
                info = t["sensor_msgs/msg/CameraInfo"](
                    header=header, height=spec.height, width=spec.width,
                    distortion_model="plumb_bob", d=np.zeros(5), k=K,
                    r=np.eye(3).ravel(), p=P, binning_x=0, binning_y=0,
                    roi=t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0,
                                                              width=0, do_rectify=False))
                tf = t["tf2_msgs/msg/TFMessage"](transforms=[
                    transform(seconds, "odom", camera_frame, odometry[k]),
                    transform(seconds, "world", "ground_truth", truth[k])])
                zero6 = np.zeros(36)
                odom = t["nav_msgs/msg/Odometry"](
                    header=Header(stamp=stamp(seconds), frame_id="odom"),
                    child_frame_id=camera_frame,
                    pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose(odometry[k]),
                                                                   covariance=zero6),
                    twist=t["geometry_msgs/msg/TwistWithCovariance"](
                        twist=t["geometry_msgs/msg/Twist"](linear=Vector3(x=0, y=0, z=0),
                                                           angular=Vector3(x=0, y=0, z=0)),
                        covariance=zero6))
                gt = t["geometry_msgs/msg/PoseStamped"](
                    header=Header(stamp=stamp(seconds), frame_id="world"), pose=pose(truth[k]))
                for name, message in (("/camera/depth/image_raw", image),
                                      ("/camera/depth/camera_info", info), ("/tf", tf),
                                      ("/odom", odom), ("/ground_truth/pose", gt)):
                    writer.write(conns[name], ns,
                                 store.serialize_cdr(message, topics[name]))
        files = tuple(sorted(str(p.relative_to(bag)) for p in bag.rglob("*") if p.is_file()))
        replace_dir(bag, out_dir)
    finally:
        shutil.rmtree(tmp_parent, ignore_errors=True)
    return ExportSummary(out_dir, "rosbag", len(times), files)


def export_capture(capture_dir: str | os.PathLike, out_dir: str | os.PathLike, *,
                   format: str = "tum", **options) -> ExportSummary:
    """Export a capture in ``format`` (one of :data:`EXPORT_FORMATS`)."""
    if format == "tum":
        return export_tum(capture_dir, out_dir, **options)
    if format == "rosbag":
        return export_rosbag(capture_dir, out_dir, **options)
    raise ValueError(f"format must be one of {EXPORT_FORMATS}, got {format!r}")
