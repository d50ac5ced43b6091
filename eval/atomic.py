"""Atomic file writes: a temporary file in the same folder, then ``os.replace``.

A reader never sees a half-written file: it finds the previous complete one or the new one.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from kinect_model.atomic import write_bytes_atomic as _write_bytes_atomic

__all__ = ["write_bytes_atomic", "write_text_atomic", "write_json_atomic"]


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """:func:`kinect_model.atomic.write_bytes_atomic`, creating the folder if needed."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    _write_bytes_atomic(path, data)


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | os.PathLike, data) -> None:
    write_text_atomic(path, json.dumps(data, indent=2, allow_nan=False) + "\n")
