"""Acceptance (issue 9): a sweep killed half way finishes the rest when re-run, line for line."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SWEEP = """
name = "resume"
[base]
scene = "corner"
sensor = {resolution = "80x60", min_range_m = 0.35, max_range_m = 8.0}
noise = {name = "gaussian", sigma_m = 0.002}
pipeline = {decimation = {target_faces = 300}}
[grid]
seed = "0..5"
"""


def sweep_command(sweep: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "eval.cli", "sweep", str(sweep), "--out", str(out),
            "--workers", "1", "--quiet", "--no-plots"]


def n_lines(path: Path) -> int:
    return len(path.read_bytes().splitlines()) if path.exists() else 0


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_killed_sweep_resumes_without_redoing_or_duplicating(tmp_path, sig):
    """SIGKILL: a lost machine (plus a torn last line); SIGINT: Ctrl-C (exit 130, clean)."""
    sweep = tmp_path / "resume.toml"
    sweep.write_text(SWEEP)
    out = tmp_path / "out"
    results = out / "results.jsonl"
    # its own session, so that the kill takes the worker processes too (as a lost machine would)
    proc = subprocess.Popen(sweep_command(sweep, out), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 120
    while n_lines(results) < 2 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.02)
    os.killpg(proc.pid, sig)
    _, stderr = proc.communicate(timeout=60)
    first = results.read_bytes()
    n_first = len(first.splitlines())
    assert 2 <= n_first < 6, "the sweep should have been killed half way"
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and b"run the same command again" in stderr
        assert first.endswith(b"\n")
    else:
        with open(results, "ab") as handle:  # as if the kill had landed in mid-line
            handle.write(b'{"schema_version":1,"hash":"0123456789abcdef","par')

    done = subprocess.run(sweep_command(sweep, out), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{n_first} cells skipped (finished before), {6 - n_first} run now" in done.stdout
    final = results.read_bytes()
    assert final.startswith(first)  # finished cells were not redone nor rewritten
    lines = final.decode().splitlines()
    hashes = [json.loads(line)["hash"] for line in lines]  # no torn line left
    assert len(hashes) == 6 and len(set(hashes)) == 6
    assert sorted(json.loads(line)["params"]["seed"] for line in lines) == list(range(6))
    assert "0123456789abcdef" not in hashes

    again = subprocess.run(sweep_command(sweep, out), capture_output=True, text=True,
                           timeout=300)
    assert again.returncode == 0 and results.read_bytes() == final  # nothing left to do
