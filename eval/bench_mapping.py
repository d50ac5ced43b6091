"""The ``mapping`` benchmark suite (issue 7): fast and faithful modes, and an Open3D peer.

Run through ``floorbench bench --suite mapping``, which starts this module as a child process
with ``OMP_NUM_THREADS=1`` and the BLAS equivalents set before numpy loads, so every figure is a
one-core figure. ``python -m eval.bench_mapping --json OUT`` runs it directly.

What it measures, on 640x480 ``grid`` frames of the classroom with ``kinect`` noise:

- per stage, per frame, over ``3 x 7 = 21`` frames: the fast mode (PLY read, floor, merge into
  the incremental map) and the faithful pipeline (read, decimation, RANSAC, region growing,
  merge, removal of common points), median / min / max;
- one frame at about 10k, 50k, 150k and 600k faces (the same pose at 80x60 ... 640x480);
- a capture of 1, 10, 50 and 200 frames in fast mode (the seven frames listed again and again,
  each pass shifted by 0.7 m so the map keeps growing), with the peak memory of the 200-frame
  run measured in a child process;
- the user's path: whole ``floorbench map CAPTURE --mode fast --out DIR`` processes on the
  same capture (``--user-runs`` of them, started one after the other): the process's wall and
  CPU time, the per-frame median and the first frame from its own map.json timings, and the
  time outside the frames (interpreter start, imports, outputs). The per-stage figures above
  come from one warm process; a new process used to pay 2,000-10,000 minor page faults a frame
  (glibc handing the freed arrays back to the OS; see ``mapping.fast._keep_freed_memory``),
  which this row exposes;
- the same job built from Open3D calls (``read_triangle_mesh``, ``simplify_quadric_decimation``
  to 6000, ``segment_plane`` looped, ``cluster_connected_triangles``) frame by frame beside the
  fast mode, as a ratio per frame pair, when Open3D is installed (``pip install open3d``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ONE_CORE_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                "NUMEXPR_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1"}
FACE_RESOLUTIONS = ((80, 60), (184, 138), (320, 240), (640, 480))
CAPTURE_SIZES = (1, 10, 50, 200)


def _stats(values: list[float]) -> dict:
    return {"median": statistics.median(values), "min": min(values), "max": max(values),
            "n": len(values)}


def _capture(out: Path, spec, *, poses=None, seed: int = 0) -> Path:
    from kinect_model.noise import noise_from_name
    from scenes.builtin import get_scene
    from scenes.model import Trajectory
    from sim.capture import write_capture

    scene = get_scene("classroom")
    if poses is not None:
        scene = type(scene)(**{**scene.__dict__,
                               "trajectories": (Trajectory("bench", tuple(poses)),)})
    write_capture(scene, out, spec=spec, noise=noise_from_name("kinect"), seed=seed)
    return out


def _repeat_capture(source: Path, out: Path, n_frames: int) -> Path:
    """A capture folder of ``n_frames`` frames listing the source's frames cyclically, each
    pass shifted 0.7 m further along the map's x so the map keeps growing."""
    import shutil

    manifest = json.loads((source / "capture.json").read_text())
    frames = manifest["frames"]
    (out / "frames").mkdir(parents=True, exist_ok=True)
    for frame in frames:  # hard links: the same bytes, inside the new folder
        target = out / frame["file"]
        if not target.exists():
            try:
                os.link(source / frame["file"], target)
            except OSError:
                shutil.copyfile(source / frame["file"], target)
    listed = []
    for k in range(n_frames):
        frame = frames[k % len(frames)]
        tx, ty = frame["odometry"]["translation_m"]
        listed.append({"file": frame["file"], "odometry": {
            "translation_m": [tx - 0.7 * (k // len(frames)), ty],
            "rotation_deg": frame["odometry"]["rotation_deg"]}})
    manifest["frames"] = listed
    (out / "capture.json").write_text(json.dumps(manifest))
    return out


def _fast_frames(capture: Path, passes: int, seed: int) -> dict:
    import numpy as np

    from kinect_model.ply import read_ply_arrays
    from mapping.capture_io import read_capture
    from mapping.fast import IncrementalFloorMap, fast_params_from, map_frame_fast
    from mapping.params import PipelineParams

    params = fast_params_from(PipelineParams())
    stages = {"read": [], "floor": [], "merge": [], "total": []}
    for _ in range(passes):
        floor_map = IncrementalFloorMap(params.pixel_size_m)
        for k, frame in enumerate(read_capture(capture)):
            t0 = time.perf_counter()
            vertices, faces = read_ply_arrays(frame.path)
            t1 = time.perf_counter()
            result = map_frame_fast(vertices, faces, frame.translation_m,
                                    frame.rotation_deg, params, np.random.default_rng([seed, k]))
            t2 = time.perf_counter()
            floor_map.add(result.cells)
            t3 = time.perf_counter()
            for key, value in zip(stages, (t1 - t0, t2 - t1, t3 - t2, t3 - t0)):
                stages[key].append(value)
    return {k: _stats(v) for k, v in stages.items()}


def _user_path(capture: Path, tmp: Path, runs: int) -> dict:
    """Whole ``floorbench map CAPTURE --mode fast`` processes (the user's path), one by one."""
    import resource

    rows = []
    for k in range(runs):
        out = tmp / f"user_map_{k}"
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "eval.cli", "map", str(capture), "--mode", "fast",
                        "--out", str(out)], check=True, capture_output=True,
                       env={**os.environ, **ONE_CORE_ENV},
                       cwd=Path(__file__).resolve().parent.parent)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        timings = json.loads((out / "map.json").read_text())["timings_s"]
        per_frame = [sum(frame.values()) for frame in timings["per_frame"]]
        rows.append({"process_wall_s": wall,
                     "process_cpu_s": (after.ru_utime + after.ru_stime)
                     - (before.ru_utime + before.ru_stime),
                     "minor_page_faults": after.ru_minflt - before.ru_minflt,
                     "frame_median_s": statistics.median(per_frame),
                     "first_frame_s": per_frame[0],
                     "read_median_s": statistics.median(f["read"] for f in timings["per_frame"]),
                     "frames_s": sum(per_frame), "contour_s": timings["total"]["contour"],
                     "outside_frames_s": wall - timings["total"]["all"]})
    return {"runs": rows, "n_frames": len(per_frame),
            "frame_median_s": _stats([r["frame_median_s"] for r in rows]),
            "process_wall_s": _stats([r["process_wall_s"] for r in rows])}


def _faithful_frames(capture: Path, passes: int) -> dict:
    from mapping.params import PipelineParams
    from mapping.pipeline import map_capture

    stages: dict[str, list[float]] = {}
    for _ in range(passes):
        result = map_capture(capture, PipelineParams())
        for frame in result.frames:
            for key, value in frame.timings_s.items():
                stages.setdefault(key, []).append(value)
            stages.setdefault("total", []).append(sum(frame.timings_s.values()))
    return {k: _stats(v) for k, v in stages.items()}


def _open3d_frame(path: Path, target_faces: int = 6000, max_planes: int = 6) -> float:
    import numpy as np
    import open3d as o3d

    t0 = time.perf_counter()
    mesh = o3d.io.read_triangle_mesh(str(path))
    mesh = mesh.simplify_quadric_decimation(target_number_of_triangles=target_faces)
    cloud = o3d.geometry.PointCloud(mesh.vertices)
    for _ in range(max_planes):
        if len(cloud.points) < 3:
            break
        _, inliers = cloud.segment_plane(distance_threshold=0.015, ransac_n=3,
                                         num_iterations=500)
        if len(inliers) < 0.12 * len(mesh.vertices):
            break
        cloud = cloud.select_by_index(inliers, invert=True)
    clusters, _, _ = mesh.cluster_connected_triangles()
    np.asarray(clusters)
    return time.perf_counter() - t0


def _peer(capture: Path, passes: int, seed: int) -> dict:
    try:
        import open3d  # noqa: F401
    except Exception as exc:  # not installed, or its shared libraries are missing
        return {"available": False, "note": f"Open3D not importable ({type(exc).__name__}: "
                f"{exc}); install the optional peer with `pip install open3d`"}
    import numpy as np

    from kinect_model.ply import read_ply_arrays
    from mapping.capture_io import read_capture
    from mapping.fast import fast_params_from, map_frame_fast
    from mapping.params import PipelineParams

    params = fast_params_from(PipelineParams())
    ours, theirs, ratios = [], [], []
    for _ in range(passes):
        for k, frame in enumerate(read_capture(capture)):
            t0 = time.perf_counter()
            vertices, faces = read_ply_arrays(frame.path)
            map_frame_fast(vertices, faces, frame.translation_m, frame.rotation_deg,
                           params, np.random.default_rng([seed, k]))
            ours_s = time.perf_counter() - t0
            peer_s = _open3d_frame(frame.path)
            ours.append(ours_s)
            theirs.append(peer_s)
            ratios.append(ours_s / peer_s)
    import open3d

    return {"available": True, "version": open3d.__version__, "ours_fast_s": _stats(ours),
            "open3d_s": _stats(theirs), "ratio_ours_over_open3d": _stats(ratios)}


def _face_scaling(tmp: Path, repeats: int, seed: int) -> list[dict]:
    from kinect_model.spec import KinectSpec
    from scenes.builtin import get_scene

    pose = get_scene("classroom").trajectory().poses[0]
    rows = []
    for width, height in FACE_RESOLUTIONS:
        capture = _capture(tmp / f"faces_{width}x{height}", KinectSpec().with_resolution(
            width, height), poses=[pose], seed=seed)
        fast = _fast_frames(capture, repeats, seed)
        faithful = _faithful_frames(capture, max(1, repeats // 3))
        manifest = json.loads((capture / "capture.json").read_text())
        from kinect_model.ply import read_ply

        n_faces = len(read_ply(capture / manifest["frames"][0]["file"]).faces)
        rows.append({"resolution": f"{width}x{height}", "faces": n_faces,
                     "fast_s": fast["total"]["median"], "faithful_s": faithful["total"]["median"]})
    return rows


def _peak_memory_child(capture: Path) -> float:
    """Peak resident memory (MB) of a child process mapping ``capture`` in fast mode."""
    code = ("import resource, sys; from mapping.fast import map_capture_fast; "
            "map_capture_fast(sys.argv[1]); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")
    out = subprocess.run([sys.executable, "-c", code, str(capture)], capture_output=True,
                         text=True, check=True, env={**os.environ, **ONE_CORE_ENV},
                         cwd=Path(__file__).resolve().parent.parent)
    return int(out.stdout.strip().splitlines()[-1]) / 1024.0


def _capture_scaling(source: Path, tmp: Path) -> dict:
    from mapping.fast import map_capture_fast

    rows = []
    for n in CAPTURE_SIZES:
        capture = _repeat_capture(source, tmp / f"repeat_{n}", n)
        t0 = time.perf_counter()
        map_capture_fast(capture)
        rows.append({"frames": n, "fast_s": time.perf_counter() - t0})
    one = rows[0]["fast_s"]
    return {"rows": rows, "ratio_200_over_1": rows[-1]["fast_s"] / one,
            "peak_memory_mb_200": _peak_memory_child(tmp / f"repeat_{CAPTURE_SIZES[-1]}")}


def bench_mapping(repeats: int = 3, seed: int = 0, user_runs: int = 3) -> dict:
    """Every measurement of the suite; JSON-ready."""
    from kinect_model.spec import KinectSpec

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        capture = _capture(tmp / "classroom", KinectSpec(), seed=seed)
        result = {
            "suite": "mapping",
            "what": "640x480 grid frames of the classroom, kinect noise (7 frames x 3 passes)",
            "one_core_env": ONE_CORE_ENV,
            "fast": _fast_frames(capture, repeats, seed),
            "user_path": _user_path(capture, tmp, user_runs),
            "faithful": _faithful_frames(capture, repeats),
            "faces": _face_scaling(tmp, repeats, seed),
            "capture_scaling": _capture_scaling(capture, tmp),
            "peer": _peer(capture, 1, seed),
        }
    fast_ms = result["fast"]["total"]["median"] * 1000
    faithful_s = result["faithful"]["total"]["median"]
    result["goals"] = {"fast_median_ms": 33, "faithful_median_s": 1.5, "peer_ratio": 1 / 20,
                       "ratio_200_over_1": 220, "peak_memory_mb_200": 2048}
    result["met"] = {
        "fast_median_ms": fast_ms < 33,
        "faithful_median_s": faithful_s < 1.5,
        "peer_ratio": (result["peer"]["ratio_ours_over_open3d"]["median"] <= 1 / 20
                       if result["peer"].get("available") else None),
        "ratio_200_over_1": result["capture_scaling"]["ratio_200_over_1"] <= 220,
        "peak_memory_mb_200": result["capture_scaling"]["peak_memory_mb_200"] < 2048,
    }
    return result


def mapping_markdown(result: dict, info: dict) -> str:
    """The BENCHMARKS.md section of the suite."""
    def ms(stats: dict) -> str:
        return (f"{1000 * stats['median']:.1f} | {1000 * stats['min']:.1f} | "
                f"{1000 * stats['max']:.1f}")

    met = result["met"]

    def verdict(key: str) -> str:
        return {True: "met", False: "NOT met", None: "not measured"}[met[key]]

    lines = [
        "## Mapping: fast and faithful modes, one core",
        "",
        f"Command: `{info['command']}` (the suite runs in a child process with "
        + ", ".join(f"`{k}=1`" for k in ONE_CORE_ENV)
        + ", pinned to one core with sched_setaffinity)  ",
        f"Date: {info['date']}  ",
        f"Machine: {info['machine']['nproc']} cores (nproc), {info['machine']['cpu_model']}, "
        f"Python {info['machine']['python']}; load average "
        f"{info['machine']['load_average_1_5_15']} when it started",
        "",
        f"{result['what']}; from the PLY on disk to the updated floor map.",
        "",
        "| mode | stage | median ms | min ms | max ms |",
        "|---|---|---|---|---|",
        *(f"| fast | {k} | {ms(v)} |" for k, v in result["fast"].items()),
        *(f"| faithful | {k} | {ms(v)} |" for k, v in result["faithful"].items()),
        "",
        f"Goals: fast median < 33 ms per frame ({verdict('fast_median_ms')}); faithful median "
        f"< 1.5 s ({verdict('faithful_median_s')}).",
        "",
        *_user_path_lines(result),
        "One frame against its size (the same pose at four resolutions):",
        "",
        "| resolution | faces | fast ms | faithful ms |",
        "|---|---|---|---|",
        *(f"| {r['resolution']} | {r['faces']} | {1000 * r['fast_s']:.1f} | "
          f"{1000 * r['faithful_s']:.1f} |" for r in result["faces"]),
        "",
        "A capture against its length (fast mode, whole `map_capture_fast`):",
        "",
        "| frames | seconds |",
        "|---|---|",
        *(f"| {r['frames']} | {r['fast_s']:.2f} |" for r in result["capture_scaling"]["rows"]),
        "",
        f"200 frames cost {result['capture_scaling']['ratio_200_over_1']:.0f}x one frame (goal "
        f"<= 220x: {verdict('ratio_200_over_1')}); peak memory of the 200-frame run "
        f"{result['capture_scaling']['peak_memory_mb_200']:.0f} MB (goal < 2 GB: "
        f"{verdict('peak_memory_mb_200')}).",
        "",
    ]
    peer = result["peer"]
    if peer.get("available"):
        ratio = peer["ratio_ours_over_open3d"]
        lines += [
            f"Peer: the same job from Open3D {peer['version']} calls (read_triangle_mesh, "
            "simplify_quadric_decimation to 6000, segment_plane looped, "
            "cluster_connected_triangles), frame by frame beside ours in one run:",
            "",
            "| | median ms | min ms | max ms |",
            "|---|---|---|---|",
            f"| ours (fast) | {ms(peer['ours_fast_s'])} |",
            f"| Open3D | {ms(peer['open3d_s'])} |",
            "",
            f"Ratio ours / Open3D per frame pair: median {ratio['median']:.3f} (min "
            f"{ratio['min']:.3f}, max {ratio['max']:.3f}); goal <= 0.05: {verdict('peer_ratio')}.",
        ]
    else:
        lines.append(f"Peer: skipped: {peer['note']}.")
    return "\n".join(lines)


def _user_path_lines(result: dict) -> list[str]:
    user = result.get("user_path")
    if not user:
        return []
    lines = [
        f"The user's path: `floorbench map CAPTURE --mode fast` on the same capture, "
        f"{len(user['runs'])} whole processes one after the other (per-frame figures from each "
        "run's map.json; \"outside frames\" is interpreter start, imports and writing the "
        "outputs):",
        "",
        "| run | frame median ms | first frame ms | read median ms | process wall s | "
        "process CPU s | outside frames s | minor page faults |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for k, r in enumerate(user["runs"]):
        lines.append(f"| {k} | {1000 * r['frame_median_s']:.1f} | {1000 * r['first_frame_s']:.1f} "
                     f"| {1000 * r['read_median_s']:.1f} | {r['process_wall_s']:.2f} | "
                     f"{r['process_cpu_s']:.2f} | {r['outside_frames_s']:.2f} | "
                     f"{r['minor_page_faults']} |")
    return lines + [""]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", required=True, help="where to write the result")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--user-runs", type=int, default=3,
                        help="whole `floorbench map --mode fast` processes to time (default 3)")
    args = parser.parse_args(argv)
    result = bench_mapping(args.repeats, args.seed, args.user_runs)
    Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
