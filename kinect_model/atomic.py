"""Atomic outputs shared by every layer: a folder finished in a temporary sibling and renamed
into place, so a reader finds the previous complete folder or the new one, never half of one.

It sits in the lowest layer (``kinect_model`` imports nothing of the project) so that the
sensor's importer, ``sim``'s captures and ``eval`` can all use it.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

__all__ = ["replace_dir"]


def replace_dir(new: Path, target: Path) -> None:
    """Put the finished folder ``new`` at ``target``, replacing what was there.

    The old folder is moved aside first and removed only once the new one is in place.
    """
    new, target = Path(new), Path(target)
    if target.exists():
        old = target.with_name(f".{target.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        os.replace(target, old)
        os.replace(new, target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(new, target)
