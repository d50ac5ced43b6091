"""Real depth images into a capture folder: 16-bit PNG/PGM + intrinsics + optional poses.

A real capture is the folder of DESIGN.md without true poses and ground truth
(``"kind": "real"``): one PLY mesh per image in the Kinect camera frame, and per frame the
odometry the mapping pipeline merges with. With poses, the odometry follows from them; without,
every frame gets zero odometry (a single frame, or frames to be mapped one by one).

Poses are camera-to-world, for the usual optical camera frame (x right, y down, z forward), as
``timestamp tx ty tz qx qy qz qw`` (TUM RGB-D) or ``tx ty tz qx qy qz qw`` lines; line k belongs
to image k. The odometry is the sensor's motion in the common map frame (thesis 2.5): the
translation of its optical centre on the floor plane and its heading about the vertical,
relative to the first frame. The vertical is ``world_up`` when the pose's world knows gravity
(TUM: ``+z``), else the first camera's up. Each frame also records the full pose
(``pose_world``) and, with a known ``world_up``, the sensor's tilt, its roll about the optical
axis and its height above the world's origin plane (``tilt_deg``, ``roll_deg``, ``height_m``;
TUM's floor is near z = 0), which the mapping may use to level a frame.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinect_model.atomic import CAPTURE_FOLDER, FolderWriter, building_dir, check_output_dir
from kinect_model.errors import CaptureError
from kinect_model.fusion import FusionParams, fusion_mesh
from kinect_model.mesh import organized_mesh
from kinect_model.ply import write_ply
from kinect_model.spec import KinectSpec

__all__ = ["DepthImportError", "read_depth_image", "read_poses", "import_depth",
           "ImportSummary", "quaternion_to_matrix", "WORLD_UP_AXES", "list_depth_images"]

#: Names of the world axes ``world_up`` may take.
WORLD_UP_AXES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0),
                 "+z": (0, 0, 1), "-z": (0, 0, -1)}
#: Optical camera frame (x right, y down, z forward) -> Kinect frame (x right, y up, -z forward).
_OPTICAL_TO_KINECT = np.diag([1.0, -1.0, -1.0])
_IMAGE_SUFFIXES = (".png", ".pgm")
#: Largest depth image read (4096 x 4096; depth cameras give 640 x 480 to 1280 x 720), checked
#: from the header before any pixel is decoded.
MAX_IMAGE_PIXELS = 4096 * 4096


class DepthImportError(CaptureError):
    """A depth image or pose file that cannot be imported; the message names the file."""


# --------------------------------------------------------------------------------------------
# Reading


def read_depth_image(path: str | os.PathLike, *, depth_scale: float,
                     pgm_byte_order: str = "big") -> np.ndarray:
    """A 16-bit depth image in metres.

    Parameters
    ----------
    path : path to a ``.png`` (16-bit greyscale) or ``.pgm`` (binary P5, maxval > 255)
    depth_scale : float, > 0
        Stored units per metre: 5000 for TUM RGB-D, 1000 for millimetres.
    pgm_byte_order : {"big", "little"}
        Byte order of a PGM's 16-bit samples. The format says big-endian; some writers (e.g.
        raw Kinect dumps) store little-endian regardless of the header.

    Returns
    -------
    depth : (H, W) float64, metres, 0 = no reading

    Raises
    ------
    DepthImportError
        Not a 16-bit image, or a malformed PGM.
    """
    if not (isinstance(depth_scale, (int, float)) and math.isfinite(depth_scale)
            and depth_scale > 0):
        raise ValueError(f"depth_scale must be a number > 0 (units per metre), got "
                         f"{depth_scale!r}")
    if pgm_byte_order not in ("big", "little"):
        raise ValueError(f"pgm_byte_order must be 'big' or 'little', got {pgm_byte_order!r}")
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".pgm":
        raw = _read_pgm(path, pgm_byte_order)
    elif suffix == ".png":
        raw = _read_png(path)
    else:
        raise DepthImportError(f"{path}: unknown depth image type {suffix!r} (need .png or "
                               ".pgm)")
    return raw.astype(np.float64) / float(depth_scale)


def _read_png(path: Path) -> np.ndarray:
    import warnings

    from PIL import Image, UnidentifiedImageError

    _check_regular_file(path)
    try:
        with warnings.catch_warnings():
            # the size is checked below, against our own limit, before anything is decoded
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as image:
                mode = image.mode
                width, height = image.size
                if width * height > MAX_IMAGE_PIXELS:
                    raise DepthImportError(f"{path}: image is {width}x{height}, more than "
                                           f"{MAX_IMAGE_PIXELS} pixels (not a depth image of a "
                                           "depth camera)")
                data = np.array(image)
    except Image.DecompressionBombError:  # PIL's own limit, far above ours
        raise DepthImportError(f"{path}: image has more than {MAX_IMAGE_PIXELS} pixels (not a "
                               "depth image of a depth camera)") from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise DepthImportError(f"{path}: no such depth image") from None
        raise DepthImportError(f"{path}: not a readable PNG: {exc}") from None
    if mode not in ("I;16", "I;16B", "I;16L", "I") or data.ndim != 2:
        raise DepthImportError(f"{path}: expected a 16-bit greyscale depth image, got PNG mode "
                               f"{mode!r}")
    if data.size and (data.min() < 0 or data.max() > 65535):
        raise DepthImportError(f"{path}: values outside the 16-bit range")
    return data.astype(np.uint16)


_PGM_HEADER = re.compile(rb"\AP5\s+(?:#[^\n]*\n\s*)*(\d+)\s+(?:#[^\n]*\n\s*)*(\d+)\s+"
                         rb"(?:#[^\n]*\n\s*)*(\d+)\s")


def _check_regular_file(path: Path) -> None:
    """A clear line for a depth "image" that is a folder, a FIFO, a device or a dangling link."""
    try:
        info = path.stat()
    except FileNotFoundError:
        if path.is_symlink():
            raise DepthImportError(f"{path}: a symbolic link to nothing") from None
        raise DepthImportError(f"{path}: no such depth image") from None
    except OSError as exc:  # ELOOP: a symlink loop
        raise DepthImportError(f"{path}: cannot open: {exc.strerror or exc}") from None
    if not stat.S_ISREG(info.st_mode):
        what = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file (a FIFO, " \
            "socket or device)"
        raise DepthImportError(f"{path}: {what}, not a file to read")


def _read_pgm(path: Path, byte_order: str) -> np.ndarray:
    _check_regular_file(path)
    data = path.read_bytes()
    match = _PGM_HEADER.match(data)
    if match is None:
        raise DepthImportError(f"{path}: not a binary PGM (expected 'P5 width height maxval')")
    width, height, maxval = (int(g) for g in match.groups())
    if width * height > MAX_IMAGE_PIXELS:
        raise DepthImportError(f"{path}: image is {width}x{height}, more than "
                               f"{MAX_IMAGE_PIXELS} pixels (not a depth image of a depth camera)")
    if maxval < 256 or maxval > 65535:
        raise DepthImportError(f"{path}: expected 16-bit samples (maxval 256-65535), got "
                               f"maxval {maxval}")
    start = match.end()
    needed = 2 * width * height
    if len(data) - start < needed:
        raise DepthImportError(f"{path}: truncated: {width}x{height} 16-bit samples need "
                               f"{needed} bytes, the file holds {len(data) - start}")
    dtype = ">u2" if byte_order == "big" else "<u2"
    return np.frombuffer(data, dtype, width * height, start).reshape(height, width)


def read_poses(path: str | os.PathLike) -> list[tuple[np.ndarray, np.ndarray]]:
    """Camera-to-world poses, one per non-comment line.

    Parameters
    ----------
    path : path
        Lines ``timestamp tx ty tz qx qy qz qw`` (TUM) or ``tx ty tz qx qy qz qw``; blank lines
        and lines starting with ``#`` are skipped.

    Returns
    -------
    list of (t, q)
        ``t`` (3,) float64 metres; ``q`` (4,) float64 unit quaternion ``[qx, qy, qz, qw]``.
    """
    path = Path(path)
    _check_regular_file(path)
    try:
        text_lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise DepthImportError(f"{path}: cannot read the pose file: {exc}") from None
    poses = []
    for line_no, line in enumerate(text_lines, start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        try:
            values = [float(v) for v in text.replace(",", " ").split()]
        except ValueError:
            raise DepthImportError(f"{path}: line {line_no}: not numbers: {text[:60]!r}") \
                from None
        if len(values) not in (7, 8):
            raise DepthImportError(f"{path}: line {line_no}: expected 'tx ty tz qx qy qz qw' "
                                   f"with an optional leading timestamp, got {len(values)} "
                                   "values")
        values = values[-7:]
        if not all(math.isfinite(v) for v in values):
            raise DepthImportError(f"{path}: line {line_no}: a value is not finite")
        t, q = np.array(values[:3]), np.array(values[3:])
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > 1e-2:
            raise DepthImportError(f"{path}: line {line_no}: quaternion [qx qy qz qw] has "
                                   f"length {norm:.4f}, expected 1")
        poses.append((t, q / norm))
    if not poses:
        raise DepthImportError(f"{path}: no poses")
    return poses


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion ``[qx, qy, qz, qw]``."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


# --------------------------------------------------------------------------------------------
# Odometry from poses


def _odometry(poses: list[tuple[np.ndarray, np.ndarray]], world_up: str | None) -> list[dict]:
    """Per pose: odometry in the common map frame, plus tilt and height when gravity is known."""
    rotations = [quaternion_to_matrix(q) @ _OPTICAL_TO_KINECT for _, q in poses]  # Kinect->world
    if world_up is None:
        up = rotations[0][:, 1]                      # the first camera's up
    else:
        up = np.asarray(WORLD_UP_AXES[world_up], dtype=np.float64)
    # a right-handed horizontal basis (e1, e2) with e1 x e2 = up
    helper = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(helper, up)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)

    def heading(rotation: np.ndarray) -> float:
        forward = -rotation[:, 2]
        horizontal = forward - (forward @ up) * up
        if np.linalg.norm(horizontal) < 1e-6:       # looking straight down: use the camera's up
            horizontal = rotation[:, 1] - (rotation[:, 1] @ up) * up
        return math.atan2(horizontal @ e2, horizontal @ e1)

    yaw0 = heading(rotations[0])
    p0 = poses[0][0]
    forward0 = math.cos(yaw0) * e1 + math.sin(yaw0) * e2
    left0 = np.cross(up, forward0)
    out = []
    for (t, q), rotation in zip(poses, rotations):
        d = t - p0
        d = d - (d @ up) * up
        rotation_deg = math.degrees(heading(rotation) - yaw0)
        rotation_deg = (rotation_deg + 180.0) % 360.0 - 180.0
        entry = {
            "odometry": {"translation_m": [float(-d @ forward0), float(-d @ left0)],
                         "rotation_deg": float(rotation_deg)},
            "pose_world": {"t": [float(v) for v in t], "q": [float(v) for v in q]},
        }
        if world_up is not None:
            forward = -rotation[:, 2]
            entry["tilt_deg"] = float(math.degrees(math.asin(np.clip(forward @ up, -1, 1))))
            # the turn about the optical axis, positive with the camera's right side up
            # (scenes.model.Pose.roll_deg): levelling turns it out first (FrameInput.unroll)
            entry["roll_deg"] = float(math.degrees(math.atan2(rotation[:, 0] @ up,
                                                              rotation[:, 1] @ up)))
            entry["height_m"] = float(t @ up)
        out.append(entry)
    return out


# --------------------------------------------------------------------------------------------
# Writing the capture


@dataclass(frozen=True)
class ImportSummary:
    """What :func:`import_depth` wrote."""

    path: Path
    n_frames: int
    n_vertices: tuple[int, ...]
    n_faces: tuple[int, ...]


def list_depth_images(source: str | os.PathLike) -> list[Path]:
    """The depth images of a folder (``*.png``, ``*.pgm``, sorted by name) or one file."""
    source = Path(source)
    if source.is_dir():
        images = sorted(p for p in source.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES)
        if not images:
            raise DepthImportError(f"{source}: no .png or .pgm depth images in the folder")
        return images
    if not source.exists() and not source.is_symlink():
        raise DepthImportError(f"{source}: no such depth image or folder")
    _check_regular_file(source)
    return [source]


def import_depth(images: list[str | os.PathLike], out_dir: str | os.PathLike, *,
                 spec: KinectSpec, depth_scale: float, poses: str | os.PathLike | None = None,
                 world_up: str | None = None, pgm_byte_order: str = "big",
                 mesh: str = "grid", max_jump_ratio: float = 0.05,
                 fusion: FusionParams | None = None,
                 encoding: str = "binary_little_endian", progress=None,
                 force: bool = False) -> ImportSummary:
    """Turn real depth images into a capture folder.

    Parameters
    ----------
    images : list of paths
        16-bit depth images, in frame order; each ``(spec.height, spec.width)``.
    out_dir : path
        The capture folder, built in a temporary sibling and swapped in whole. It replaces only
        an absent or empty folder or an earlier capture folder (else ``force``), and never one
        that is, holds or lies inside an input (an image, the pose file), even with ``force``.
    spec : KinectSpec
        With the camera's intrinsics (:meth:`KinectSpec.from_intrinsics`); readings outside
        ``[spec.min_range_m, spec.max_range_m]`` are dropped.
    depth_scale : float
        Stored units per metre (TUM 5000, millimetres 1000).
    poses : path, optional
        A pose file (see :func:`read_poses`) with one line per image.
    world_up : {"+x", "-x", "+y", "-y", "+z", "-z"} or None
        The world axis pointing up in the pose file (TUM: ``"+z"``); None if unknown.
    pgm_byte_order : {"big", "little"}
    mesh : {"grid", "fusion"}
    max_jump_ratio : float
    fusion : FusionParams, optional
    encoding : {"binary_little_endian", "binary_big_endian", "ascii"}
    progress : callable(done, total), optional
    force : bool
        Replace an ``out_dir`` that is not an earlier capture folder.

    Returns
    -------
    ImportSummary

    Raises
    ------
    kinect_model.atomic.OutputError
        For an ``out_dir`` that must not be replaced (checked before any image is read).
    """
    images = [Path(p) for p in images]
    if not images:
        raise ValueError("images must name at least one depth image")
    if world_up is not None and world_up not in WORLD_UP_AXES:
        raise ValueError(f"world_up must be one of {sorted(WORLD_UP_AXES)} or None, got "
                         f"{world_up!r}")
    if world_up is not None and poses is None:
        raise ValueError("world_up needs poses")
    if mesh not in ("grid", "fusion"):
        raise ValueError(f"mesh must be 'grid' or 'fusion', got {mesh!r}")
    pose_list = read_poses(poses) if poses is not None else None
    if pose_list is not None and len(pose_list) != len(images):
        raise DepthImportError(f"{poses}: {len(pose_list)} poses for {len(images)} depth "
                               "images (line k must belong to image k)")
    extra = _odometry(pose_list, world_up) if pose_list is not None else [
        {"odometry": {"translation_m": [0.0, 0.0], "rotation_deg": 0.0}} for _ in images]
    fusion = FusionParams() if (fusion is None and mesh == "fusion") else fusion

    out_dir = check_output_dir(out_dir, CAPTURE_FOLDER, force=force,
                               inputs=[*images, *([poses] if poses is not None else [])])
    # built in a temporary swapped in whole; a background writer writes and syncs each frame's
    # PLY while the next image is read and meshed (kinect_model.atomic.FolderWriter)
    with building_dir(out_dir) as tmp, FolderWriter(tmp) as writer:
        (tmp / "frames").mkdir()
        frames, n_vertices, n_faces = [], [], []
        for k, image in enumerate(images):
            depth = read_depth_image(image, depth_scale=depth_scale,
                                     pgm_byte_order=pgm_byte_order)
            if depth.shape != (spec.height, spec.width):
                raise DepthImportError(f"{image}: image is {depth.shape[1]}x{depth.shape[0]}, "
                                       f"the sensor spec is {spec.width}x{spec.height}")
            depth[(depth < spec.min_range_m) | (depth > spec.max_range_m)] = 0.0
            if mesh == "grid":
                vertices, faces = organized_mesh(depth, spec, max_jump_ratio=max_jump_ratio)
            else:
                vertices, faces = fusion_mesh(depth, spec, fusion)
            name = f"frames/frame_{k:03d}.ply"
            write_ply(tmp / name, vertices, faces, encoding=encoding, writer=writer)
            n_vertices.append(len(vertices))
            n_faces.append(len(faces))
            frames.append({"file": name, "source": str(image), **extra[k]})
            if progress is not None:
                progress(k + 1, len(images))
        mesh_info = {"mode": mesh, "max_jump_ratio": max_jump_ratio, "encoding": encoding}
        if mesh == "fusion":
            mesh_info["fusion"] = fusion.to_dict()
        manifest = {
            "schema_version": 1,
            "kind": "real",
            "sensor": spec.to_dict(),
            "noise": None,
            "mesh": mesh_info,
            "import": {
                "depth_scale": depth_scale, "pgm_byte_order": pgm_byte_order,
                "poses": None if poses is None else str(poses), "world_up": world_up,
                "pose_convention": "camera-to-world of the optical frame (x right, y down, "
                                   "z forward); q = [qx, qy, qz, qw]",
            },
            "frames": frames,
        }
        writer.write(tmp / "capture.json", (json.dumps(manifest, indent=2) + "\n").encode())
    return ImportSummary(out_dir, len(frames), tuple(n_vertices), tuple(n_faces))
