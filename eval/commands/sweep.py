"""``floorbench sweep``: run every cell of a sweep file (capture, map, score), resumably."""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path

from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                           TimeElapsedColumn, TimeRemainingColumn)
from rich.table import Table

from eval.commands.common import console, err_console, fmt

__all__ = ["add_parser", "run", "sweep_progress", "directory_lock"]


@contextlib.contextmanager
def directory_lock(folder: Path):
    """Hold an exclusive lock on ``folder/.lock`` so two sweeps never append to one results file.

    Raises
    ------
    SweepError
        When another process holds it.
    """
    from eval.sweep import SweepError

    folder.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    with open(folder / ".lock", "w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SweepError(f"{folder}: another sweep is writing here (lock held)") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


@contextlib.contextmanager
def sweep_progress(title: str, *, enabled: bool = True):
    """A progress bar of cells: done (of all, resumed ones included), failed, time left.

    Yields ``(on_start, on_record)`` callbacks for :func:`eval.sweep.execute`.
    """
    state = {"task": None, "failed": 0}
    if not enabled:
        yield (lambda n, skipped, backend: None), (lambda record: None)
        return
    columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("[red]{task.fields[failed]} failed"), TimeElapsedColumn(),
               TextColumn("left"), TimeRemainingColumn()]
    with Progress(*columns, console=err_console, transient=True) as progress:
        def on_start(n, skipped, backend):
            if skipped:
                progress.console.print(f"{skipped} cells already finished: skipped")
            if n:
                progress.console.print(f"running {n} cells on {backend}")
            state["task"] = progress.add_task(title, total=n + skipped, completed=skipped,
                                              failed=0)

        def on_record(record):
            if record.get("status") != "ok":
                state["failed"] += 1
                error = record.get("error") or {}
                progress.console.print(f"[red]cell {record['hash']} failed[/red]: "
                                       f"{error.get('type')}: {error.get('message')}")
            progress.update(state["task"], advance=1, failed=state["failed"])

        yield on_start, on_record


def _summary(sweep, report, out: Path, elapsed: float) -> Table:
    table = Table(title=f"sweep {sweep.name}: {len(sweep.cells)} cells")
    table.add_column("what")
    table.add_column("value", justify="right")
    ok = sum(1 for r in report.records.values() if r.get("status") == "ok")
    table.add_row("finished before (skipped)", str(report.skipped))
    table.add_row("ran now", str(report.ran))
    table.add_row("ok / failed", f"{ok} / {len(report.records) - ok}")
    if report.lost:
        table.add_row("lost (worker died; re-run to retry)", str(len(report.lost)))
    missing = len(sweep.cells) - len(report.records) - len(report.lost)
    if missing > 0:
        table.add_row("not run (interrupted)", str(missing))
    for metric in sweep.metrics:
        values = [r["metrics"].get(metric) for r in report.records.values()
                  if r.get("status") == "ok" and r["metrics"].get(metric) is not None]
        if values:
            table.add_row(f"{metric}: min / mean / max",
                          f"{fmt(min(values))} / {fmt(sum(values) / len(values))} / "
                          f"{fmt(max(values))}")
    table.add_row("wall time", f"{elapsed:.1f} s")
    table.add_row("results", f"{out / 'results.jsonl'}, results.csv, plots/")
    return table


def write_outputs(sweep, records: list[dict], out: Path, *, plots: bool = True) -> list[Path]:
    """results.csv and the plots of the sweep's records (in the sweep's cell order)."""
    from eval.sweep import write_results_csv

    write_results_csv(out / "results.csv", records, varying=sweep.varying())
    if not plots:
        return []
    from eval.sweep_plots import write_sweep_plots

    return write_sweep_plots(sweep, records, out / "plots")


def run(args) -> int:
    from eval.atomic import write_json_atomic
    from eval.sweep import ResultsLog, execute, flatten_params, load_sweep

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    sweep = load_sweep(args.sweep, default_seed=args.seed, max_cells=args.max_cells)
    if args.list:
        varying = sweep.varying()
        for cell, key in zip(sweep.cells, sweep.hashes):
            values = {k: v for k, v in flatten_params(cell).items() if k in varying}
            console.print(f"{key}  " + ", ".join(f"{k}={fmt(v)}" for k, v in values.items()))
        console.print(f"{len(sweep.cells)} cells")
        return 0
    from eval.outputs import (SWEEP_FOLDER, check_output_dir, clean_stale_cell_dirs,
                              terminate_as_interrupt)

    out = check_output_dir(args.out if args.out is not None else
                           Path("floorbench-out") / "sweeps" / sweep.name, SWEEP_FOLDER,
                           inputs=[args.sweep], force=args.force)
    clean_stale_cell_dirs()
    started = time.perf_counter()
    with terminate_as_interrupt(), directory_lock(out):
        write_json_atomic(out / "sweep.json", {
            "name": sweep.name, "description": sweep.description, "source": sweep.source,
            "n_cells": len(sweep.cells), "varying": sweep.varying(), "hashes": sweep.hashes,
            "file": sweep.raw})
        log = ResultsLog(out / "results.jsonl")
        interrupted = False
        with sweep_progress(f"sweep {sweep.name}", enabled=not args.quiet) as (on_start, on_rec):
            try:
                report = execute(sweep.cells, log, workers=args.workers,
                                 scheduler=args.scheduler,
                                 keep_dir=out if args.keep else None,
                                 retry_failed=args.retry_failed, on_start=on_start,
                                 on_record=on_rec)
            except KeyboardInterrupt:
                interrupted = True
        if interrupted:
            from eval.sweep import ExecutionReport

            report = ExecutionReport(records={k: r for k, r in log.load().items()
                                              if k in set(sweep.hashes)}, interrupted=True)
        records = [report.records[k] for k in sweep.hashes if k in report.records]
        write_outputs(sweep, records, out, plots=not args.no_plots)
    console.print(_summary(sweep, report, out, time.perf_counter() - started))
    if interrupted:
        err_console.print("interrupted: finished cells are in results.jsonl; run the same "
                          "command again to do the rest")
        return 130
    console.print(f"{report.skipped} cells skipped (finished before), {report.ran} run now, "
                  f"{len(report.lost)} lost", soft_wrap=True)
    failed = sum(1 for r in records if r.get("status") != "ok")
    return 1 if failed or report.lost else 0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sweep", help="run a parameter sweep (capture, map, score per cell), resumably",
        description="Run every cell of a sweep file: capture the scene, map it, score the map. "
                    "Each finished cell is one line of DIR/results.jsonl, written as it "
                    "finishes; running the same command again skips finished cells. Writes "
                    "DIR/results.csv and DIR/plots/*.png at the end. Exit 0 when every cell "
                    "succeeded, 1 when some failed (they are recorded), 130 on Ctrl-C.",
        epilog="Examples: examples/sweeps/*.toml. The cells' seed is the file's; --seed is the "
               "seed of cells whose file names none.")
    p.add_argument("sweep", help="the sweep file (TOML)")
    p.add_argument("--out", required=False, default=None,
                   help="results folder (default ./floorbench-out/sweeps/NAME)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help=f"local worker processes (default the core count, {os.cpu_count()})")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask cluster instead, e.g. tcp://10.0.0.5:8786 "
                        "(needs floorbench[dask] on the client and every worker)")
    p.add_argument("--keep", action="store_true",
                   help="keep every cell's capture and map in DIR/cells/HASH/ (default: "
                        "temporary, deleted)")
    p.add_argument("--retry-failed", action="store_true",
                   help="run the cells recorded as failed again (default: failed cells count "
                        "as finished)")
    p.add_argument("--list", action="store_true", help="list the cells and exit")
    p.add_argument("--max-cells", type=int, default=None, metavar="N",
                   help="refuse a sweep of more than N cells, counted before any is built "
                        "(default 10000)")
    p.add_argument("--force", action="store_true",
                   help="write into --out even if it is not an earlier sweep folder (nothing "
                        "in it is deleted; the sweep file is never overwritten)")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
