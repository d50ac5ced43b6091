"""Reading the frames and odometry of a capture folder (the contract of DESIGN.md).

Only ``capture.json``'s ``frames`` (file and odometry) are read: mapping needs nothing else, so a
real capture without true poses or ground truth reads the same way.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from kinect_model.errors import CaptureError

__all__ = ["MANIFEST_NAME", "SUPPORTED_SCHEMA_VERSIONS", "FrameInput", "read_capture"]

MANIFEST_NAME = "capture.json"
SUPPORTED_SCHEMA_VERSIONS = (1,)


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
    """

    file: str
    path: Path
    translation_m: tuple[float, float]
    rotation_deg: float
    tilt_deg: float | None = None
    height_m: float | None = None


def _is_number(value: object) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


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
        folder, or a frame file that does not exist.
    """
    folder = Path(capture_dir)
    if not folder.is_dir():
        raise CaptureError(f"{folder}: capture folder not found")
    manifest = folder / MANIFEST_NAME
    where = MANIFEST_NAME
    try:
        text = manifest.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CaptureError(f"{manifest}: missing (every capture folder has a {MANIFEST_NAME})") \
            from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CaptureError(f"{manifest}: cannot read: {exc}") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CaptureError(f"{where}: not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise CaptureError(f"{where}: must hold a JSON object, got {type(data).__name__}")

    if "schema_version" not in data:
        raise CaptureError(f"{where}: schema_version missing")
    if data["schema_version"] not in SUPPORTED_SCHEMA_VERSIONS:
        raise CaptureError(f"{where}: schema_version {data['schema_version']!r} is not supported "
                           f"(supported: {', '.join(map(str, SUPPORTED_SCHEMA_VERSIONS))})")
    frames = data.get("frames")
    if frames is None:
        raise CaptureError(f"{where}: frames missing")
    if not isinstance(frames, list) or not frames:
        raise CaptureError(f"{where}: frames must be a non-empty list, got {frames!r:.60}")

    root = folder.resolve()
    return [_read_frame(entry, f"{where}: frames[{k}]", folder, root)
            for k, entry in enumerate(frames)]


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
    path = (folder / relative).resolve()
    if not path.is_relative_to(root):
        raise CaptureError(f"{where}.file escapes the capture folder: {file!r}")
    if not path.is_file():
        raise CaptureError(f"{where}.file: {file!r} not found in {folder}")

    odometry = entry.get("odometry")
    if odometry is None:
        raise CaptureError(f"{where}.odometry missing")
    if not isinstance(odometry, dict):
        raise CaptureError(f"{where}.odometry must be an object, got {odometry!r:.60}")
    translation = odometry.get("translation_m")
    if translation is None:
        raise CaptureError(f"{where}.odometry.translation_m missing")
    if not (isinstance(translation, list) and len(translation) == 2
            and all(_is_number(v) for v in translation)):
        raise CaptureError(f"{where}.odometry.translation_m must be 2 finite numbers [tx, ty], "
                           f"got {translation!r:.60}")
    rotation = odometry.get("rotation_deg")
    if rotation is None:
        raise CaptureError(f"{where}.odometry.rotation_deg missing")
    if not _is_number(rotation):
        raise CaptureError(f"{where}.odometry.rotation_deg must be a finite number, "
                           f"got {rotation!r:.60}")
    optional = {}
    for name, check, requirement in (("tilt_deg", lambda v: -90 < v < 90, "in (-90, 90)"),
                                     ("height_m", lambda v: v > 0, "> 0")):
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
