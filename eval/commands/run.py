"""``floorbench run``: a thesis experiment end to end, with its report (the main job).

``run exp1`` / ``run exp2`` (the default) capture, map and score one of the thesis's
experiments, draw the thesis's figures and write ``report.md`` / ``report.html``; ``run table8``
maps experiment 2 at every (faces, pixel size) of Table 8; ``run table9`` times every stage of
both experiments beside the thesis's Tables 9 and 10. ``--seeds N`` repeats with seeds
``--seed`` .. ``--seed + N - 1`` and reports mean and spread.

Output folder (``--out``, default ``./floorbench-out/NAME``)::

    one seed:   capture/ map/ metrics.json report.md report.html figures/
    N seeds:    seeds/seed_S/{capture,map,metrics.json} metrics.json (mean, spread, per seed)
                report.md report.html figures/ (figures of the first seed)
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from rich.table import Table

from eval.commands.common import console, err_console, progress_bar
from eval.commands.map_options import add_map_options, map_params_from_args
from eval.commands.sensor_options import (
    add_renderer_option,
    add_sensor_options,
    capture_options_from_args,
    noise_from_args,
    spec_from_args,
)

EXPERIMENT_CHOICES = ["exp1", "exp2", "table8", "table9", "real-tum"]


def _run_real_tum(out: Path, args) -> None:
    """``run real-tum``: TUM fr3/cabinet mapped with the motion capture and with planes."""
    from eval.atomic import write_text_atomic
    from eval.real_tum import DEFAULT_DATA_DIR, report_section, run_real_tum

    data = Path(args.data) if args.data else DEFAULT_DATA_DIR
    if not (data / "depth").is_dir():
        raise ValueError(f"{data}: no depth/ folder of the TUM fr3/cabinet sample; give it with "
                         "--data DIR (../shared/realdata/tum_fr3_cabinet)")
    pose = args.pose if getattr(args, "pose", None) in ("planes", "icp") else "planes"
    console.print(f"[bold]Real data: TUM fr3/cabinet, motion capture vs --pose {pose}[/bold]")
    with progress_bar("real-tum", 1) as update:
        summary = run_real_tum(out, pose_source=pose, seed=args.seed, data_dir=data,
                               progress=lambda done, total: update(done, total))
    if not args.no_report:
        text = "# floorbench real-tum\n\n" + report_section(summary) + "\n"
        write_text_atomic(out / "report.md", text)
    console.print(report_section(summary), markup=False)


def _seeds(args) -> list[int]:
    if args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
    return list(range(args.seed, args.seed + args.seeds))


def _seed_dir(out: Path, seed: int, n_seeds: int) -> Path:
    return out if n_seeds == 1 else out / "seeds" / f"seed_{seed}"


def _run_seeds(experiment, out: Path, args, *, quiet: bool = False) -> list:
    """Every seed of one experiment, each in its own folder."""
    from eval.experiments import run_experiment

    base = map_params_from_args(args, experiment.map_params)
    rotation = args.rotation or experiment.rotation_source
    spec = spec_from_args(args, experiment.sensor)
    noise = noise_from_args(args)
    seeds = _seeds(args)
    runs = []
    for seed in seeds:
        params = dataclasses.replace(base, seed=seed, rotation_source=rotation)
        label = f"{experiment.name} seed {seed}"
        with progress_bar(label, 1, enabled=not quiet) as update:
            run = run_experiment(experiment, _seed_dir(out, seed, len(seeds)), spec=spec,
                                 noise=noise, seed=seed, params=params,
                                 trajectory=args.trajectory,
                                 capture_options=capture_options_from_args(args), progress=update)
        for warning in run.result.warnings:
            err_console.print(f"warning ({label}): {warning}")
        runs.append(run)
    return runs


def _write_seed_summary(out: Path, name: str, runs: list) -> None:
    """``metrics.json`` of several seeds: the means at the top level (the keys of one seed's
    metrics.json), with ``summary`` (mean, std, min, max) and ``per_seed``."""
    from eval.atomic import write_json_atomic
    from eval.metrics import summarise_scores

    per_seed = [run.score.to_dict() for run in runs]
    summary = summarise_scores(per_seed)
    data = {"schema_version": 1, "kind": "floorbench-seeds", "experiment": name,
            "seeds": [run.seed for run in runs]}
    data.update({key: stats["mean"] for key, stats in summary.items()})
    data["summary"] = summary
    data["per_seed"] = per_seed
    write_json_atomic(out / "metrics.json", data)


def _print_table(title: str, headers: list[str], rows: list) -> None:
    table = Table(title=title)
    for header in headers:
        table.add_column(header, overflow="fold", no_wrap=header == headers[0])
    for row in rows:
        table.add_row(*[str(c) for c in row])
    console.print(table)


def _run_experiment_command(name: str, out: Path, args) -> None:
    from eval.experiments import get_experiment
    from eval.figures import experiment_figures
    from eval.report import experiment_sections, key_numbers, write_report

    experiment = get_experiment(name)
    if getattr(args, "scene_file", None):
        experiment = _scene_file_experiment(experiment, args.scene_file)
    console.print(f"[bold]{experiment.title}[/bold]")
    runs = _run_seeds(experiment, out, args)
    if len(runs) > 1:
        _write_seed_summary(out, name, runs)
    if not args.no_report:
        with progress_bar("figures and report", 1) as update:
            figures = experiment_figures(experiment, runs[0])
            write_report(out, f"floorbench {name}: {experiment.title}",
                         experiment_sections(experiment, runs, figures))
            update(1, 1)
    suffix = f" (mean ± spread over {len(runs)} seeds)" if len(runs) > 1 else ""
    _print_table(f"{name}: thesis vs floorbench{suffix}",
                 ["figure", "thesis", "source", "floorbench"], key_numbers(experiment, runs))
    _print_rules(experiment, runs)
    _print_pose_comparison(runs)


def _print_rules(experiment, runs: list) -> None:
    """Both rule sets' figures beside the thesis's (the report's rule-set table)."""
    from eval.report import rules_section

    section = rules_section(experiment, runs)
    if section is not None:
        table = section.blocks[1]
        _print_table(section.title + " (cm)", table.headers, table.rows)
        if len(section.blocks) > 2:
            console.print(section.blocks[2].text, markup=False)


def _scene_file_experiment(base, path: str):
    """``--scene-file``: ``base``'s settings (sensor, mapping, rotation source) on a scene file's
    scene, with no thesis figures to compare against."""
    from scenes.io import load_scene_file

    scene = load_scene_file(path)   # a bad file stops here, naming the file and the field
    return dataclasses.replace(
        base, name=scene.name, scene=scene.name, scene_file=str(path),
        title=f"{scene.name} ({path}) with {base.name}'s settings", thesis={},
        initialisation=(), thesis_planes=())


def _print_pose_comparison(runs: list) -> None:
    """With odometry noise: the noisy odometry, the true odometry and the plane pose."""
    from eval.report import pose_comparison_section

    section = pose_comparison_section(runs)
    if section is not None:
        table = section.blocks[-1]
        _print_table(section.title, table.headers, table.rows)


def _parse_list(text: str, kind, option: str) -> list:
    try:
        values = [kind(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{option} must be a comma-separated list, got {text!r}") from None
    if not values:
        raise ValueError(f"{option} must not be empty, got {text!r}")
    return values


def _run_table8(out: Path, args) -> None:
    from eval.atomic import write_json_atomic
    from eval.experiments import RULES_KEYS, get_experiment, run_table8, table8_trends
    from eval.report import mean_std, table8_sections, write_report
    from scenes.builtin import get_scene
    from sim.capture import write_capture

    faces = _parse_list(args.faces_grid, int, "--faces-grid")
    pixels = _parse_list(args.pixel_grid, float, "--pixel-grid")
    if args.phase_samples < 0:
        raise ValueError(f"--phase-samples must be >= 0, got {args.phase_samples}")
    experiment = get_experiment("exp2")
    console.print(f"[bold]Table 8 (thesis 3.2.6): {experiment.title}; faces {faces} x pixel "
                  f"{[f'{100 * p:g} cm' for p in pixels]}[/bold]")
    base = map_params_from_args(args, experiment.map_params)
    rotation = args.rotation or experiment.rotation_source
    spec, noise = spec_from_args(args, experiment.sensor), noise_from_args(args)
    scene = get_scene(experiment.scene)
    seeds = _seeds(args)
    grids = []
    for seed in seeds:
        seed_out = _seed_dir(out, seed, len(seeds))
        with progress_bar(f"table8 seed {seed}: capture", 1) as update:
            write_capture(scene, seed_out / "capture", spec=spec, trajectory=args.trajectory,
                          noise=noise, seed=seed, progress=update,
                          **capture_options_from_args(args))
        params = dataclasses.replace(base, seed=seed, rotation_source=rotation)
        with progress_bar(f"table8 seed {seed}: decimate and map each cell", 1) as update:
            grids.append(run_table8(seed_out / "capture", seed_out / "table8", params,
                                    faces=faces, pixel_sizes_m=pixels,
                                    phase_samples=args.phase_samples, progress=update))

    cells = []
    for index, cell in enumerate(grids[0]):
        seeds_cells = [grid[index] for grid in grids]
        entry = {"faces": cell.faces, "pixel_size_m": cell.pixel_size_m,
                 "thesis_cm": cell.thesis_cm}
        for key in ("boundary_error_cm", "hausdorff95_cm", "contour_error_cm",
                    "contour_error_std_cm", "contour_error_single_cm",
                    "contour_error_phase_mean_cm", "contour_error_subpixel_cm",
                    "contour_error_exact_cm", "contour_error_exact_subpixel_cm", "iou",
                    "false_floor_m2"):
            values = [c.score.get(key) for c in seeds_cells]
            entry[key] = (None if any(v is None for v in values)
                          else sum(values) / len(values))
            entry[f"{key}_per_seed"] = values
        for rules in ("floorbench", "thesis"):
            per_key = {}
            for key in RULES_KEYS:
                values = [c.rules_value(rules, key) for c in seeds_cells]
                if all(v is not None for v in values):
                    per_key[key] = sum(values) / len(values)
                    per_key[f"{key}_per_seed"] = values
            if per_key:
                entry.setdefault("rules", {})[rules] = per_key
        cells.append(entry)
    write_json_atomic(out / "metrics.json", {
        "schema_version": 1, "kind": "floorbench-table8", "seeds": seeds, "cells": cells,
        "trends_boundary_error": [table8_trends(grid, "boundary_error_cm") for grid in grids],
        "trends_thesis_rules_single": [table8_trends(grid, "contour_error_single_cm", "thesis")
                                       for grid in grids],
        "trends_thesis_rules_imresize": [
            table8_trends(grid, "contour_error_imresize_cm", "thesis") for grid in grids],
        "trends_thesis_rules_mean": [table8_trends(grid, "contour_error_cm", "thesis")
                                     for grid in grids],
        "trends_pixel_contour": [table8_trends(grid) for grid in grids],
        "trends_subpixel_contour": [table8_trends(grid, "contour_error_subpixel_cm")
                                    for grid in grids],
        "trends_pixel_contour_phase_mean": [table8_trends(grid, "contour_error_phase_mean_cm")
                                            for grid in grids]})
    from kinect_model.noise import noise_label

    sensor = spec.to_dict()
    setup = (f"Experiment 2's capture ({sensor.get('width')}x{sensor.get('height')}, noise "
             f"`{noise_label(noise.to_dict())}`, seeds {seeds}) decimated once per face count and "
             f"mapped at every pixel size; other settings as experiment 2 (rotation from "
             f"`{rotation}`). Errors: mean ± spread over the seeds.")
    if not args.no_report:
        write_report(out, "floorbench table8: thesis Table 8", table8_sections(grids, setup))
    rows = []
    for index, cell in enumerate(grids[0]):
        seeds_cells = [grid[index] for grid in grids]
        rows.append([cell.faces, f"{100 * cell.pixel_size_m:g} cm",
                     "-" if cell.thesis_cm is None else f"{cell.thesis_cm:.2f}",
                     mean_std([c.boundary_error_cm for c in seeds_cells], 2),
                     mean_std([c.contour_error_cm for c in seeds_cells], 2),
                     mean_std([c.contour_error_phase_mean_cm for c in seeds_cells], 2),
                     mean_std([c.rules_value("thesis", "contour_error_single_cm")
                               for c in seeds_cells], 2),
                     mean_std([c.rules_value("thesis", "contour_error_imresize_cm")
                               for c in seeds_cells], 2)])
    _print_table("Table 8: errors (cm), thesis vs floorbench",
                 ["faces", "pixel", "thesis", "boundary_error_cm (primary)",
                  "2.7 mean over placements", "2.7, map raster phases too",
                  "thesis's rules: 2.7 one placement", "thesis's rules: imresize"], rows)


def _run_table9(out: Path, args) -> None:
    from eval.atomic import write_json_atomic
    from eval.experiments import THESIS_TABLE9, THESIS_TABLE10, get_experiment
    from eval.report import TABLE9_STAGES, table9_sections, write_report

    console.print("[bold]Tables 9 and 10 (thesis 4): running times of both experiments[/bold]")
    runs_by = {name: _run_seeds(get_experiment(name), out / name, args)
               for name in ("exp1", "exp2")}
    data = {"schema_version": 1, "kind": "floorbench-table9", "seeds": _seeds(args),
            "experiments": {}}
    rows = []
    for name, runs in runs_by.items():
        per_stage = {}
        for stage, label in TABLE9_STAGES:
            per_stage[stage] = sum(
                sum(t.get(stage, 0.0) for t in r.result.timings_s["per_frame"])
                / len(r.result.timings_s["per_frame"]) for r in runs) / len(runs)
            rows.append([name, label, THESIS_TABLE9[name].get(stage, "-"),
                         f"{per_stage[stage]:.3f}"])
        per_stage["total"] = sum(per_stage.values())
        rows.append([name, "total per frame", THESIS_TABLE9[name]["total"],
                     f"{per_stage['total']:.3f}"])
        contour = sum(r.result.timings_s["total"].get("contour", 0.0) + r.wall_s["score"]
                      for r in runs) / len(runs)
        rows.append([name, "contour + error (Table 10)", THESIS_TABLE10[name], f"{contour:.3f}"])
        data["experiments"][name] = {"per_frame_s": per_stage, "contour_and_error_s": contour,
                                     "thesis_per_frame_s": THESIS_TABLE9[name],
                                     "thesis_contour_and_error_s": THESIS_TABLE10[name]}
    write_json_atomic(out / "metrics.json", data)
    if not args.no_report:
        write_report(out, "floorbench table9: thesis Tables 9 and 10", table9_sections(runs_by))
    _print_table("Tables 9 / 10: seconds per frame, thesis (MATLAB, AMD FX-6300) vs floorbench",
                 ["experiment", "stage", "thesis (s)", "floorbench (s)"], rows)


def run(args) -> int:
    from eval.outputs import REAL_TUM_FOLDER, RUN_FOLDER, building_run_dir

    name = args.experiment
    if getattr(args, "scene_file", None) and name not in ("exp1", "exp2"):
        raise ValueError(f"--scene-file runs exp1's or exp2's settings on a scene file, not "
                         f"{name!r}")
    out = Path(args.out) if args.out else Path("floorbench-out") / name
    started = time.perf_counter()
    # the whole folder is built beside --out and swapped in (issue 15): never half a run
    inputs = [getattr(args, "data", None), getattr(args, "params", None),
              getattr(args, "scene_file", None)]
    with building_run_dir(out if args.out is None else args.out,
                          REAL_TUM_FOLDER if name == "real-tum" else RUN_FOLDER,
                          inputs=inputs, force=getattr(args, "force", False)) as work:
        if name == "table8":
            _run_table8(work, args)
        elif name == "table9":
            _run_table9(work, args)
        elif name == "real-tum":
            _run_real_tum(work, args)
        else:
            _run_experiment_command(name, work, args)
    elapsed = time.perf_counter() - started
    if name == "real-tum":
        written = "real_tum.json, real_tum.md, real_tum.png" + ("" if args.no_report
                                                                else ", report.md")
    else:
        written = "metrics.json" + ("" if args.no_report else ", report.md, report.html")
    console.print(f"outputs in {out}/ ({written}); {elapsed:.1f} s in all")
    return 0


# ----------------------------------------------------------------------------- the parser


def add_parser(sub) -> None:
    p = sub.add_parser(
        "run", help="run a thesis experiment end to end, with its report (the main job)",
        description="Capture, map and score one of the thesis's experiments, draw its figures, "
                    "write report.md and a self-contained report.html, and print our figures "
                    "beside the thesis's.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="experiments:\n"
               "  exp1    the corner (thesis 3.1, Tables 2-4, Figs. 21-30)\n"
               "  exp2    the classroom (thesis 3.2, Tables 5-7, Figs. 31-44; the default)\n"
               "  table8  exp2 at faces {1000,3000,6000} x pixel {5,10,20} cm (Table 8)\n"
               "  table9  time per stage per frame of exp1 and exp2 (Tables 9 and 10)\n"
               "  real-tum  TUM RGB-D fr3/cabinet (real Kinect v1): floor height and plane "
               "poses vs motion capture")
    p.add_argument("experiment", nargs="?", default="exp2", choices=EXPERIMENT_CHOICES,
                   help="exp1, exp2 (default), table8, table9 or real-tum")
    p.add_argument("--data", metavar="DIR",
                   help="real-tum: the tum_fr3_cabinet folder (default ../shared/realdata/...)")
    p.add_argument("--out", help="output folder (default ./floorbench-out/EXPERIMENT): a new "
                                 "or empty folder, or an earlier run's (replaced whole)")
    p.add_argument("--force", action="store_true",
                   help="replace --out even if it is not an earlier run's folder")
    p.add_argument("--scene-file", metavar="FILE",
                   help="exp1/exp2: run the experiment's sensor and mapping settings on this "
                        "scene JSON file instead (see scenes/io.py; scenes/library/ has "
                        "examples), with the full report")
    p.add_argument("--seeds", type=int, default=1, metavar="N",
                   help="run seeds SEED .. SEED+N-1 and report mean and spread (default 1)")
    p.add_argument("--no-report", action="store_true",
                   help="skip the figures and report.md / report.html")
    p.add_argument("--faces-grid", default="1000,3000,6000", metavar="N,N,...",
                   help="table8: face counts (default 1000,3000,6000)")
    p.add_argument("--pixel-grid", default="0.05,0.1,0.2", metavar="M,M,...",
                   help="table8: pixel sizes, metres (default 0.05,0.1,0.2)")
    p.add_argument("--phase-samples", type=int, default=3, metavar="N",
                   help="table8: also score each cell's pixel contour with the raster grid "
                        "shifted to N x N sub-pixel placements and report the mean, which "
                        "removes the luck of where the grid falls (default 3; 0: off)")
    add_sensor_options(p)
    add_renderer_option(p)
    add_map_options(p)
    p.set_defaults(func=run)
