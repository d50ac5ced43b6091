"""Killing ``capture`` or ``map`` part way leaves the previous complete output or none (issue 10)."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def start(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "eval.cli", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen) -> str:
    """Wait for a signalled process; its stderr."""
    _, stderr = proc.communicate(timeout=60)
    return stderr


def wait_for(condition, timeout_s: float = 60.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return False


def temp_siblings(target: Path) -> list[Path]:
    return [p for p in target.parent.glob(f".{target.name}*") if p.name.endswith(".tmp")]


def frames_written(target: Path) -> bool:
    return any(len(list(t.glob("frames/*.ply"))) >= 2 for t in temp_siblings(target))


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_killed_capture_leaves_no_capture(tmp_path, sig):
    target = tmp_path / "capture"
    proc = start("capture", "classroom", "--out", str(target))
    assert wait_for(lambda: frames_written(target)), "capture never started writing frames"
    proc.send_signal(sig)
    stderr = finish(proc)
    assert proc.returncode != 0
    assert not target.exists()
    if sig == signal.SIGINT:  # a clean interrupt also removes its temporary folder
        assert temp_siblings(target) == []
        assert "Traceback" not in stderr


@pytest.mark.slow
def test_killed_capture_keeps_the_previous_complete_capture(tmp_path):
    target = tmp_path / "capture"
    done = subprocess.run([sys.executable, "-m", "eval.cli", "capture", "corner", "--resolution",
                           "160x120", "--out", str(target)], capture_output=True, timeout=120)
    assert done.returncode == 0
    before = (target / "capture.json").read_text()
    proc = start("capture", "classroom", "--out", str(target))
    assert wait_for(lambda: frames_written(target))
    proc.kill()
    finish(proc)
    assert (target / "capture.json").read_text() == before
    manifest = json.loads(before)
    assert all((target / f["file"]).is_file() for f in manifest["frames"])


@pytest.mark.slow
def test_killed_map_leaves_the_previous_map_or_none(tmp_path):
    capture = tmp_path / "capture"
    done = subprocess.run([sys.executable, "-m", "eval.cli", "capture", "classroom", "--out",
                           str(capture)], capture_output=True, timeout=300)
    assert done.returncode == 0
    target = tmp_path / "map"
    proc = start("map", str(capture), "--out", str(target))
    time.sleep(3.0)  # mapping seven full frames takes well over this
    proc.kill()
    finish(proc)
    assert not (target / "map.json").exists()

    done = subprocess.run([sys.executable, "-m", "eval.cli", "map", str(capture), "--out",
                           str(target), "--faces", "1000"], capture_output=True, timeout=300)
    assert done.returncode == 0
    before = (target / "map.json").read_text()
    proc = start("map", str(capture), "--out", str(target))
    time.sleep(3.0)
    proc.kill()
    finish(proc)
    assert (target / "map.json").read_text() == before
    json.loads(before)
