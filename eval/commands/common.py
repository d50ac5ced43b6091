"""What the sub-commands share: consoles, progress bars, sensor and mapping options."""

from __future__ import annotations

from contextlib import contextmanager

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

__all__ = ["console", "err_console", "progress_bar", "load_scene", "fmt"]

console = Console(stderr=False, highlight=False)
err_console = Console(stderr=True, highlight=False)


@contextmanager
def progress_bar(description: str, total: int, *, enabled: bool = True):
    """A progress bar; yields ``update(done, total)``."""
    if not enabled:
        yield lambda done, total: None
        return
    columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn()]
    with Progress(*columns, console=err_console, transient=True) as progress:
        task = progress.add_task(description, total=total)
        yield lambda done, total_: progress.update(task, completed=done, total=total_)


# ----------------------------------------------------------------------------- sub-commands

def load_scene(args):
    from scenes.builtin import get_scene
    from scenes.io import load_scene_file

    if getattr(args, "scene_file", None):
        return load_scene_file(args.scene_file)
    return get_scene(args.scene)


def fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3f}" if abs(value) < 10 else f"{value:.2f}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(fmt(v) for v in value) + "]"
    return str(value)
