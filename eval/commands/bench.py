"""``floorbench bench``: benchmarks written to BENCHMARKS.md (+ JSON). Not timed tests.

Suites:

- ``mapping``: the fast and faithful modes per stage, against frame size and capture length, peak
  memory, and an Open3D peer (see :mod:`eval.bench_mapping`); one core.
- ``sensor``: one 640x480 frame of the classroom with a noise model (``--sensor-noise``:
  ``kinect``, or issue 18's full ``kinect-v1-real``), from the pose to the PLY file on disk, by
  the calls a capture makes per frame (depth with normals, projector visibility, noise, then
  :func:`kinect_model.mesh.write_grid_ply`: ``grid`` mesh and binary PLY, handed to the
  capture's background writer, :class:`kinect_model.atomic.FolderWriter`), for each depth
  backend (``raycast``; ``gl`` where an OpenGL context can be made, else noted as skipped); the
  median over ``--repeats`` runs, the stages, and the PLY's size. Goals (issue 18, 2-core
  machine): median < 150 ms ray cast, < 100 ms gl; PLY < 30 MB. Beside it the user's path:
  whole ``floorbench capture`` processes (defaults, and ``kinect-v1-real`` on both backends;
  ``--capture-runs`` of each, see :mod:`eval.bench_capture`), and the ``fusion`` mesh of the
  same frame, timed once.
- ``env``: steps per second of ``MappedFloorNav-v1`` on the frontier agent's path from 80x60
  to 640x480; at 80x60 and 160x120 the defaults beside ``iou_every_step``, ``renderer="gl"``
  and the old jammed loop; collisions, frames with floor and valid pixels per row (see
  :mod:`eval.bench_env`); one core.

Each suite owns one section of BENCHMARKS.md (between ``<!-- bench:NAME -->`` markers), so
suites can be re-run one at a time without losing the others' results.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

from eval.bench_mapping import mapping_markdown
from eval.commands.common import console
from kinect_model.errors import FloorbenchError

SUITES = ("sensor", "mapping", "env")
#: What the bench writes at the top of a new markdown file (and recognises it by).
_BENCH_HEADER = "Written by `floorbench bench`"


def machine_info() -> dict:
    """nproc, CPU model, Python and platform of this machine."""
    model = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = [round(v, 2) for v in os.getloadavg()]
    except OSError:
        load = None
    return {"nproc": os.cpu_count(), "cpu_model": model, "python": platform.python_version(),
            "platform": platform.platform(), "load_average_1_5_15": load}


#: The stages of one frame, as ``write_capture`` runs them (``mesh_and_ply``:
#: :func:`kinect_model.mesh.write_grid_ply`, the grid mesh built into the PLY buffer and written).
SENSOR_STAGES = ("render_with_normals", "projector_visibility", "noise", "mesh_and_ply", "total")
#: Issue 18's goals for one frame's total, seconds, per depth backend.
SENSOR_GOALS_S = {"raycast": 0.150, "gl": 0.100}


def bench_sensor(repeats: int, seed: int, backends: tuple[str, ...] = ("raycast", "gl"),
                 noise_name: str = "kinect", capture_runs: int = 0) -> dict:
    """Time the sensor path of one frame per depth backend; returns the JSON-ready result.

    Run ``i`` renders the classroom trajectory's pose ``i mod 7`` with the noise seeded as
    ``write_capture`` seeds that frame, so the stages are those of a capture's frames. The
    backends' runs are interleaved (raycast, gl, raycast, ...) so a change in the machine's
    load hits both alike. Every run writes a new PLY file, as a capture does. A backend that
    cannot run here (``gl`` without an OpenGL context) is recorded as skipped with the reason.
    The top-level ``median_s``, ``ply_bytes``, ... are the first backend's (raycast).
    ``capture_runs`` > 0 also times whole ``floorbench capture`` processes
    (:func:`eval.bench_capture.bench_capture_processes`; the gl rows skipped where gl is).
    """
    import numpy as np

    from eval.bench_capture import CAPTURE_CONFIGS, bench_capture_processes
    from kinect_model.atomic import FolderWriter
    from kinect_model.fusion import fusion_mesh
    from kinect_model.mesh import write_grid_ply
    from kinect_model.noise import noise_from_name
    from kinect_model.spec import KINECT_V1
    from scenes.builtin import get_scene
    from sim.render import make_renderer

    scene = get_scene("classroom")
    # the capture's frames in turn, each with the capture's seed (write_capture: [seed, k])
    poses = scene.trajectory(None).poses
    noise = noise_from_name(noise_name)      # "kinect", or the calibrated "kinect-v1-real"
    renderers, skipped = {}, {}
    for backend in backends:
        try:
            renderers[backend] = make_renderer(scene, KINECT_V1, backend=backend)
        except FloorbenchError as exc:
            skipped[backend] = str(exc)
    if not renderers:
        raise FloorbenchError(f"bench: no depth backend can run here: {skipped}")
    stages = {b: {k: [] for k in SENSOR_STAGES} for b in renderers}
    cpu_stages = {b: {k: [] for k in SENSOR_STAGES} for b in renderers}    # all threads' CPU
    outputs = {}
    with tempfile.TemporaryDirectory() as tmp:
        # warm-up: a capture process pays its first frame's one-off costs (the first GL frame,
        # the noise's imports) once, in its startup (the user-path table's last column)
        for backend, renderer in renderers.items():
            depth, normals = renderer.render_with_normals(poses[0])
            noise.apply(depth, np.random.default_rng([seed, 0]), spec=KINECT_V1,
                        normals=normals,
                        projector_visible=renderer.projector_visibility(poses[0], depth))
        fusion_frame = None
        # the PLYs go to a folder being built through the capture's background writer
        # (write_capture: written and fsynced while the next frame is computed; a frame waits
        # only when the writer is behind); the capture waits for the last one before its swap
        # (final_sync_s, once per capture)
        frames_dir = Path(tmp) / "frames"
        frames_dir.mkdir()
        writer, handed_over = FolderWriter(frames_dir, max_pending=2), []
        try:
            for i in range(repeats):
                k = i % len(poses)
                pose = poses[k]
                for backend, renderer in renderers.items():
                    path = frames_dir / f"{backend}_{i}.ply"
                    t0, c0 = time.perf_counter(), time.process_time()
                    depth, normals = renderer.render_with_normals(pose)
                    t1, c1 = time.perf_counter(), time.process_time()
                    visible = renderer.projector_visibility(pose, depth)
                    t2, c2 = time.perf_counter(), time.process_time()
                    noisy = noise.apply(depth, np.random.default_rng([seed, k]), spec=KINECT_V1,
                                        normals=normals, projector_visible=visible)
                    t3, c3 = time.perf_counter(), time.process_time()
                    n_vertices, n_faces = write_grid_ply(path, noisy, KINECT_V1, writer=writer)
                    t4, c4 = time.perf_counter(), time.process_time()
                    for key, value, cpu in zip(SENSOR_STAGES,
                                               (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t4 - t0),
                                               (c1 - c0, c2 - c1, c3 - c2, c4 - c3, c4 - c0)):
                        stages[backend][key].append(value)
                        cpu_stages[backend][key].append(cpu)
                    outputs[backend] = (noisy, path, n_vertices, n_faces)
                    if i == 0 and fusion_frame is None:
                        fusion_frame = noisy        # the fusion mesh of the first pose's frame
                    # the disk use stays at a few PLYs: with at most 2 queued, every file
                    # handed over 3 or more writes ago is written (the writer is one thread)
                    handed_over.append(path)
                    if len(handed_over) > 3:
                        old = handed_over[-4]
                        if old not in (p for _, p, _, _ in outputs.values()):
                            old.unlink()
            t0 = time.perf_counter()
            writer.finish()
            final_sync_s = time.perf_counter() - t0
        except BaseException:
            writer.abort()
            raise
        outputs = {b: (noisy, path.stat().st_size, n_v, n_f)
                   for b, (noisy, path, n_v, n_f) in outputs.items()}
        first = next(iter(renderers))
        t0 = time.perf_counter()
        fusion_vertices, fusion_faces = fusion_mesh(fusion_frame, KINECT_V1)
        fusion_s = time.perf_counter() - t0
        capture = None
        if capture_runs > 0:
            for renderer in renderers.values():     # free the GL contexts before the children
                if hasattr(renderer, "close"):
                    renderer.close()
            capture = bench_capture_processes(
                tmp, capture_runs,
                skip=tuple(label for label, extra in CAPTURE_CONFIGS
                           if "gl" in extra and "gl" in skipped))
    goal_bytes = 30 * 10 ** 6
    per_backend = {}
    for backend in renderers:
        median = {k: statistics.median(v) for k, v in stages[backend].items()}
        _, ply_bytes, n_vertices, n_faces = outputs[backend]
        goal_s = SENSOR_GOALS_S[backend]
        per_backend[backend] = {
            "median_s": median, "all_total_s": stages[backend]["total"],
            "median_cpu_s": {k: statistics.median(v) for k, v in cpu_stages[backend].items()},
            "ply_bytes": ply_bytes, "n_vertices": n_vertices, "n_faces": n_faces,
            "goal_total_s": goal_s,
            "met": {"median_total_s": median["total"] < goal_s, "ply_bytes": ply_bytes < goal_bytes},
        }
    if len(outputs) > 1:
        a, b = (outputs[k][0] for k in list(outputs)[:2])
        both = (a > 0) & (b > 0)
        agreement = {"same_reading_fraction": float(np.mean((a > 0) == (b > 0))),
                     "median_abs_diff_m": float(np.median(np.abs(a[both] - b[both])))}
    else:
        agreement = None
    top = per_backend[first]
    return {
        "suite": "sensor",
        "what": (f"one 640x480 classroom frame ({len(poses)} capture poses in turn, each with "
                 f"the capture's seed), {noise_name} noise, pose -> grid PLY on disk"),
        "noise": noise_name,
        "repeats": repeats,
        "backends": per_backend,
        "skipped": skipped,
        "noisy_agreement": agreement,
        "median_s": top["median_s"],
        "all_total_s": top["all_total_s"],
        "ply_bytes": top["ply_bytes"],
        "n_vertices": top["n_vertices"], "n_faces": top["n_faces"],
        "final_sync_s": final_sync_s,
        "fusion_mesh_s": fusion_s,
        "fusion_faces": int(len(fusion_faces)), "fusion_vertices": int(len(fusion_vertices)),
        "goals": {"median_total_s": {b: SENSOR_GOALS_S[b] for b in per_backend},
                  "ply_bytes": goal_bytes},
        "met": top["met"],
        "capture_processes": capture,
    }


def sensor_markdown(result: dict, info: dict) -> str:
    backends = result.get("backends") or {"raycast": result}
    names = list(backends)
    ms = {b: {k: f"{1000 * v:.1f}" for k, v in backends[b]["median_s"].items()} for b in names}
    for b in names:                 # wall (CPU of all threads) where the CPU time was measured
        for k, v in (backends[b].get("median_cpu_s") or {}).items():
            ms[b][k] += f" ({1000 * v:.1f})"
    verdict = {b: "met" if backends[b]["met"]["median_total_s"] else "NOT met" for b in names}

    def goal(backend: str) -> float:       # older results: one goal of 100 ms
        return backends[backend].get("goal_total_s", 0.100)
    lines = [
        "## Sensor: one Kinect frame, pose to PLY",
        "",
        f"Command: `{info['command']}`  ",
        f"Date: {info['date']}  ",
        f"Machine: {info['machine']['nproc']} cores (nproc), {info['machine']['cpu_model']}, "
        f"Python {info['machine']['python']}; load average "
        f"{info['machine']['load_average_1_5_15']} when it started (a shared machine inflates "
        "every stage)",
        "",
        (f"{result['what']}; median of {result['repeats']} runs per depth backend "
         "(`--renderer`), the backends' runs interleaved; every run writes a new PLY file, as a "
         "capture does (`mesh_and_ply`: `write_grid_ply`, the grid mesh built into the PLY "
         "buffer and handed to the capture's background writer, `FolderWriter`, which writes "
         "and fsyncs it while the next frame is computed; a frame waits for it only when it is "
         "behind, at most 2 files queued; the writer's CPU is in the brackets of the stages it "
         "overlaps). In brackets the process's CPU time in the stage (all "
         "threads; on a loaded machine it stays near what an idle one takes where the wall time "
         "does not). The classroom is boxes and a floor plane: the ray cast's depth and normals "
         "come from exact faces (`sim.envs.raycast.FaceCaster`, mj_multiRay's bits, one "
         "thread), the projector's rays that no bounding box can shadow are not cast."),
        "",
        "| stage | " + " | ".join(f"{b} median ms (CPU ms)" for b in names) + " |",
        "|---|" + "---|" * len(names),
        *(f"| {k} | " + " | ".join(ms[b][k] for b in names) + " |"
          for k in SENSOR_STAGES if k != "total"),
        "| **total** | " + " | ".join(
            f"**{ms[b]['total']}** (goal < {1000 * goal(b):.0f}: {verdict[b]})"
            for b in names) + " |",
        "| grid PLY MB (goal < 30) | " + " | ".join(
            f"{backends[b]['ply_bytes'] / 1e6:.1f} "
            f"({'met' if backends[b]['met']['ply_bytes'] else 'NOT met'}; "
            f"{backends[b]['n_vertices']} vertices, {backends[b]['n_faces']} faces)"
            for b in names) + " |",
        "",
    ]
    if result.get("final_sync_s") is not None:
        lines += [(f"Not in the frames' figures: a capture waits once, before its folder is "
                   f"swapped in, for the writer's last files to be on disk; here "
                   f"{1000 * result['final_sync_s']:.1f} ms for the last of "
                   f"{result['repeats'] * len(names)} PLYs (in the user-path table it is part "
                   "of the startup)."), ""]
    for backend, reason in (result.get("skipped") or {}).items():
        lines += [f"Backend `{backend}` skipped on this machine: {reason}", ""]
    agreement = result.get("noisy_agreement")
    if agreement:
        lines += [(f"The backends' noisy depth images (same seed) agree on "
                   f"{100 * agreement['same_reading_fraction']:.3f} % of the pixels about "
                   f"whether there is a reading; where both have one the median difference is "
                   f"{1000 * agreement['median_abs_diff_m']:.3f} mm."), ""]
    if result.get("capture_processes"):
        from eval.bench_capture import capture_markdown

        lines += capture_markdown(result["capture_processes"]) + [""]
    lines.append(
        f"The `fusion` mesh of the first pose's frame (TSDF, Kinect Fusion Explorer's 256 "
        f"voxels/m, 512x384x512): {result['fusion_mesh_s']:.2f} s, {result['fusion_faces']} "
        "faces.")
    return "\n".join(lines)


def bench_mapping_one_core(repeats: int, seed: int) -> dict:
    """The mapping suite in a child process with one BLAS/OpenMP thread (set before numpy
    loads, which in this process it already has), pinned to one core where the OS allows."""
    import subprocess

    from eval.bench_mapping import ONE_CORE_ENV

    def pin_to_one_core() -> None:  # runs in the child before it starts Python
        if hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "mapping.json"
        subprocess.run([sys.executable, "-m", "eval.bench_mapping", "--json", str(out),
                        "--repeats", str(repeats), "--seed", str(seed)], check=True,
                       env={**os.environ, **ONE_CORE_ENV}, preexec_fn=pin_to_one_core)
        return json.loads(out.read_text())


def bench_env_one_core(steps: int) -> dict:
    """The env suite in a child process with one BLAS/OpenMP thread, pinned to one core."""
    import subprocess

    from eval.bench_mapping import ONE_CORE_ENV

    def pin_to_one_core() -> None:  # runs in the child before it starts Python
        if hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "env.json"
        subprocess.run([sys.executable, "-m", "eval.bench_env", "--json", str(out),
                        "--steps", str(steps)], check=True,
                       env={**os.environ, **ONE_CORE_ENV}, preexec_fn=pin_to_one_core)
        return json.loads(out.read_text())


def _replace_section(text: str, suite: str, body: str) -> str:
    start, end = f"<!-- bench:{suite} -->", f"<!-- /bench:{suite} -->"
    block = f"{start}\n{body}\n{end}"
    pattern = re.compile(re.escape(start) + r".*?" + re.escape(end), re.S)
    if pattern.search(text):
        return pattern.sub(lambda _: block, text)
    if not text.strip():
        text = (f"# Benchmarks\n\n{_BENCH_HEADER}; each suite owns its section. "
                "These are measurements, not timed tests.\n")
    return text.rstrip("\n") + "\n\n" + block + "\n"


def is_bench_markdown(path) -> bool:
    """Whether a file is one ``floorbench bench`` wrote (or may write into): empty, or holding
    a suite's section marker or the header the bench writes."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return False
    return (not text.strip() or _BENCH_HEADER in text
            or re.search(rf"^<!-- bench:(?:{'|'.join(SUITES)}) -->$", text, re.MULTILINE)
            is not None)


def is_bench_json(path) -> bool:
    """Whether a file is ``floorbench bench``'s JSON: an object of suites' results."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return False
    return (isinstance(data, dict) and bool(data) and set(data) <= set(SUITES)
            and all(isinstance(v, dict) for v in data.values()))


def check_bench_outputs(out, json_out, *, force: bool = False) -> tuple[Path, Path]:
    """The output rule for ``--out`` and ``--json`` (:func:`eval.outputs.check_output_file`):
    an existing file is rewritten only if it is an earlier bench output (the bench keeps the
    other suites' sections in it), or with ``--force``; checked before any suite runs."""
    from eval.outputs import check_output_file

    md_path = check_output_file(out, force=force, what="--out", is_previous=is_bench_markdown)
    json_path = check_output_file(json_out, force=force, what="--json",
                                  is_previous=is_bench_json)
    if md_path.resolve() == json_path.resolve():
        raise ValueError(f"--out and --json are the same file {str(md_path)!r}: give two names")
    return md_path, json_path


def run(args) -> int:
    from eval.atomic import write_json_atomic, write_text_atomic

    if args.repeats < 1:
        raise ValueError(f"--repeats must be >= 1, got {args.repeats}")
    info = {"command": "floorbench " + " ".join(sys.argv[1:]) if sys.argv[1:] else
            "floorbench bench --suite sensor",
            "date": datetime.date.today().isoformat(), "machine": machine_info()}
    md_path, json_path = check_bench_outputs(args.out, args.json,
                                             force=getattr(args, "force", False))
    results = {}
    if json_path.is_file() and is_bench_json(json_path):
        results = json.loads(json_path.read_text())     # keep the other suites' results
    text = md_path.read_text() if md_path.is_file() else ""
    for suite in args.suite:
        if suite == "env":
            from eval.bench_env import env_markdown

            result = bench_env_one_core(getattr(args, "env_steps", 300))
            results[suite] = {**info, **result}
            text = _replace_section(text, suite, env_markdown(result, info))
            for row in result["rows"]:
                if "steps_per_cpu_s" in row:
                    console.print(f"{suite} {row['resolution']} {row['config']}: "
                                  f"{row['steps_per_cpu_s']:.0f} steps/s")
            continue
        if suite == "mapping":
            result = bench_mapping_one_core(args.repeats, args.seed)
            results[suite] = {**info, **result}
            text = _replace_section(text, suite, mapping_markdown(result, info))
            console.print(f"{suite}: fast {1000 * result['fast']['total']['median']:.1f} ms, "
                          f"faithful {result['faithful']['total']['median']:.2f} s per frame")
            continue
        result = bench_sensor(args.repeats, args.seed,
                              noise_name=getattr(args, "sensor_noise", None) or "kinect",
                              capture_runs=getattr(args, "capture_runs", 3))
        results[suite] = {**info, **result}
        text = _replace_section(text, suite, sensor_markdown(result, info))
        for backend, row in result["backends"].items():
            console.print(f"{suite} ({backend}): median {1000 * row['median_s']['total']:.1f} ms "
                          f"per frame, PLY {row['ply_bytes'] / 1e6:.1f} MB")
        for backend, reason in result["skipped"].items():
            console.print(f"{suite} ({backend}): skipped: {reason}")
    write_text_atomic(md_path, text)
    write_json_atomic(json_path, results)
    console.print(f"wrote {md_path} and {json_path}")
    return 0


def add_parser(sub) -> None:
    from eval.outputs import add_force_option

    p = sub.add_parser("bench", help="run benchmarks and write BENCHMARKS.md",
                       description="Run benchmark suites and write their results into a "
                                   "section of BENCHMARKS.md and into a JSON file.")
    p.add_argument("--suite", action="append", choices=SUITES, default=None,
                   help="suite to run (repeatable; default all: sensor, mapping, env)")
    p.add_argument("--repeats", type=int, default=7, help="runs per measurement (default 7)")
    p.add_argument("--env-steps", type=int, default=300,
                   help="env suite: steps per row on the frontier path (default 300)")
    p.add_argument("--sensor-noise", default="kinect", choices=["kinect", "kinect-v1-real"],
                   help="sensor suite: the noise model (default kinect; kinect-v1-real: the "
                        "calibrated full model of issue 18)")
    p.add_argument("--capture-runs", type=int, default=3, metavar="N",
                   help="sensor suite: whole 'floorbench capture' processes per configuration "
                        "(default 3; 0: none)")
    p.add_argument("--out", default="BENCHMARKS.md", help="markdown file (default BENCHMARKS.md)")
    p.add_argument("--json", default="benchmarks.json",
                   help="JSON results (default benchmarks.json)")
    add_force_option(p)
    p.set_defaults(func=_run_with_default_suites)


def _run_with_default_suites(args) -> int:
    if not args.suite:
        args.suite = list(SUITES)
    return run(args)
