"""Reading the frames and odometry of a capture folder (the contract of DESIGN.md).

Mapping needs only ``capture.json``'s ``frames`` (file and odometry), so a real capture without
true poses or ground truth reads the same way. The manifest is checked against one schema, here
(:func:`validate_manifest`): the fields mapping needs must be there, every other field of the
contract (``kind``, ``sensor``, ``noise``, ``seed``, ``mesh``, ``scene``, ``true_pose``) must
be well formed when it is there, and a simulated capture that is to be scored must carry them
all (``simulated=True``).
"""

from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinect_model.atomic import json_loads_bounded
from kinect_model.errors import CaptureError

__all__ = ["MANIFEST_NAME", "SUPPORTED_SCHEMA_VERSIONS", "CAPTURE_KINDS", "FrameInput",
           "read_capture", "capture_frames", "read_manifest", "validate_manifest",
           "points_beyond_range", "drop_points_beyond_range", "RANGE_TOLERANCE",
           "ROLL_LIMIT_DEG", "unroll_rotation"]

#: ``kind`` of a capture as floorbench writes it: rendered by ``sim`` or imported from a real
#: sensor (other tools may name their own; scoring needs ``"simulated"``).
CAPTURE_KINDS = ("simulated", "real")
#: A reading counts as beyond the declared range past ``max_range_m * (1 + RANGE_TOLERANCE)``
#: (the noise model may push a reading at the limit a little beyond it).
RANGE_TOLERANCE = 0.1

MANIFEST_NAME = "capture.json"
SUPPORTED_SCHEMA_VERSIONS = (1,)
#: Largest |roll_deg| a manifest may record (a half turn either way covers every attitude).
ROLL_LIMIT_DEG = 180.0


@dataclass(frozen=True)
class FrameInput:
    """One frame to map.

    Attributes
    ----------
    file : str
        The frame's path as written in ``capture.json`` (relative to the capture folder).
    path : Path
        The resolved path of the PLY file.
    translation_m : (2,) tuple of float, metres
        ``[tx, ty]`` of the sensor in the map frame (odometry).
    rotation_deg : float, degrees
        Heading relative to the first frame, counter-clockwise about z (odometry).
    tilt_deg : float or None, degrees
        Optional ``frames[k].tilt_deg``: the sensor's tilt about its right axis, positive up
        (real captures from the importer). Used to level the frame when no plane qualifies as
        the floor.
    height_m : float or None, metres
        Optional ``frames[k].height_m``: the sensor's height above the floor, for the same
        fallback.
    roll_deg : float, degrees
        Optional ``frames[k].roll_deg`` (0 when missing, as in every manifest written before
        roll existed): the sensor's roll about its optical axis, positive turns the camera's
        right side up (:class:`scenes.model.Pose`). A rolled frame is mapped as the frame of
        the same sensor unrolled (:meth:`unroll`), so that levelling by the floor normal's
        minimal rotation (thesis 2.5) keeps the optical axis's heading, the heading the
        odometry gives (rolled 10 degrees at a tilt of -45, that rotation alone turns the
        frame 4.2 degrees about the vertical). A map's camera-frame fields of a rolled frame
        (its planes, floor plane and seed point) are then in the unrolled camera frame;
        ``unroll_rotation(roll_deg)`` takes the real camera frame there.
    """

    file: str
    path: Path
    translation_m: tuple[float, float]
    rotation_deg: float
    tilt_deg: float | None = None
    height_m: float | None = None
    roll_deg: float = 0.0

    def unroll(self, vertices: np.ndarray) -> np.ndarray:
        """The frame's vertices in the camera frame of the same sensor with no roll.

        Parameters
        ----------
        vertices : (n, 3) float, metres, this frame's camera frame

        Returns
        -------
        (n, 3) float64, metres
            ``vertices @ unroll_rotation(roll_deg).T``: turned about the optical axis (z) by
            the recorded roll. With no roll, ``vertices`` itself (the same object, the same
            bytes, so unrolled captures map exactly as before).
        """
        if self.roll_deg == 0.0:
            return vertices
        return np.asarray(vertices, dtype=np.float64) @ unroll_rotation(self.roll_deg).T


def unroll_rotation(roll_deg: float) -> np.ndarray:
    """Rotation from a rolled sensor's camera frame to the unrolled one's, (3, 3) float64.

    A sensor rolled by ``roll_deg`` about its optical axis (its right axis turned towards its
    up axis, :meth:`scenes.model.Pose.camera_to_world`) sees a point at ``p`` in its camera
    frame where the unrolled sensor sees it at ``unroll_rotation(roll_deg) @ p``: a turn of
    ``+roll_deg`` about the camera's z axis.
    """
    c, s = math.cos(math.radians(roll_deg)), math.sin(math.radians(roll_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _is_number(value: object) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def read_manifest(capture_dir: str | Path, *, simulated: bool = False) -> dict:
    """The validated ``capture.json`` of a capture folder (see :func:`validate_manifest`).

    Raises
    ------
    CaptureError
        A missing folder or manifest, bad JSON (or nested too deeply), a field that breaks the
        schema; the message names the file and the field.
    """
    folder = Path(capture_dir)
    if not folder.is_dir():
        raise CaptureError(f"{folder}: capture folder not found")
    manifest = folder / MANIFEST_NAME
    try:
        text = manifest.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CaptureError(f"{manifest}: missing (every capture folder has a {MANIFEST_NAME})") \
            from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CaptureError(f"{manifest}: cannot read: {exc}") from exc
    try:
        data = json_loads_bounded(text)
    except ValueError as exc:  # json.JSONDecodeError is one
        raise CaptureError(f"{MANIFEST_NAME}: not valid JSON: {exc}") from exc
    validate_manifest(data, MANIFEST_NAME, simulated=simulated)
    return data


def validate_manifest(data: object, where: str = MANIFEST_NAME, *,
                      simulated: bool = False) -> None:
    """Check a parsed ``capture.json`` against the capture-folder contract (DESIGN.md).

    Parameters
    ----------
    data : object
        The parsed JSON.
    where : str
        How messages name the file.
    simulated : bool
        Require what scoring needs: ``kind == "simulated"`` with ``sensor``, ``noise``,
        ``seed``, ``mesh``, ``scene`` and every frame's ``true_pose``.

    Raises
    ------
    CaptureError
        ``"capture.json: seed must be an integer >= 0, got nan"``.
    """
    if not isinstance(data, dict):
        raise CaptureError(f"{where}: must hold a JSON object, got {type(data).__name__}")
    if "schema_version" not in data:
        raise CaptureError(f"{where}: schema_version missing")
    version = data["schema_version"]
    if isinstance(version, bool) or version not in SUPPORTED_SCHEMA_VERSIONS:
        raise CaptureError(f"{where}: schema_version {version!r} is not supported "
                           f"(supported: {', '.join(map(str, SUPPORTED_SCHEMA_VERSIONS))})")
    frames = data.get("frames")
    if frames is None:
        raise CaptureError(f"{where}: frames missing")
    if not isinstance(frames, list) or not frames:
        raise CaptureError(f"{where}: frames must be a non-empty list, got {frames!r:.60}")
    kind = data.get("kind")
    if kind is not None and not (isinstance(kind, str) and kind.strip()):
        raise CaptureError(f"{where}: kind must be a name such as "
                           f"{' or '.join(map(repr, CAPTURE_KINDS))}, got {kind!r:.60}")
    if simulated:
        for name in ("kind", "sensor", "noise", "seed", "mesh", "scene"):
            if data.get(name) is None:
                raise CaptureError(f"{where}: {name} missing; a simulated capture (one that "
                                   "can be scored) records it")
        if data["kind"] != "simulated":
            raise CaptureError(f"{where}: kind is {data['kind']!r}; only simulated captures "
                               "carry the true poses and ground truth that scoring needs")
    _check_sensor(data.get("sensor"), where)
    for name in ("noise", "mesh", "scene", "odometry_noise", "import"):
        value = data.get(name)
        if value is not None and not isinstance(value, dict):
            raise CaptureError(f"{where}: {name} must be an object, got {value!r:.60}")
    seed = data.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise CaptureError(f"{where}: seed must be an integer >= 0, got {seed!r:.60}")
    scene = data.get("scene")
    if scene is not None and not (isinstance(scene.get("name"), str) and scene["name"]):
        raise CaptureError(f"{where}: scene.name must be a non-empty string, got "
                           f"{scene.get('name')!r:.60}")
    mesh = data.get("mesh")
    if mesh is not None and mesh.get("mode") not in (None, "grid", "fusion"):
        raise CaptureError(f"{where}: mesh.mode must be 'grid' or 'fusion', got "
                           f"{mesh.get('mode')!r:.60}")
    for k, frame in enumerate(frames):
        if not isinstance(frame, dict):
            continue  # _read_frame names it
        pose = frame.get("true_pose")
        if pose is None:
            if simulated:
                raise CaptureError(f"{where}: frames[{k}].true_pose missing; only simulated "
                                   "captures carry the true poses that scoring needs")
            continue
        if not isinstance(pose, dict):
            raise CaptureError(f"{where}: frames[{k}].true_pose must be an object, got "
                               f"{pose!r:.60}")
        for field_name in ("x", "y", "z", "yaw_deg", "tilt_deg"):
            value = pose.get(field_name)
            if not _is_number(value) or abs(value) > _MAX_COORDINATE:
                raise CaptureError(f"{where}: frames[{k}].true_pose.{field_name} must be a "
                                   f"finite number (|v| <= {_MAX_COORDINATE:g}), got "
                                   f"{value!r:.60}")
        roll = pose.get("roll_deg")          # optional: a missing roll is 0
        if roll is not None and (not _is_number(roll) or abs(roll) > ROLL_LIMIT_DEG):
            raise CaptureError(f"{where}: frames[{k}].true_pose.roll_deg must be a finite "
                               f"number within +-{ROLL_LIMIT_DEG:g} degrees, got {roll!r:.60}")


#: Poses and odometry beyond this (metres or degrees) are not a floor capture.
_MAX_COORDINATE = 1e6


def _check_sensor(sensor: object, where: str) -> None:
    if sensor is None:
        return
    if not isinstance(sensor, dict):
        raise CaptureError(f"{where}: sensor must be an object, got {sensor!r:.60}")
    for name in ("width", "height"):
        value = sensor.get(name)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                  or value < 1):
            raise CaptureError(f"{where}: sensor.{name} must be an integer >= 1, got "
                               f"{value!r:.60}")
    for name in ("min_range_m", "max_range_m"):
        value = sensor.get(name)
        if value is not None and (not _is_number(value) or value < 0):
            raise CaptureError(f"{where}: sensor.{name} must be a finite number >= 0, got "
                               f"{value!r:.60}")
    low, high = sensor.get("min_range_m"), sensor.get("max_range_m")
    if _is_number(low) and _is_number(high) and high <= low:
        raise CaptureError(f"{where}: sensor.max_range_m ({high}) must exceed min_range_m "
                           f"({low})")


def read_capture(capture_dir: str | Path) -> list[FrameInput]:
    """The frames of a capture folder, in order, with their odometry.

    Parameters
    ----------
    capture_dir : str or Path
        Folder holding ``capture.json`` and the PLY frames it names.

    Returns
    -------
    list of FrameInput
        At least one.

    Raises
    ------
    CaptureError
        Naming the file and the field: a missing folder or manifest, bad JSON, an unsupported
        ``schema_version``, a missing or ill-typed field (``capture.json:
        frames[3].odometry.rotation_deg missing``), a frame path that is absolute or escapes the
        folder, or a frame file that does not exist or is not a regular file.
    """
    return capture_frames(capture_dir, read_manifest(capture_dir))


def capture_frames(capture_dir: str | Path, manifest: dict) -> list[FrameInput]:
    """:func:`read_capture` for a manifest already read (:func:`read_manifest`), so a caller
    that needs more of ``capture.json`` than the frames reads it once."""
    folder = Path(capture_dir)
    root = folder.resolve()
    return [_read_frame(entry, f"{MANIFEST_NAME}: frames[{k}]", folder, root)
            for k, entry in enumerate(manifest["frames"])]


def _read_frame(entry: object, where: str, folder: Path, root: Path) -> FrameInput:
    if not isinstance(entry, dict):
        raise CaptureError(f"{where} must be an object, got {entry!r:.60}")
    file = entry.get("file")
    if file is None:
        raise CaptureError(f"{where}.file missing")
    if not isinstance(file, str) or not file:
        raise CaptureError(f"{where}.file must be a non-empty string, got {file!r:.60}")
    relative = Path(file)
    if relative.is_absolute():
        raise CaptureError(f"{where}.file must be relative to the capture folder, got {file!r}")
    try:
        path = (folder / relative).resolve()
    except (RuntimeError, OSError):  # Python 3.11 raises RuntimeError for a symlink loop
        raise CaptureError(f"{where}.file: {file!r} is a symbolic link loop") from None
    if not path.is_relative_to(root):
        raise CaptureError(f"{where}.file escapes the capture folder: {file!r}")
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise CaptureError(f"{where}.file: {file!r} not found in {folder}") from None
    except OSError as exc:
        raise CaptureError(f"{where}.file: {file!r} cannot be opened: "
                           f"{exc.strerror or exc}") from None
    if stat.S_ISDIR(mode):
        raise CaptureError(f"{where}.file: {file!r} is a folder, not a PLY file")
    if not stat.S_ISREG(mode):
        raise CaptureError(f"{where}.file: {file!r} is not a regular file (a FIFO, socket or "
                           "device), not a PLY file")

    odometry = entry.get("odometry")
    if odometry is None:
        raise CaptureError(f"{where}.odometry missing")
    if not isinstance(odometry, dict):
        raise CaptureError(f"{where}.odometry must be an object, got {odometry!r:.60}")
    translation = odometry.get("translation_m")
    if translation is None:
        raise CaptureError(f"{where}.odometry.translation_m missing")
    if not (isinstance(translation, list) and len(translation) == 2
            and all(_is_number(v) and abs(v) <= _MAX_COORDINATE for v in translation)):
        raise CaptureError(f"{where}.odometry.translation_m must be 2 finite numbers [tx, ty] "
                           f"(metres, |v| <= {_MAX_COORDINATE:g}), got {translation!r:.60}")
    rotation = odometry.get("rotation_deg")
    if rotation is None:
        raise CaptureError(f"{where}.odometry.rotation_deg missing")
    if not _is_number(rotation) or abs(rotation) > _MAX_COORDINATE:
        raise CaptureError(f"{where}.odometry.rotation_deg must be a finite number "
                           f"(|v| <= {_MAX_COORDINATE:g}), got {rotation!r:.60}")
    optional = {}
    for name, check, requirement in (("tilt_deg", lambda v: -90 < v < 90, "in (-90, 90)"),
                                     ("height_m", lambda v: v > 0, "> 0"),
                                     ("roll_deg", lambda v: abs(v) <= ROLL_LIMIT_DEG,
                                      f"within +-{ROLL_LIMIT_DEG:g}")):
        value = entry.get(name)
        if value is None:
            continue
        if not _is_number(value) or not check(value):
            raise CaptureError(f"{where}.{name} must be a finite number {requirement}, "
                               f"got {value!r:.60}")
        optional[name] = float(value)
    return FrameInput(file=file, path=path,
                      translation_m=(float(translation[0]), float(translation[1])),
                      rotation_deg=float(rotation), **optional)


# ----------------------------------------------------------------------------- declared range

def points_beyond_range(capture_dir: str | Path) -> dict[str, int]:
    """Per frame file, how many vertices lie beyond the capture's declared range.

    A vertex's range is its depth along the sensor's axis (``-z`` in the Kinect camera frame);
    it is beyond when deeper than ``sensor.max_range_m * (1 + RANGE_TOLERANCE)``. A capture
    without ``sensor.max_range_m`` declares no range: nothing is beyond.

    Returns
    -------
    dict of str to int
        ``{frames[k].file: count}`` for the frames with any such vertex, in frame order.
    """
    from kinect_model.ply import read_ply_arrays

    limit = _range_limit(capture_dir)
    if limit is None:
        return {}
    found = {}
    for frame in read_capture(capture_dir):
        vertices, _ = read_ply_arrays(frame.path)
        count = int((-vertices[:, 2] > limit).sum()) if len(vertices) else 0
        if count:
            found[frame.file] = count
    return found


def _range_limit(capture_dir: str | Path) -> float | None:
    sensor = read_manifest(capture_dir).get("sensor") or {}
    max_range = sensor.get("max_range_m")
    return None if max_range is None else float(max_range) * (1.0 + RANGE_TOLERANCE)


def drop_points_beyond_range(capture_dir: str | Path, out_dir: str | Path) -> dict[str, int]:
    """A copy of a capture folder without the vertices beyond its declared range.

    Writes ``out_dir/capture.json`` (the same manifest) and every frame, the ones with
    vertices beyond the range (:func:`points_beyond_range`) without those vertices and the
    faces that use them. The frame files keep their names, so a map of the copy names the
    original's frames.

    Parameters
    ----------
    capture_dir : path
    out_dir : path
        An empty or absent folder (a temporary one: the copy is for mapping only).

    Returns
    -------
    dict of str to int
        The vertices dropped per frame file (frames with none are left out).
    """
    import shutil

    import numpy as np

    from kinect_model.ply import read_ply_arrays, write_ply

    folder, out = Path(capture_dir), Path(out_dir)
    limit = _range_limit(folder)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(folder / MANIFEST_NAME, out / MANIFEST_NAME)
    dropped = {}
    for frame in read_capture(folder):
        target = out / frame.file
        target.parent.mkdir(parents=True, exist_ok=True)
        vertices, faces = read_ply_arrays(frame.path)
        far = (-vertices[:, 2] > limit) if (limit is not None and len(vertices)) else None
        if far is None or not far.any():
            shutil.copyfile(frame.path, target)
            continue
        keep = ~far
        index = np.full(len(vertices), -1, dtype=np.int64)
        index[keep] = np.arange(int(keep.sum()))
        faces = np.asarray(faces, dtype=np.int64)
        faces = faces[keep[faces].all(axis=1)] if len(faces) else faces.reshape(0, 3)
        write_ply(target, np.asarray(vertices[keep], dtype=np.float64), index[faces])
        dropped[frame.file] = int(far.sum())
    return dropped
