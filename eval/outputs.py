"""What every writing command may replace, in one place (issue 15).

The rule (:mod:`kinect_model.atomic` holds its machinery, so that ``sim`` and ``mapping`` use
it too):

* an output folder is replaced only if it is absent, empty, or an earlier floorbench output of
  the same kind (its manifest is there and every file in it is one the command writes);
* never one that is, holds or lies inside one of the command's inputs, and never ``/``, the
  home folder, the current folder or ``""``;
* ``--force`` lets the user replace anything else, but inputs are never touched;
* a folder is built in a temporary sibling and swapped in whole; the temporaries of a killed
  run are removed when the same output is next written, and SIGTERM cleans up like Ctrl-C.

This module adds the kinds of the ``eval`` commands (a run, a sweep, a regression run), the
``--force`` option, checks for single-file outputs and the clean-up of sweep cells' temporary
folders.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
from pathlib import Path

from kinect_model.atomic import (
    CAPTURE_FOLDER,
    OutputError,
    OutputKind,
    building_dir,
    check_output_dir,
    check_output_file,
    clean_stale_temporaries,
    terminate_as_interrupt,
)

__all__ = ["CAPTURE_FOLDER", "MAP_FOLDER", "RUN_FOLDER", "REAL_TUM_FOLDER", "SWEEP_FOLDER",
           "REGRESS_FOLDER", "TRAIN_RL_FOLDER", "IN_RANGE_DIR_PREFIX", "OutputError", "add_force_option", "building_dir",
           "building_run_dir", "check_output_dir", "check_output_file", "is_json_with",
           "is_png", "clean_stale_temporaries", "clean_stale_cell_dirs", "CELL_DIR_PREFIX",
           "terminate_as_interrupt"]

_RUN_PATTERNS = ("metrics.json", "report.md", "report.html", "figures/*", "capture/*", "map/*",
                 "pose_comparison/*", "true_odometry_capture/*", "seeds/*", "table8/*",
                 "exp1/*", "exp2/*", "rules/*", "faces_*")
#: ``floorbench run exp1|exp2|table8|table9``: metrics.json is always written.
RUN_FOLDER = OutputKind("run folder", "metrics.json", _RUN_PATTERNS)
#: ``floorbench run real-tum``.
REAL_TUM_FOLDER = OutputKind("real-tum run folder", "real_tum.json",
                             ("real_tum.json", "real_tum.md", "real_tum.png", "report.md",
                              "capture/*", "map_*"))
#: ``floorbench sweep``: resumed in place (results.jsonl is appended to), never replaced.
SWEEP_FOLDER = OutputKind("sweep folder", "sweep.json",
                          ("sweep.json", "results.jsonl", "results.csv", "plots/*", "cells/*",
                           ".lock"))
#: ``floorbench regress --out``: its results.jsonl is started afresh each run.
REGRESS_FOLDER = OutputKind("regress folder", "results.jsonl",
                            ("results.jsonl", "results.csv", ".lock"))
#: ``floorbench train-rl --out``: written in place at every evaluation (a run can be stopped
#: early), so checked once before training and never swapped; curve.json is written first.
TRAIN_RL_FOLDER = OutputKind("train-rl folder", "curve.json",
                             ("curve.json", "summary.json", "curve.csv", "curve.png",
                              "model.zip"))

#: Sweep cells work in ``$TMPDIR/floorbench-cell-HASH-PID-XXXX``.
CELL_DIR_PREFIX = "floorbench-cell-"
#: ``map`` drops points beyond the declared range in ``$TMPDIR/floorbench-in-range-PID-XXXX``.
IN_RANGE_DIR_PREFIX = "floorbench-in-range-"
_CELL_DIR = re.compile(rf"^(?:{CELL_DIR_PREFIX}[0-9a-f]{{16}}|{IN_RANGE_DIR_PREFIX[:-1]})-"
                       r"(?:(?P<pid>\d+)-)?")


def __getattr__(name: str):
    if name == "MAP_FOLDER":  # mapping loads slowly; the parsers import this module
        from mapping.map_io import MAP_FOLDER

        return MAP_FOLDER
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def add_force_option(parser) -> None:
    """``--force``: replace an output that is not an earlier output of the command."""
    parser.add_argument("--force", action="store_true",
                        help="replace --out even if it is not an earlier output of this "
                             "command (its inputs are never replaced)")


def is_json_with(*keys: str):
    """A predicate: the file is a JSON object holding every one of ``keys``."""
    def check(path: Path) -> bool:
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError, RecursionError):
            return False
        return isinstance(data, dict) and all(key in data for key in keys)
    return check


def is_png(path: Path) -> bool:
    """Whether the file starts with the PNG signature."""
    try:
        with open(path, "rb") as handle:
            return handle.read(8) == b"\x89PNG\r\n\x1a\n"
    except OSError:
        return False


@contextlib.contextmanager
def building_run_dir(target: str | os.PathLike, kind: OutputKind, *, inputs=(),
                     force: bool = False):
    """:func:`kinect_model.atomic.building_dir` for a run folder whose files name their own
    paths: on success, the temporary folder's path in its JSON, Markdown and HTML files is
    replaced by ``target``'s before the swap, so they name where they end up."""
    target = Path(target)
    with building_dir(target, kind, inputs=inputs, force=force) as tmp:
        yield tmp
        _relocate_text(tmp, str(tmp), str(target))


def _relocate_text(folder: Path, old: str, new: str) -> None:
    from kinect_model.atomic import write_bytes_atomic

    for path in folder.rglob("*"):
        if path.suffix not in (".json", ".md", ".html") or not path.is_file():
            continue
        text = path.read_text(encoding="utf-8")
        if old in text:
            write_bytes_atomic(path, text.replace(old, new).encode("utf-8"))


def clean_stale_cell_dirs(tmp_root: str | os.PathLike | None = None) -> list[Path]:
    """Remove sweep cells' (and ``map``'s in-range) temporary folders whose process is gone.

    A folder named with a PID is stale once that process has ended; one without (written
    before PIDs were recorded) once it is older than a day.
    """
    import time

    from kinect_model.atomic import _alive

    root = Path(tmp_root or tempfile.gettempdir())
    removed = []
    try:
        entries = list(root.iterdir())
    except OSError:
        return removed
    for entry in entries:
        match = _CELL_DIR.match(entry.name)
        if match is None or not entry.is_dir() or entry.is_symlink():
            continue
        pid = match["pid"]
        if pid is not None:
            stale = not _alive(int(pid))
        else:
            try:
                stale = time.time() - entry.stat().st_mtime > 86400
            except OSError:
                continue
        if stale:
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed
