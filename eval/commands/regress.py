"""``floorbench regress``: re-run a suite of parameter sets and compare with its baseline."""

from __future__ import annotations

import time
from pathlib import Path

from rich.table import Table

from eval.commands.common import console, err_console, fmt
from eval.commands.sweep import sweep_progress

__all__ = ["add_parser", "run"]

_STYLE = {"ok": "", "better": "green", "worse": "bold red", "changed": "bold red",
          "failed": "bold red"}


def _table(title: str, verdicts) -> Table:
    table = Table(title=title)
    for column, justify in (("case", "left"), ("metric", "left"), ("baseline", "right"),
                            ("now", "right"), ("change", "right"), ("allowed", "right"),
                            ("verdict", "left")):
        table.add_column(column, justify=justify, no_wrap=column == "metric")
    for v in verdicts:
        allowed = "-"
        if v.tolerance is not None:
            sign = "+" if v.tolerance.direction == "lower" else "-"
            amount = v.tolerance.tolerance if v.baseline is None else \
                v.tolerance.allowed(v.baseline)
            allowed = f"{sign}{amount:.3g}"
        change = "-" if v.change is None else f"{v.change:+.4g}"
        verdict = v.status + (f" ({v.note})" if v.note else "")
        style = _STYLE[v.status]
        table.add_row(v.case, v.metric, fmt(v.baseline), fmt(v.now), change, allowed,
                      f"[{style}]{verdict}[/{style}]" if style else verdict)
    return table


def _stage_table(verdicts) -> Table:
    """The pipeline stages whose fingerprints moved (mapping/fingerprints.py), case by case."""
    table = Table(title="stages changed (per-stage fingerprints against the baseline's)")
    table.add_column("case")
    table.add_column("stage", no_wrap=True)
    table.add_column("what moved (first differences)")
    for v in verdicts:
        style = _STYLE[v.status]
        table.add_row(v.case, f"[{style}]{v.metric[len('stage '):]}[/{style}]", v.note)
    return table


def _case_table(title: str, baseline: dict, verdicts) -> Table:
    """One row per case: the headline metrics now (baseline) and how many checks passed."""
    headline = [m for m in ("boundary_error_cm", "iou") if m in baseline["tolerances"]]
    table = Table(title=title)
    table.add_column("case")
    for metric in headline:
        table.add_column(f"{metric} now (baseline)", justify="right")
    table.add_column("checks ok", justify="right")
    table.add_column("verdict")
    for case in baseline["cases"]:
        mine = [v for v in verdicts if v.case == case["name"]]
        by_metric = {v.metric: v for v in mine}
        if any(v.status == "failed" for v in mine):
            verdict = "[bold red]failed[/bold red]"
        elif any(v.status in ("worse", "changed") for v in mine):
            worse = [v.metric for v in mine if v.status in ("worse", "changed")
                     and not v.metric.startswith("stage ")]
            stages = [v.metric[len("stage "):] for v in mine
                      if v.status in ("worse", "changed") and v.metric.startswith("stage ")]
            parts = ([f"worse: {', '.join(worse)}"] if worse else []) + \
                ([f"stages changed: {', '.join(stages)}"] if stages else [])
            verdict = f"[bold red]{'; '.join(parts)}[/bold red]"
        elif any(v.status == "better" for v in mine):
            verdict = "[green]better[/green]"
        else:
            verdict = "ok"
        cells = [f"{fmt(by_metric[m].now)} ({fmt(by_metric[m].baseline)})" if m in by_metric
                 else "-" for m in headline]
        n_ok = sum(v.status in ("ok", "better") for v in mine)
        table.add_row(case["name"], *cells, f"{n_ok}/{len(mine)}", verdict)
    return table


def _run_cells(cells, args, title: str) -> list[dict]:
    from eval.sweep import ResultsLog, execute, write_results_csv

    from eval.outputs import REGRESS_FOLDER, check_output_dir

    log = None
    if args.out is not None:  # a fresh log each run: never reuse old results
        out = check_output_dir(args.out, REGRESS_FOLDER, force=args.force,
                               inputs=[args.baseline] if args.baseline else [])
        out.mkdir(parents=True, exist_ok=True)
        (out / "results.jsonl").unlink(missing_ok=True)
        log = ResultsLog(out / "results.jsonl")
    with sweep_progress(title, enabled=not args.quiet) as (on_start, on_record):
        report = execute(cells, log, workers=args.workers, scheduler=args.scheduler,
                         on_start=on_start, on_record=on_record)
    from eval.sweep import cell_hash

    records = [report.records.get(cell_hash(cell)) for cell in cells]
    if args.out is not None:
        write_results_csv(Path(args.out) / "results.csv", [r for r in records if r])
    return records


def _update(args, definition: Path, baseline_path: Path) -> int:
    from eval.atomic import write_json_atomic
    from eval.regress import compare, load_baseline, make_baseline, suite_sweep
    from eval.sweep import SweepError

    if not definition.exists():
        raise FileNotFoundError(f"{definition}: the suite's definition is needed for --update")
    sweep, tolerances = suite_sweep(definition)
    started = time.perf_counter()
    records = _run_cells(list(sweep.cells), args, f"regress {sweep.name} --update")
    new = make_baseline(sweep, records, suite=baseline_path.stem,
                        definition=definition.name, tolerances=tolerances)
    if baseline_path.exists():
        try:
            old = load_baseline(baseline_path)
        except SweepError:  # an unreadable old baseline is simply replaced
            old = None
        if old is not None:
            by_name = {c["name"]: c for c in new["cases"]}
            old_cases = [c for c in old["cases"] if c["name"] in by_name]
            aligned = [{"status": "ok", "metrics": by_name[c["name"]]["metrics"]}
                       for c in old_cases]
            changed = [v for v in compare({**old, "cases": old_cases}, aligned)
                       if v.change not in (None, 0.0)]
            if changed:
                console.print(_table("changes against the previous baseline", changed))
    write_json_atomic(baseline_path, new)
    console.print(f"wrote {baseline_path}: {len(new['cases'])} cases, "
                  f"{len(new['tolerances'])} metrics with tolerances "
                  f"({time.perf_counter() - started:.1f} s)")
    return 0


def run(args) -> int:
    from eval.regress import baseline_cells, compare, load_baseline, suite_paths

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.baseline:
        baseline_path = Path(args.baseline)
        definition = baseline_path.with_suffix(".toml")
    else:
        definition, baseline_path = suite_paths(args.suite)
    if args.update:
        return _update(args, definition, baseline_path)

    started = time.perf_counter()
    baseline = load_baseline(baseline_path)
    cells = baseline_cells(baseline, str(baseline_path))
    records = _run_cells(cells, args, f"regress {baseline.get('suite', baseline_path.stem)}")
    verdicts = compare(baseline, records)
    elapsed = time.perf_counter() - started
    console.print(_case_table(f"regress {baseline_path.stem}: {len(cells)} cases against "
                              f"{baseline_path.name}", baseline, verdicts))
    shown = [v for v in verdicts if (args.all or v.status != "ok")
             and not v.metric.startswith("stage ")]
    if shown:
        console.print(_table("metrics" if args.all else "metrics not ok", shown))
    stages = [v for v in verdicts if v.metric.startswith("stage ")]
    if stages:
        console.print(_stage_table(stages))
    drifted = [case["name"] for case, cell in zip(baseline["cases"], cells)
               if case.get("canonical") not in (None, cell)]
    if drifted:
        console.print(f"note: the defaults of {len(drifted)} cases changed since the baseline "
                      "was written (a parameter was added or its default moved)")
    bad = [v for v in verdicts if v.status in ("worse", "changed", "failed")]
    better = [v for v in verdicts if v.status == "better"]
    if bad:
        names = sorted({v.metric for v in bad if v.metric != "-"
                        and not v.metric.startswith("stage ")})
        from mapping.fingerprints import STAGE_ORDER

        order = {name: k for k, name in enumerate(STAGE_ORDER)}
        stages = sorted({v.metric[len("stage "):] for v in bad if v.metric.startswith("stage ")},
                        key=lambda name: (order.get(name, len(order)), name))
        failed = sorted({v.case for v in bad if v.status == "failed"})
        what = ", ".join(names)
        if stages:
            what += ("; " if what else "") + f"stages changed: {', '.join(stages)}"
        what += f"; failed cases: {', '.join(failed)}" if failed else ""
        err_console.print(f"regress {baseline_path.stem}: {len(bad)} got worse: {what} "
                          f"({elapsed:.1f} s)", highlight=False, soft_wrap=True)
        return 1
    console.print(f"regress {baseline_path.stem}: no regressions in {len(cells)} cases "
                  f"({elapsed:.1f} s)" + (f"; {len(better)} metrics improved beyond their "
                                          "tolerance: adopt with --update" if better else ""))
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "regress", help="re-run a suite of parameter sets and compare with its baseline",
        description="Re-run the parameter sets of a committed baseline "
                    "(eval/baselines/SUITE.json) and compare every metric with its tolerance. "
                    "Exit 0 with the table when nothing got worse, 1 with the table of what got "
                    "worse. --update re-runs the suite's definition (SUITE.toml) and rewrites "
                    "the baseline.",
        epilog="Besides the metrics, every pipeline stage's fingerprint (mapping/fingerprints.py: "
               "planes, floor faces, rotations, common points, raster cells, contour pieces) is "
               "compared with the baseline's; a stage that moved fails the check by name. "
               "Suites: smoke (every stage, fast and faithful, run by CI); full (every built-in "
               "scene x 3 noise settings x 3 seeds, for a cluster: --scheduler "
               "tcp://HOST:8786).")
    p.add_argument("--suite", default="smoke", help="suite name (default smoke)")
    p.add_argument("--baseline", metavar="JSON",
                   help="a baseline file instead of eval/baselines/SUITE.json (its definition "
                        "for --update is the .toml beside it)")
    p.add_argument("--update", action="store_true",
                   help="re-run the suite's definition and rewrite the baseline")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default the core count)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask cluster, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--out", metavar="DIR",
                   help="also write this run's results.jsonl and results.csv into DIR (a new "
                        "or empty folder, or an earlier regress --out)")
    p.add_argument("--force", action="store_true",
                   help="write into --out even if it is not an earlier regress --out folder")
    p.add_argument("--all", action="store_true",
                   help="show every metric of every case (default: those not ok)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
