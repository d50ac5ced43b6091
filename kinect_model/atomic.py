"""Safe outputs shared by every layer: what a command may replace, and how it replaces it.

One rule for every folder a command writes (a capture, a map, a run, a sweep):

* a folder is replaced only if it is absent, empty, or a previous floorbench output of the same
  kind (:class:`OutputKind`: its marker file is there and every file in it is one the command
  writes); anything else needs ``force=True``;
* never one that is, contains or lies inside one of the command's inputs, even with ``force``;
* ``/``, the home folder, the current folder (and their ancestors) and ``""`` are refused always.

The new folder is built in a temporary sibling (``.NAME.PID-XXXX.tmp``) and swapped in whole
(:func:`building_dir`), so a reader finds the previous complete output or the new one, never
half of one; a command writing many large files into it (a capture's frames) can hand them to a
:class:`FolderWriter`, which writes and syncs them in the background and has them all on disk
before the swap. Temporaries left by a killed process (its PID is no longer alive) are removed the
next time the same target is written, and a swap cut short between its two renames is undone.
While a folder is being built, SIGTERM raises :class:`Terminated` (a ``KeyboardInterrupt``) so
the temporary is removed as on Ctrl-C.

It sits in the lowest layer (``kinect_model`` imports nothing of the project) so that the
sensor's importer, ``sim``'s captures, ``mapping``'s maps and ``eval`` can all use it.
"""

from __future__ import annotations

import contextlib
import fnmatch
import json
import os
import re
import shutil
import signal
import queue
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

from kinect_model.errors import FloorbenchError

__all__ = ["CAPTURE_FOLDER", "FolderWriter", "OutputError", "OutputKind", "Terminated",
           "building_dir", "check_output_dir",
           "check_output_file", "clean_stale_temporaries", "json_loads_bounded",
           "replace_dir", "terminate_as_interrupt", "write_bytes_atomic", "MAX_JSON_DEPTH"]

#: Deepest JSON nesting any floorbench file needs (a scene: 6 levels) with a wide margin.
MAX_JSON_DEPTH = 64


class OutputError(FloorbenchError):
    """An output path the command must not write (it would lose the user's files)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, turned into an interrupt so that temporaries are cleaned up on the way out."""


@dataclass(frozen=True)
class OutputKind:
    """What a previous output of one command looks like.

    Parameters
    ----------
    name : str
        For messages: ``"capture folder"``.
    marker : str
        A file the command always writes (its manifest): ``"capture.json"``.
    patterns : tuple of str
        ``fnmatch`` patterns of every file path (relative, ``/``-separated) the command writes;
        ``*`` matches across ``/``.
    """

    name: str
    marker: str
    patterns: tuple[str, ...]

    def foreign_file(self, folder: Path) -> str | None:
        """The first file under ``folder`` this kind never writes, or None."""
        for root, dirs, files in os.walk(folder):
            dirs.sort()
            for name in sorted(files) + [d for d in dirs if Path(root, d).is_symlink()]:
                relative = Path(root, name).relative_to(folder).as_posix()
                if not any(fnmatch.fnmatchcase(relative, p) for p in self.patterns):
                    return relative
        return None


#: A capture folder (DESIGN.md), as ``floorbench capture`` and ``import-depth`` write it.
CAPTURE_FOLDER = OutputKind("capture folder", "capture.json",
                            ("capture.json", "ground_truth.geojson", "frames/*.ply"))


# ----------------------------------------------------------------------------- the rule

def _resolve(path: str | os.PathLike) -> Path:
    return Path(os.path.abspath(os.path.expanduser(os.fspath(path)))).resolve()


def _contains(outer: Path, inner: Path) -> bool:
    return inner == outer or inner.is_relative_to(outer)


def _check_path_text(target: str | os.PathLike, what: str) -> Path:
    text = os.fspath(target)
    if not isinstance(text, str) or not text.strip():
        raise OutputError(f"{what} is empty: give a folder name")
    if Path(text).name in ("", ".", ".."):
        resolved = _resolve(text)
        if resolved.parent == resolved or resolved.name == "":
            raise OutputError(f"{what} {text!r} is the root folder: give a folder of its own")
    return Path(text)


def _refuse_special(target: Path, resolved: Path, what: str) -> None:
    specials = {"the root folder": Path("/").resolve(), "the home folder": _resolve("~"),
                "the current folder": _resolve(".")}
    for label, special in specials.items():
        if _contains(resolved, special):
            relation = "is" if resolved == special else "contains"
            raise OutputError(f"{what} {str(target)!r} {relation} {label} ({resolved}): refusing "
                              "to replace it; give a folder of its own")


def _refuse_inputs(target: Path, resolved: Path, inputs, what: str) -> None:
    for item in inputs:
        if item is None:
            continue
        source = _resolve(item)
        if _contains(resolved, source):
            relation = "is" if source == resolved else "contains"
            raise OutputError(f"{what} {str(target)!r} {relation} the input {str(item)!r}: "
                              "an input is never replaced; write somewhere else")
        if _contains(source, resolved):
            raise OutputError(f"{what} {str(target)!r} lies inside the input {str(item)!r}: "
                              "write it outside the input")


def check_output_dir(target: str | os.PathLike, kind: OutputKind, *, inputs=(),
                     force: bool = False, what: str = "--out") -> Path:
    """Check that the folder ``target`` may be replaced by a new output of ``kind``.

    Parameters
    ----------
    target : path
    kind : OutputKind
    inputs : iterable of path
        The command's inputs (files or folders): never replaced, even with ``force``.
    force : bool
        Replace a folder that is not a previous output of ``kind``.
    what : str
        How messages name the target (the option: ``--out``).

    Returns
    -------
    Path
        ``target`` as given.

    Raises
    ------
    OutputError
        One line naming the target and why.
    """
    target = _check_path_text(target, what)
    resolved = _resolve(target)
    _refuse_special(target, resolved, what)
    _refuse_inputs(target, resolved, inputs, what)
    if target.is_symlink() or (target.exists() and not target.is_dir()):
        kind_of = "a symbolic link" if target.is_symlink() else "a file"
        raise OutputError(f"{what} {str(target)!r} is {kind_of}, not a folder: remove it or "
                          "write somewhere else")
    if not target.exists() or force or not any(target.iterdir()):
        return target
    if not (target / kind.marker).is_file():
        raise OutputError(f"{what} {str(target)!r} exists and is not a {kind.name} (no "
                          f"{kind.marker}): refusing to replace it; use an empty or new "
                          "folder, or --force")
    foreign = kind.foreign_file(target)
    if foreign is not None:
        raise OutputError(f"{what} {str(target)!r} holds {foreign!r}, which a {kind.name} "
                          "never holds: refusing to replace it; move that away, or --force")
    return target


def check_output_file(target: str | os.PathLike, *, inputs=(), force: bool = False,
                      what: str = "--out", is_previous=None) -> Path:
    """Check that the file ``target`` may be written.

    Parameters
    ----------
    target : path
    inputs : iterable of path
        Never overwritten, and ``target`` may not be a folder holding one.
    force : bool
        Overwrite an existing file that ``is_previous`` does not recognise.
    is_previous : callable(Path) -> bool, optional
        Whether an existing file is a previous output of the same kind (default: any file).

    Raises
    ------
    OutputError
    """
    target = _check_path_text(target, what)
    resolved = _resolve(target)
    _refuse_special(target, resolved, what)
    for item in inputs:
        if item is not None and _contains(resolved, _resolve(item)):
            raise OutputError(f"{what} {str(target)!r} is the input {str(item)!r}: an input is "
                              "never overwritten; write somewhere else")
    if target.is_dir():
        raise OutputError(f"{what} {str(target)!r} is a folder: give a file name")
    if target.exists() and not force and is_previous is not None and not is_previous(target):
        raise OutputError(f"{what} {str(target)!r} exists and is not an earlier output of this "
                          "command: refusing to overwrite it; use another name, or --force")
    return target


# ----------------------------------------------------------------------------- temporaries

_TMP_NAME = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)-[^.]+\.tmp$")
_LEGACY_TMP = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]{8}\.tmp$")  # mkstemp/mkdtemp, no PID


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def _temp_prefix(name: str) -> str:
    return f".{name}.{os.getpid()}-"


def clean_stale_temporaries(target: str | os.PathLike) -> list[Path]:
    """Remove the temporaries a killed writer of ``target`` left beside it.

    A temporary ``.NAME.PID-XXXX.tmp`` is stale when process PID is gone; one without a PID
    (written before PIDs were recorded) always is. A ``.NAME.old`` left by a swap cut short
    between its two renames is put back when ``target`` is missing (it is the previous complete
    output), else removed.

    Returns
    -------
    list of Path
        What was removed.
    """
    target = Path(target)
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        return []
    removed = []
    for entry in parent.iterdir():
        match = _TMP_NAME.match(entry.name) or _LEGACY_TMP.match(entry.name)
        if match is None or match["name"] != target.name:
            continue
        pid = match.groupdict().get("pid")
        if pid is not None and _alive(int(pid)):
            continue
        _remove(entry)
        removed.append(entry)
    old = parent / f".{target.name}.old"
    if old.exists() or old.is_symlink():
        if not target.exists() and not target.is_symlink() and old.is_dir():
            os.replace(old, target)
        else:
            _remove(old)
            removed.append(old)
    return removed


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def _raise_terminated(signum, frame):
    raise Terminated(f"terminated by signal {signum}")


@contextlib.contextmanager
def terminate_as_interrupt():
    """While inside, SIGTERM raises :class:`Terminated` (in the main thread; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGTERM)
    if previous is _raise_terminated:
        yield
        return
    signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


# ----------------------------------------------------------------------------- writing

def write_bytes_atomic(path: str | os.PathLike, data: bytes, *, mode: int | None = None) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, flushed to disk
    and renamed over ``path``. The folder must exist.

    Parameters
    ----------
    mode : int, optional
        Permission bits of the file (the temporary file is created ``0o600``).
    """
    path = Path(path)
    try:
        clean_stale_temporaries(path)
        fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(path.name), suffix=".tmp",
                                   dir=path.parent)
    except OSError as exc:  # name the file the user asked for, not our temporary
        raise OSError(exc.errno, f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OSError(exc.errno, f"cannot write {path}: {exc.strerror or exc}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class FolderWriter:
    """Write the files of a folder being built (:func:`building_dir`'s temporary) in a
    background thread, and have all of them on disk when the block ends.

    :func:`write_bytes_atomic` makes every file safe on its own: a temporary file, ``fsync``, a
    rename. Inside a folder that is swapped in whole, the folder is what must be safe: no reader
    sees it before the swap, and a killed writer's folder is removed (or left as a stale
    temporary), so a file needs neither a temporary of its own nor a sync before the next one is
    made. What the swap needs is that every file is complete and on disk before it: this writer
    writes each file in place, syncs it (``fsync``), and :meth:`finish` (on leaving the ``with``
    block, before :func:`building_dir`'s swap) waits for the last one and syncs the folders.
    The thread writes and syncs one frame's PLY while the caller computes the next, so a
    capture waits for the disk only where it is slower than the frames (at most ``max_pending``
    files queued: the memory stays bounded) and once at the end.

    Parameters
    ----------
    folder : path
        The temporary folder (it exists); every path written must lie inside it.
    max_pending : int, >= 1
        Files handed over and not yet written before :meth:`write` waits.

    Notes
    -----
    A write error (disk full) is raised as ``OSError("cannot write PATH: ...")`` by the next
    :meth:`write` or by :meth:`finish`; leaving the block on an exception (Ctrl-C) drops what is
    still queued and waits for the file in progress, so :func:`building_dir` can remove the
    folder.

    Examples
    --------
    >>> with building_dir(out) as tmp, FolderWriter(tmp) as writer:   # doctest: +SKIP
    ...     writer.write(tmp / "capture.json", text.encode())
    """

    def __init__(self, folder: str | os.PathLike, *, max_pending: int = 2) -> None:
        if max_pending < 1:
            raise ValueError(f"max_pending must be >= 1, got {max_pending!r}")
        self.folder = Path(folder)
        self._queue: queue.Queue = queue.Queue(maxsize=max_pending)
        self._error: OSError | None = None
        self._abort = threading.Event()
        self._folders: set[Path] = {self.folder}
        self._thread = threading.Thread(target=self._run, name="FolderWriter", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            if self._error is not None or self._abort.is_set():
                continue
            path, data, mode = job
            try:
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
                try:
                    with memoryview(data).cast("B") as view:
                        written = 0
                        while written < len(view):
                            written += os.write(fd, view[written:])
                    if mode is not None:
                        os.fchmod(fd, mode)
                    os.fsync(fd)
                finally:
                    os.close(fd)
            except OSError as exc:
                self._error = OSError(exc.errno, f"cannot write {path}: {exc.strerror or exc}")

    def _raise_error(self) -> None:
        if self._error is not None:
            raise self._error

    def write(self, path: str | os.PathLike, data, *, mode: int | None = None) -> None:
        """Hand ``data`` (bytes, or a C-contiguous array: not to be changed afterwards) over to
        be written to the new file ``path`` (inside the folder; its own folder exists).

        Parameters
        ----------
        mode : int, optional
            Permission bits of the file (default: as ``open`` makes one, 0o666 less the umask).

        Raises
        ------
        ValueError
            ``path`` lies outside the folder.
        OSError
            An earlier file could not be written.
        """
        path = Path(path)
        if not _contains(self.folder, path.parent):
            raise ValueError(f"FolderWriter: {path} lies outside {self.folder}")
        self._raise_error()
        if not self._thread.is_alive():
            raise RuntimeError("FolderWriter: write after finish")
        self._folders.add(path.parent)
        self._queue.put((path, data, mode))

    def finish(self) -> None:
        """Wait until every file handed over is written and on disk, then sync the folders
        that hold them (so their names are too).

        Raises
        ------
        OSError
            The first file that could not be written.
        """
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        self._raise_error()
        for folder in sorted(self._folders, key=lambda p: len(p.parts), reverse=True):
            _fsync_dir(folder)

    def abort(self) -> None:
        """Drop what is still queued and wait for the file in progress (nothing is synced)."""
        self._abort.set()
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()

    def __enter__(self) -> "FolderWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.finish()
        else:
            self.abort()


def _fsync_dir(folder: Path) -> None:
    """``fsync`` a folder (its entries' names on disk); a no-op where folders cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def replace_dir(new: Path, target: Path) -> None:
    """Put the finished folder ``new`` at ``target``, replacing what was there.

    The old folder is moved aside first and removed only once the new one is in place; a kill
    between the two renames is undone by :func:`clean_stale_temporaries`.
    """
    new, target = Path(new), Path(target)
    if target.exists():
        old = target.with_name(f".{target.name}.old")
        _remove(old)
        os.replace(target, old)
        os.replace(new, target)
        _remove(old)
    else:
        os.replace(new, target)


@contextlib.contextmanager
def building_dir(target: str | os.PathLike, kind: OutputKind | None = None, *, inputs=(),
                 force: bool = False, what: str = "--out"):
    """Build a folder in a temporary sibling of ``target``; swap it in when the block ends.

    Checks ``target`` first (:func:`check_output_dir`, unless ``kind`` is None: the caller has
    checked), removes stale temporaries of earlier killed writers, and while the block runs turns
    SIGTERM into :class:`Terminated`. On any exception the temporary is removed and ``target``
    is left as it was.

    Yields
    ------
    Path
        The temporary folder to fill.
    """
    if kind is not None:
        target = check_output_dir(target, kind, inputs=inputs, force=force, what=what)
    target = Path(target)
    if str(target.parent):
        target.parent.mkdir(parents=True, exist_ok=True)
    with terminate_as_interrupt():
        clean_stale_temporaries(target)
        tmp = Path(tempfile.mkdtemp(prefix=_temp_prefix(target.name), suffix=".tmp",
                                    dir=target.parent))
        try:
            yield tmp
            replace_dir(tmp, target)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise


# ----------------------------------------------------------------------------- reading

_JSON_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.DOTALL)


def json_loads_bounded(text: str, *, max_depth: int = MAX_JSON_DEPTH):
    """``json.loads`` that refuses nesting deeper than ``max_depth`` before parsing.

    Raises
    ------
    ValueError
        ``"nested N levels deep (at most M)"``; ``json.JSONDecodeError`` for bad JSON.
    """
    import numpy as np

    bare = _JSON_STRING.sub("", text) if '"' in text else text
    codes = np.frombuffer(bare.encode("utf-8", "surrogatepass"), dtype=np.uint8)
    step = (np.isin(codes, (ord("["), ord("{"))).astype(np.int32)
            - np.isin(codes, (ord("]"), ord("}"))).astype(np.int32))
    depth = int(np.cumsum(step).max()) if len(step) else 0
    if depth > max_depth:
        raise ValueError(f"nested {depth} levels deep (at most {max_depth})")
    try:
        return json.loads(text)
    except RecursionError:
        raise ValueError(f"nested too deeply (at most {max_depth} levels)") from None
