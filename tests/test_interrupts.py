"""A writing command killed part way leaves the previous complete output or none, and its next
run leaves no stale temporary (issues 10 and 15): capture, map, score, import-depth, sweep, run.

Each test makes an earlier output, starts the command again in a subprocess, kills it at a
point (SIGKILL unless named), checks the output, then runs the command to the end and checks
that no ``.NAME.*.tmp`` is left beside it, a planted one of a dead process included.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

DEAD_PID = 999_999_999  # above any PID the kernel hands out


def cli(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "eval.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=600, **kw)


def ok(*args) -> None:
    """Run a command to the end in this process (faster than a fresh interpreter)."""
    from eval.cli import main

    assert main([str(a) for a in args]) == 0


def start(*args, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "eval.cli", *map(str, args)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, **kw)


def finish(proc: subprocess.Popen) -> str:
    """Wait for a signalled process; its stderr."""
    _, stderr = proc.communicate(timeout=60)
    return stderr


def wait_for(condition, timeout_s: float = 60.0, step_s: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(step_s)
    return False


def temp_siblings(target: Path) -> list[Path]:
    return sorted(p for p in target.parent.glob(f".{target.name}.*")
                  if p.name.endswith(".tmp") or p.name.endswith(".old"))


def plant_stale(target: Path) -> Path:
    """A temporary folder of a writer of ``target`` that died (its PID is gone)."""
    stale = target.parent / f".{target.name}.{DEAD_PID}-abcd1234.tmp"
    stale.mkdir()
    (stale / "half.bin").write_bytes(b"\0" * 1000)
    return stale


def tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def frames_written(target: Path) -> bool:
    return any(len(list(t.glob("frames/*.ply"))) >= 2 for t in temp_siblings(target))


# ----------------------------------------------------------------------------- capture

@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT, signal.SIGTERM])
def test_killed_capture_leaves_no_capture(tmp_path, sig):
    target = tmp_path / "capture"
    proc = start("capture", "classroom", "--out", target)
    assert wait_for(lambda: frames_written(target)), "capture never started writing frames"
    proc.send_signal(sig)
    stderr = finish(proc)
    assert proc.returncode != 0
    assert not target.exists()
    if sig != signal.SIGKILL:  # a clean interrupt also removes its temporary folder
        assert temp_siblings(target) == []
        assert "Traceback" not in stderr


@pytest.mark.slow
def test_killed_capture_keeps_the_previous_complete_capture(tmp_path):
    target = tmp_path / "capture"
    ok("capture", "corner", "--resolution", "160x120", "--out", target)
    before = tree(target)
    proc = start("capture", "classroom", "--out", target)
    assert wait_for(lambda: frames_written(target))
    proc.kill()
    finish(proc)
    assert tree(target) == before
    assert temp_siblings(target) != []  # SIGKILL: nothing could clean up ...
    ok("capture", "corner", "--resolution", "80x60", "--out", target)
    assert temp_siblings(target) == []  # ... until the next capture there
    assert json.loads((target / "capture.json").read_text())["sensor"]["width"] == 80


# ----------------------------------------------------------------------------- map

@pytest.fixture(scope="module")
def small_capture(tmp_path_factory):
    cap = tmp_path_factory.mktemp("interrupts") / "cap"
    ok("capture", "corner", "--resolution", "160x120", "--out", cap)
    return cap


@pytest.mark.slow
def test_killed_map_leaves_the_previous_map_whole_or_none(small_capture, tmp_path):
    """An old map with artifacts.npz at 5 cm pixels; a new one at 10 cm killed mid-mapping
    and, in a second trial, as its folder is swapped in: never a new file beside an old one."""
    target = tmp_path / "map"
    proc = start("map", small_capture, "--faces", 1000, "--out", target)
    time.sleep(1.0)
    proc.kill()
    finish(proc)
    assert not target.exists()

    ok("map", small_capture, "--faces", 1000, "--artifacts", "--out", target)
    old = tree(target)
    assert sorted(old) == ["artifacts.npz", "map.json", "map.png"]

    def swapping() -> bool:
        return bool(temp_siblings(target)) or proc.poll() is not None

    for kill_when in ("mid-way", "at the swap"):
        proc = start("map", small_capture, "--faces", 1000, "--pixel-size", 0.1, "--out", target)
        if kill_when == "mid-way":
            time.sleep(1.0)
        else:
            wait_for(swapping, step_s=0.001)
        proc.kill()
        finish(proc)
        now = tree(target)
        if now != old:  # the new map, complete and alone
            assert sorted(now) == ["map.json", "map.png"], kill_when
            assert json.loads(now["map.json"])["raster"]["pixel_size_m"] == 0.1
    stale = plant_stale(target)
    ok("map", small_capture, "--mode", "fast", "--out", target)
    assert temp_siblings(target) == [] and not stale.exists()


# ----------------------------------------------------------------------------- score

@pytest.mark.slow
def test_killed_score_leaves_the_previous_metrics(small_capture, tmp_path):
    the_map = tmp_path / "map"
    ok("map", small_capture, "--mode", "fast", "--out", the_map)
    ok("score", small_capture, the_map)
    metrics = the_map / "metrics.json"
    before = metrics.read_bytes()
    proc = start("score", small_capture, the_map)
    time.sleep(2.0)  # importing and scoring take longer
    proc.kill()
    finish(proc)
    json.loads(metrics.read_bytes())  # complete, whichever it is
    stale = the_map / f".metrics.json.{DEAD_PID}-abcd1234.tmp"
    stale.write_bytes(b'{"half')
    ok("score", small_capture, the_map)
    assert not stale.exists() and [p.name for p in the_map.iterdir() if p.name.startswith(".")] \
        == []
    assert metrics.read_bytes() == before  # same inputs, same seed: the same metrics


# ----------------------------------------------------------------------------- import-depth

@pytest.mark.slow
def test_killed_import_keeps_the_previous_capture(tmp_path):
    from PIL import Image

    depth = tmp_path / "depth"
    depth.mkdir()
    yy, xx = np.mgrid[0:240, 0:320]
    for k in range(60):
        Image.fromarray((1000 + 2 * xx + yy + k).astype(np.uint16)).save(depth / f"{k:04d}.png")
    args = ["--depth-scale", 1000, "--intrinsics", 280, 280, 160, 120, "--size", "320x240"]
    target = tmp_path / "cap"
    ok("import-depth", depth / "0000.png", *args, "--out", target)
    before = tree(target)
    proc = start("import-depth", depth, *args, "--out", target)
    assert wait_for(lambda: frames_written(target))
    proc.kill()
    finish(proc)
    assert tree(target) == before
    ok("import-depth", depth / "0001.png", *args, "--out", target)
    assert temp_siblings(target) == []


# ----------------------------------------------------------------------------- sweep

def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead, only not yet reaped
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def _children(pid: int) -> list[int]:
    """The PIDs whose parent is ``pid`` (Linux /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    found.append(int(entry.name))
            except (OSError, ValueError, IndexError):
                pass
    return found


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_killed_sweep_takes_its_workers_along_and_resumes(tmp_path, monkeypatch):
    sweep = tmp_path / "s.toml"
    sweep.write_text('name = "kill"\n[base]\nscene = "corner"\nsensor = {resolution = "80x60"}\n'
                     'pipeline = {decimation = {target_faces = 800}}\n[grid]\nseed = "0..1"\n')
    out = tmp_path / "out"
    env = {**os.environ, "TMPDIR": str(tmp_path)}  # the cells' temporary folders, to count
    proc = start("sweep", sweep, "--out", out, "--workers", 1, "--quiet", "--no-plots",
                 env=env, start_new_session=True)
    assert wait_for(lambda: len(_children(proc.pid)) >= 1 and
                    any(tmp_path.glob("floorbench-cell-*")), timeout_s=120)
    workers = _children(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)
    finish(proc)
    # the workers notice within a second or two and end; none outlives its parent for long
    assert wait_for(lambda: not any(_alive(pid) for pid in workers), timeout_s=20,
                    step_s=0.1), [pid for pid in workers if _alive(pid)]
    lines = (out / "results.jsonl").read_bytes().splitlines() if \
        (out / "results.jsonl").exists() else []
    assert all(json.loads(line)["status"] == "ok" for line in lines)
    import tempfile

    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    ok("sweep", sweep, "--out", out, "--workers", 1, "--quiet", "--no-plots")
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert len({r["hash"] for r in records}) == 2
    assert list(tmp_path.glob("floorbench-cell-*")) == []   # a killed worker's folder too
    assert [p.name for p in out.iterdir() if p.name.endswith(".tmp")] == []


# ----------------------------------------------------------------------------- run

@pytest.mark.slow
def test_killed_run_keeps_the_previous_run_whole(tmp_path):
    target = tmp_path / "exp1"
    args = ["run", "exp1", "--resolution", "80x60", "--no-report", "--out", target]
    ok(*args)
    before = tree(target)
    assert "capture/capture.json" in before and "metrics.json" in before
    proc = start(*args[:-2], "--seed", 5, "--out", target)
    assert wait_for(lambda: any(t.glob("capture/frames/*.ply") for t in temp_siblings(target)))
    proc.kill()
    finish(proc)
    assert tree(target) == before
    stale = plant_stale(target)
    ok(*args)
    assert temp_siblings(target) == [] and not stale.exists()
    # the finished run names where it ended up, not its temporary folder
    the_map = json.loads((target / "map" / "map.json").read_text())
    assert Path(the_map["capture_dir"]) == target / "capture"
