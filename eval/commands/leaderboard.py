"""``floorbench leaderboard``: entrants x scenes x noise x seeds, side by side, in md + html."""

from __future__ import annotations

import os
import platform
from pathlib import Path

from eval.commands.common import console, err_console
from eval.commands.sweep import directory_lock, sweep_progress
from eval.outputs import add_force_option


def _names(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


def _seeds(text: str) -> list[int]:
    from eval.sweep import _expand_seeds

    return _expand_seeds([text] if ".." in text else [int(v) for v in _names(text)])


def run(args) -> int:
    from eval.entrants import get_entrant, list_entrants
    from eval.leaderboard import leaderboard_cells, write_leaderboard
    from eval.sweep import ResultsLog, execute
    from scenes.builtin import list_scenes

    for module in args.imports or []:
        _import_entrants(module)
    entrants = _names(args.entrants) if args.entrants else list_entrants()
    runnable = []
    for name in entrants:
        reason = get_entrant(name).unavailable()
        if reason is None:
            runnable.append(name)
        else:
            err_console.print(f"skipping entrant {name}: {reason}")
    if not runnable:
        raise ValueError("no entrant can run here (see the lines above)")
    scenes = list_scenes() if args.scenes in (None, "*") else _names(args.scenes)
    sensor = {"resolution": args.resolution} if args.resolution else {}
    cells = leaderboard_cells(runnable, scenes, _names(args.noise), _seeds(args.seeds),
                              sensor=sensor)
    from eval.leaderboard import LEADERBOARD_FOLDER
    from eval.outputs import check_output_dir

    out = Path(check_output_dir(args.out, LEADERBOARD_FOLDER, force=args.force))
    with directory_lock(out):
        log = ResultsLog(out / "results.jsonl")
        with sweep_progress("leaderboard", enabled=not args.quiet) as (on_start, on_record):
            report = execute(cells, log, workers=args.workers, scheduler=args.scheduler,
                             keep_dir=out, retry_failed=args.retry_failed, on_start=on_start,
                             on_record=on_record, task=_task())
        records = [report.records[k] for k in _hashes(cells) if k in report.records]
        note = args.note or (f"floorbench leaderboard, {len(records)} cells, "
                             f"{platform.processor() or platform.machine()}, "
                             f"{os.cpu_count()} cores; sensor {args.resolution or '640x480'}")
        paths = write_leaderboard(out, records, note=note, figures=not args.no_figures)
    print(paths["md"].read_text(), flush=True)        # as is: rich would wrap the table
    console.print(f"{report.ran} cells run, {report.skipped} skipped, {report.failed} failed "
                  f"-> {paths['md']}, {paths['html']}")
    return 1 if report.lost else 0


def _import_entrants(module: str) -> None:
    """Import a module that registers entrants (eval.entrants.register), from the cwd too."""
    import importlib
    import sys

    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())       # spawned workers inherit sys.path
    try:
        importlib.import_module(module)
    except ImportError as exc:
        raise ValueError(f"--import {module}: cannot import it ({exc})") from None


def _task():
    from eval.leaderboard import run_entrant_cell

    return run_entrant_cell


def _hashes(cells):
    from eval.sweep import cell_hash

    return [cell_hash(cell) for cell in cells]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "leaderboard", help="run mappers side by side on the built-in scenes and rank them",
        description="Run every entrant (eval/entrants.py: floorbench, floorbench-fast, open3d, "
                    "octomap, and any you register) on every scene x noise x seed, score each "
                    "map file against the exact ground truth (boundary error, IoU, false "
                    "floor, time per frame) and write leaderboard.md, leaderboard.html (with "
                    "the maps side by side) and results.jsonl into --out. Resumable: finished "
                    "cells are skipped. Entrants whose extra is not installed are skipped "
                    "with a line naming it.")
    p.add_argument("--out", required=True,
                   help="leaderboard folder (results kept there; an earlier leaderboard is "
                        "resumed, any other non-empty folder refused unless --force)")
    p.add_argument("--entrants", help="comma-separated entrant names (default all)")
    p.add_argument("--import", dest="imports", action="append", metavar="MODULE",
                   help="import MODULE first (a module of the current folder or installed) "
                        "whose eval.entrants.register(...) calls add your entrants; "
                        "repeatable")
    p.add_argument("--scenes", help="comma-separated built-in scenes (default all: '*')")
    p.add_argument("--noise", default="none,kinect",
                   help="comma-separated noise models or presets (default none,kinect)")
    p.add_argument("--seeds", default="0..2", help="seeds: '0..2' or '0,1,2' (default 0..2)")
    p.add_argument("--resolution", metavar="WxH", default=None,
                   help="sensor resolution (default the Kinect's 640x480)")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default the core count)")
    p.add_argument("--scheduler", help="a Dask scheduler address instead of local workers")
    p.add_argument("--retry-failed", action="store_true", help="run failed cells again")
    p.add_argument("--no-figures", action="store_true", help="skip the side-by-side figures")
    p.add_argument("--note", help="a line under the title (default: the machine)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_force_option(p)
    p.set_defaults(func=run)
