"""The sensor suite's user path: whole ``floorbench capture`` processes (issue 18).

The sensor suite's stage table times one frame inside a warm process. A user runs
``floorbench capture classroom --out DIR`` (no noise, ray cast: the defaults) or adds
``--noise kinect-v1-real`` and ``--renderer gl``; each such process also pays for starting Python
and MuJoCo, building the renderer, the first frame's one-off costs (the noise's imports, the first
GL frame), the ground truth and the manifest. This module times those processes for the
classroom's 7-pose trajectory:

- ``process_wall_s`` (``process_cpu_s``): what the user waits for 7 frames (user + system CPU,
  all threads); ``frames_per_s = 7 / process_wall_s``;
- ``per_frame_s`` (``per_frame_cpu_s``): what one more frame costs inside the user's process:
  the child runs the CLI's own ``main`` with :func:`sim.capture.write_grid_ply` wrapped to note
  the clock (wall and process CPU) as each frame's PLY is handed to the capture's background
  writer (:class:`kinect_model.atomic.FolderWriter`, which writes and syncs it while the next
  frame is computed; a frame waits for it when it is behind), and a frame's cost is the
  time from the previous frame's PLY to its own (frames 2 to 7: render, noise, mesh, PLY,
  progress bar); the median over the frames, then over the processes;
- ``startup_s = process_wall_s - 7 per_frame_s``: the fixed cost of a capture process (with the
  wait, before the folder is swapped in, for the writer's last files to be on disk).

Session 4 took "one more frame" as the difference of two processes' walls (7 poses minus a 1-pose
copy, over 6): on a shared machine the walls of three processes spread over more than six frames
cost (its gl row: 1-pose processes of 3.08 / 3.81 / 3.38 s), which gave 46 ms against the stage
table's 150; the frames' own clocks do not depend on what the rest of the process did.

Configurations run one after the other within each repeat (interleaved), so a change in the
machine's load hits all alike. ``cwd`` selects the code: the bench passes this checkout's root;
an A/B against an older commit passes that worktree's root (whose ``floorbench capture`` is run).
"""

from __future__ import annotations

import itertools
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["CAPTURE_CONFIGS", "bench_capture_processes", "capture_markdown"]

#: (label, extra ``floorbench capture`` arguments): the defaults, then issue 18's full model on
#: each depth backend.
CAPTURE_CONFIGS = (
    ("defaults (no noise, raycast)", ()),
    ("kinect-v1-real, raycast", ("--noise", "kinect-v1-real")),
    ("kinect-v1-real, gl", ("--noise", "kinect-v1-real", "--renderer", "gl")),
)

_ROOT = Path(__file__).resolve().parent.parent

#: The child: ``floorbench capture ARGS`` through the CLI's ``main``, noting (wall, CPU) after
#: each frame's PLY into the JSON file named by argv[1].
_CHILD = """
import json, sys, time
import sim.capture
_write, _stamps = sim.capture.write_grid_ply, []
def _noted(*args, **kwargs):
    result = _write(*args, **kwargs)
    _stamps.append((time.perf_counter(), time.process_time()))
    return result
sim.capture.write_grid_ply = _noted
from eval.cli import main
code = main(sys.argv[2:])
with open(sys.argv[1], "w") as handle:
    json.dump(_stamps, handle)
sys.exit(code)
"""


def _timed_capture(args: list[str], out: Path, cwd: Path) -> tuple[float, float, list]:
    """Wall and CPU seconds (user + system) of one ``floorbench capture`` child process, and
    its frames' ``(wall, CPU)`` clock readings as each PLY was written."""
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as handle:
        stamps_path = Path(handle.name)
    try:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", _CHILD, str(stamps_path), "capture", *args,
                        "--out", str(out), "--force"], check=True, capture_output=True,
                       cwd=cwd)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        stamps = json.loads(stamps_path.read_text())
    finally:
        stamps_path.unlink(missing_ok=True)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return wall, cpu, stamps


def bench_capture_processes(tmp: str | os.PathLike, runs: int = 3, *, scene: str = "classroom",
                            configs=CAPTURE_CONFIGS, cwd: str | os.PathLike | None = None,
                            skip: tuple[str, ...] = ()) -> dict:
    """Time whole ``floorbench capture`` processes per configuration (see the module docstring).

    Parameters
    ----------
    tmp : path
        A scratch folder (captures are written and replaced there).
    runs : int, >= 1
        Processes per configuration; the medians are reported.
    scene : str
        Built-in scene; its first trajectory (at least 2 poses).
    configs : sequence of (label, tuple of str)
    cwd : path, optional
        Root of the checkout whose code runs (this one by default).
    skip : tuple of str
        Labels not to run (e.g. the gl rows where no OpenGL context can be made).

    Returns
    -------
    dict
        ``{"scene", "n_frames", "runs", "rows": [{"config", "args", "process_wall_s",
        "process_cpu_s", "per_frame_s", "per_frame_cpu_s", "startup_s", "frames_per_s",
        "all_process_wall_s", "all_per_frame_s"}, ...]}``, seconds.
    """
    from scenes.builtin import get_scene

    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs!r}")
    tmp = Path(tmp)
    cwd = Path(cwd) if cwd is not None else _ROOT
    n_frames = len(get_scene(scene).trajectory(None).poses)
    if n_frames < 2:
        raise ValueError(f"scene {scene!r}'s trajectory has {n_frames} pose; one more frame "
                         "needs at least 2")
    configs = [(label, tuple(extra)) for label, extra in configs if label not in skip]
    times = {label: {"wall": [], "cpu": [], "frame": [], "frame_cpu": []}
             for label, _ in configs}
    for _ in range(runs):
        for k, (label, extra) in enumerate(configs):
            wall, cpu, stamps = _timed_capture([scene, *extra], tmp / f"capture_{k}", cwd)
            if len(stamps) != n_frames:
                raise RuntimeError(f"bench: the capture wrote {len(stamps)} frame PLYs through "
                                   f"sim.capture.write_grid_ply, expected {n_frames}")
            steps = [(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(stamps)]
            times[label]["wall"].append(wall)
            times[label]["cpu"].append(cpu)
            times[label]["frame"].append(statistics.median(s[0] for s in steps))
            times[label]["frame_cpu"].append(statistics.median(s[1] for s in steps))
    rows = []
    for label, extra in configs:
        wall = statistics.median(times[label]["wall"])
        per_frame = statistics.median(times[label]["frame"])
        rows.append({"config": label, "args": list(extra), "process_wall_s": wall,
                     "process_cpu_s": statistics.median(times[label]["cpu"]),
                     "per_frame_s": per_frame,
                     "per_frame_cpu_s": statistics.median(times[label]["frame_cpu"]),
                     "startup_s": wall - n_frames * per_frame,
                     "frames_per_s": n_frames / wall,
                     "all_process_wall_s": times[label]["wall"],
                     "all_per_frame_s": times[label]["frame"]})
    return {"scene": scene, "n_frames": n_frames, "runs": runs, "rows": rows}


def capture_markdown(result: dict) -> list[str]:
    """The user-path table's lines for the sensor section of BENCHMARKS.md."""
    n = result["n_frames"]
    lines = [
        (f"The user's path: whole `floorbench capture {result['scene']} --out DIR [options]` "
         f"processes ({n} poses), median of {result['runs']} processes per row, the rows "
         "interleaved. One more frame: inside each process, the time from one frame's PLY "
         f"handed to the capture's background writer to the next's (frames 2 to {n}; median "
         "over the frames, then the processes), wall and (in brackets) the process's CPU; "
         f"startup = process wall - {n} frames (it holds the wait for the last files to be "
         "on disk before the folder is swapped in)."),
        "",
        ("| capture options | process wall s (CPU s) | frames / s | one more frame ms "
         "(CPU ms) | startup s |"),
        "|---|---|---|---|---|",
    ]
    for row in result["rows"]:
        cpu = row.get("per_frame_cpu_s")
        cpu_text = f" ({1000 * cpu:.0f})" if cpu is not None else ""
        lines.append(f"| {row['config']} | {row['process_wall_s']:.2f} "
                     f"({row['process_cpu_s']:.2f}) | {row['frames_per_s']:.2f} | "
                     f"{1000 * row['per_frame_s']:.0f}{cpu_text} | {row['startup_s']:.2f} |")
    return lines
