"""The sensor suite's user path: whole ``floorbench capture`` processes (issue 18).

The sensor suite's stage table times one frame inside a warm process. A user runs
``floorbench capture classroom --out DIR`` (no noise, ray cast: the defaults) or adds
``--noise kinect-v1-real`` and ``--renderer gl``; each such process also pays for starting Python
and MuJoCo, building the renderer, the ground truth and the manifest. This module times those
processes: the whole process for the classroom's 7-pose trajectory, and the same process for a
1-pose copy of it (``--scene-file``), so that

- ``process_wall_s``: what the user waits for 7 frames; ``frames_per_s = 7 / process_wall_s``;
- ``per_frame_s = (wall(7 poses) - wall(1 pose)) / 6``: what one more frame costs a capture (the
  figure to hold against the stage table's total);
- ``per_frame_cpu_s``: the same difference of the processes' CPU time (user + system, all
  threads). On a shared machine the wall-clock difference of a few processes is noisy: the
  1-pose processes' walls spread over more than the six frames cost (session 4's gl row gave
  3.08 / 3.81 / 3.38 s, so a "46 ms" frame against the stage table's 150), while their CPU
  times agree within a few per cent; the CPU difference is the figure that matches the stage
  table's CPU column;
- ``startup_s = wall(1 pose) - per_frame_s``: the fixed cost of a capture process.

Configurations run one after the other within each repeat (interleaved), so a change in the
machine's load hits all alike. ``cwd`` selects the code: the bench passes this checkout's root;
an A/B against an older commit passes that worktree's root.
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

__all__ = ["CAPTURE_CONFIGS", "bench_capture_processes"]

#: (label, extra ``floorbench capture`` arguments): the defaults, then issue 18's full model on
#: each depth backend.
CAPTURE_CONFIGS = (
    ("defaults (no noise, raycast)", ()),
    ("kinect-v1-real, raycast", ("--noise", "kinect-v1-real")),
    ("kinect-v1-real, gl", ("--noise", "kinect-v1-real", "--renderer", "gl")),
)

_ROOT = Path(__file__).resolve().parent.parent


def _one_pose_scene(scene_name: str, path: Path) -> None:
    from scenes.builtin import get_scene
    from scenes.io import scene_to_dict

    data = scene_to_dict(get_scene(scene_name))
    trajectory = data["trajectories"][0]
    trajectory["poses"] = trajectory["poses"][:1]
    data["trajectories"] = [trajectory]
    path.write_text(json.dumps(data))


def _timed_capture(args: list[str], out: Path, cwd: Path) -> tuple[float, float]:
    """Wall and CPU seconds (user + system) of one ``floorbench capture`` child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "eval.cli", "capture", *args, "--out", str(out),
                    "--force"], check=True, capture_output=True, cwd=cwd)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, ((after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime))


def bench_capture_processes(tmp: str | os.PathLike, runs: int = 3, *, scene: str = "classroom",
                            configs=CAPTURE_CONFIGS, cwd: str | os.PathLike | None = None,
                            skip: tuple[str, ...] = ()) -> dict:
    """Time whole ``floorbench capture`` processes per configuration (see the module docstring).

    Parameters
    ----------
    tmp : path
        A scratch folder (captures are written and replaced there).
    runs : int, >= 1
        Processes per configuration and trajectory length; the medians are reported.
    scene : str
        Built-in scene; its first trajectory.
    configs : sequence of (label, tuple of str)
    cwd : path, optional
        Root of the checkout whose code runs (this one by default).
    skip : tuple of str
        Labels not to run (e.g. the gl rows where no OpenGL context can be made).

    Returns
    -------
    dict
        ``{"scene", "n_frames", "runs", "rows": [{"config", "args", "process_wall_s",
        "process_cpu_s", "one_pose_wall_s", "one_pose_cpu_s", "per_frame_s",
        "per_frame_cpu_s", "startup_s", "frames_per_s", "all_process_wall_s",
        "all_one_pose_wall_s"}, ...]}``, seconds.
    """
    from scenes.builtin import get_scene

    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs!r}")
    tmp = Path(tmp)
    cwd = Path(cwd) if cwd is not None else _ROOT
    n_frames = len(get_scene(scene).trajectory(None).poses)
    one_pose = tmp / f"{scene}_one_pose.json"
    _one_pose_scene(scene, one_pose)
    configs = [(label, tuple(extra)) for label, extra in configs if label not in skip]
    times = {label: {"full": [], "full_cpu": [], "one": [], "one_cpu": []}
             for label, _ in configs}
    for _ in range(runs):
        for k, (label, extra) in enumerate(configs):
            wall, cpu = _timed_capture([scene, *extra], tmp / f"capture_{k}", cwd)
            times[label]["full"].append(wall)
            times[label]["full_cpu"].append(cpu)
            wall, cpu = _timed_capture(["--scene-file", str(one_pose), *extra],
                                       tmp / f"capture_one_{k}", cwd)
            times[label]["one"].append(wall)
            times[label]["one_cpu"].append(cpu)
    rows = []
    for label, extra in configs:
        full = statistics.median(times[label]["full"])
        one = statistics.median(times[label]["one"])
        full_cpu = statistics.median(times[label]["full_cpu"])
        one_cpu = statistics.median(times[label]["one_cpu"])
        per_frame = (full - one) / (n_frames - 1) if n_frames > 1 else float("nan")
        per_frame_cpu = (full_cpu - one_cpu) / (n_frames - 1) if n_frames > 1 else float("nan")
        rows.append({"config": label, "args": list(extra), "process_wall_s": full,
                     "process_cpu_s": full_cpu, "one_pose_cpu_s": one_cpu,
                     "one_pose_wall_s": one, "per_frame_s": per_frame,
                     "per_frame_cpu_s": per_frame_cpu,
                     "startup_s": one - per_frame, "frames_per_s": n_frames / full,
                     "all_process_wall_s": times[label]["full"],
                     "all_one_pose_wall_s": times[label]["one"]})
    return {"scene": scene, "n_frames": n_frames, "runs": runs, "rows": rows}


def capture_markdown(result: dict) -> list[str]:
    """The user-path table's lines for the sensor section of BENCHMARKS.md."""
    n = result["n_frames"]
    lines = [
        (f"The user's path: whole `floorbench capture {result['scene']} --out DIR [options]` "
         f"processes ({n} poses), median of {result['runs']} processes per row, the rows "
         f"interleaved; one more frame = (process for {n} poses - the same process for a "
         f"1-pose copy of the trajectory) / {n - 1}, in wall time and (in brackets) in the "
         "processes' CPU time: on a shared machine the wall-time difference of a few processes "
         "is noisy, the CPU one is the figure to hold against the stage table's CPU total."),
        "",
        ("| capture options | process wall s | frames / s | one more frame ms (CPU ms) | "
         "startup s |"),
        "|---|---|---|---|---|",
    ]
    for row in result["rows"]:
        cpu = row.get("per_frame_cpu_s")
        cpu_text = f" ({1000 * cpu:.0f})" if cpu is not None else ""
        lines.append(f"| {row['config']} | {row['process_wall_s']:.2f} | "
                     f"{row['frames_per_s']:.2f} | {1000 * row['per_frame_s']:.0f}{cpu_text} | "
                     f"{row['startup_s']:.2f} |")
    return lines
