"""Entrants side by side (eval/entrants.py) and the leaderboard (eval/leaderboard.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from eval.cli import main
from eval.entrants import ENTRANTS, EntrantMap, get_entrant, register, run_entrant
from eval.leaderboard import (
    capture_key,
    leaderboard_cells,
    markdown_table,
    run_entrant_cell,
    summarise,
)
from eval.sweep import cell_hash

SENSOR = {"resolution": "160x120"}


def _truth_entrant(capture_dir: Path, out_dir: Path, *, seed: int = 0) -> EntrantMap:
    """A perfect mapper: the capture's own observed floor, world frame."""
    data = json.loads((capture_dir / "ground_truth.geojson").read_text())
    feature = next(f for f in data["features"]
                   if f["properties"] == {"name": "observed_floor"})
    path = out_dir / "floor.geojson"
    path.write_text(json.dumps(feature))
    return EntrantMap(path, map_frame="world")


@pytest.fixture(scope="module")
def board(tmp_path_factory) -> Path:
    """One leaderboard folder for the module: the corner's capture is made once."""
    return tmp_path_factory.mktemp("board")


@pytest.fixture()
def truth_entrant():
    register("truth", _truth_entrant, description="the ground truth itself")
    yield "truth"
    ENTRANTS.pop("truth", None)


def test_cells_nest_entrants_inside_one_capture():
    cells = leaderboard_cells(["floorbench", "octomap"], ["corner", "l_room"],
                              ["none", "kinect"], [0, 1], sensor=SENSOR)
    assert len(cells) == 2 * 2 * 2 * 2
    assert len({cell_hash(c) for c in cells}) == 16
    assert len({capture_key(c) for c in cells}) == 8          # entrants share a capture
    assert cells[0]["entrant"] == "floorbench" and cells[1]["entrant"] == "octomap"
    assert capture_key(cells[0]) == capture_key(cells[1])
    assert cells[0]["sensor"]["width"] == 160 and cells[0]["scene"] == "corner-v1"
    with pytest.raises(ValueError, match="entrant must be one of"):
        leaderboard_cells(["nobody"], ["corner"], ["none"], [0])
    # a preset keeps its own name in the tables, though its model is named "kinect" too
    from kinect_model.noise import NOISE_PRESETS

    if "kinect-v1-real" in NOISE_PRESETS:
        pair = leaderboard_cells(["octomap"], ["corner"], ["kinect", "kinect-v1-real"], [0])
        records = [{"params": c, "status": "failed", "metrics": {}} for c in pair]
        assert [r["noise"] for r in summarise(records)] == ["kinect", "kinect-v1-real"]


def test_a_perfect_entrant_scores_zero_and_floorbench_close(truth_entrant, board):
    cell = leaderboard_cells([truth_entrant], ["corner"], ["none"], [0], sensor=SENSOR)[0]
    record = run_entrant_cell(cell, str(board))
    assert record["status"] == "ok", record["error"]
    metrics = record["metrics"]
    assert metrics["boundary_error_cm"] == pytest.approx(0.0, abs=1e-6)
    assert metrics["iou"] == pytest.approx(1.0)
    assert metrics["n_frames"] == 3
    assert (board / record["map"]["path"]).is_file()
    fast = dict(cell, entrant="floorbench-fast")
    record = run_entrant_cell(fast, str(board))               # reuses the capture
    assert record["timings_s"]["capture"] < 1.0
    assert record["metrics"]["iou"] > 0.8
    assert 0 < record["metrics"]["boundary_error_cm"] < 3.0
    # its map file, read back through score --map, scores as floorbench scores its own map
    from eval.score import score_capture_map

    native = score_capture_map(board / record["map"]["capture"],
                               board / "cells" / record["hash"] / "map")
    assert record["metrics"]["boundary_error_cm"] == pytest.approx(native.boundary_error_cm,
                                                                   abs=1e-6)
    assert record["metrics"]["iou"] == pytest.approx(native.iou, abs=1e-9)


def test_a_failing_entrant_is_recorded_not_raised(tmp_path):
    def broken(capture_dir, out_dir, *, seed=0):
        raise RuntimeError("no floor for me")

    register("broken", broken)
    try:
        cell = leaderboard_cells(["broken"], ["corner"], ["none"], [0], sensor=SENSOR)[0]
        record = run_entrant_cell(cell)
    finally:
        ENTRANTS.pop("broken")
    assert record["status"] == "failed"
    assert record["error"]["message"] == "no floor for me"


def test_summary_mean_and_spread():
    def record(entrant, seed, error, status="ok"):
        return {"params": {"scene": "s", "noise": {"name": "none"}, "entrant": entrant,
                           "seed": seed}, "status": status,
                "metrics": {"boundary_error_cm": error, "iou": 0.5, "false_floor_m2": 0.0,
                            "time_per_frame_s": 0.1} if status == "ok" else {}}

    rows = summarise([record("a", 0, 1.0), record("a", 1, 3.0), record("b", 0, 0.5),
                      record("b", 1, None, status="failed")])
    a, b = rows
    assert (a["entrant"], a["n"], a["failed"]) == ("a", 2, 0)
    assert a["boundary_error_cm"] == {"mean": 2.0, "std": pytest.approx(np.sqrt(2.0))}
    assert (b["n"], b["failed"], b["boundary_error_cm"]) == (1, 1, {"mean": 0.5, "std": 0.0})
    table = markdown_table(rows)
    overall = table.split("Per scene")[0]
    assert overall.index("| none | b |") < overall.index("| none | a |")   # ranked
    assert "| s | none | a | 2 | 2.00 ± 1.41 |" in table
    assert "1 (1 failed)" in table


def test_entrants_need_their_extras():
    assert set(ENTRANTS) >= {"floorbench", "floorbench-fast", "open3d", "octomap"}
    assert get_entrant("floorbench").unavailable() is None
    register("needs-missing", _truth_entrant, requires=("no_such_module_xyz",), extra="xyz")
    try:
        assert get_entrant("needs-missing").unavailable() == \
            "needs no_such_module_xyz: pip install 'floorbench[xyz]'"
        with pytest.raises(ValueError, match="cannot run here"):
            run_entrant("needs-missing", ".", ".")
    finally:
        ENTRANTS.pop("needs-missing")


@pytest.mark.parametrize("name", ["open3d", "octomap"])
def test_library_entrants_map_the_corner(name, board):
    entrant = get_entrant(name)
    if entrant.unavailable() is not None:
        pytest.skip(f"{name}: {entrant.unavailable()}")
    cell = leaderboard_cells([name], ["corner"], ["none"], [0], sensor=SENSOR)[0]
    record = run_entrant_cell(cell, str(board))
    assert record["status"] == "ok", record["error"]
    # both see most of the true floor and map nothing outside the free floor
    assert record["metrics"]["recall"] > 0.5
    assert record["metrics"]["false_floor_m2"] < 0.05


def test_leaderboard_command_resumes_and_writes_tables(board, capsys):
    out = board                      # the capture the tests above made is reused
    args = ["leaderboard", "--out", str(out), "--entrants", "floorbench-fast",
            "--scenes", "corner", "--noise", "none", "--seeds", "0",
            "--resolution", "160x120", "--workers", "1", "--quiet"]
    # the folder holds the tests' captures and cells but no results.jsonl yet: --force once
    assert main(args + ["--force"]) == 0
    text = capsys.readouterr().out
    assert "| none | floorbench-fast | 1 |" in text
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert [r["status"] for r in records] == ["ok"]
    assert (out / "figures" / "corner-v1_none.png").is_file()
    page = (out / "leaderboard.html").read_text()
    assert "<img src='figures/corner-v1_none.png'" in page and "floorbench-fast" in page
    assert main(args) == 0                                      # everything already there
    assert "0 cells run, 1 skipped" in capsys.readouterr().out
    assert main(["leaderboard", "--out", str(out), "--entrants", "nobody"]) == 2
    foreign = out.parent / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert main(["leaderboard", "--out", str(foreign), "--entrants", "floorbench-fast"]) == 2
    assert "not a leaderboard folder" in capsys.readouterr().err


def test_an_entrant_from_another_module_is_found_by_a_fresh_worker(board, tmp_path,
                                                                     monkeypatch):
    import sys

    (tmp_path / "my_entrant.py").write_text(
        "import json\n"
        "from eval.entrants import EntrantMap, register\n"
        "def run(capture_dir, out_dir, *, seed=0):\n"
        "    data = json.loads((capture_dir / 'ground_truth.geojson').read_text())\n"
        "    path = out_dir / 'floor.geojson'\n"
        "    path.write_text(json.dumps(data['features'][1]))\n"
        "    return EntrantMap(path)\n"
        "register('mine', run)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import my_entrant  # noqa: F401

    cell = leaderboard_cells(["mine"], ["corner"], ["none"], [0], sensor=SENSOR)[0]
    assert cell["entrant_module"] == "my_entrant"
    ENTRANTS.pop("mine")                      # as a worker that never imported it
    sys.modules.pop("my_entrant")
    try:
        record = run_entrant_cell(cell, str(board))
        assert record["status"] == "ok", record["error"]
        assert record["metrics"]["iou"] == pytest.approx(1.0)
    finally:
        ENTRANTS.pop("mine", None)
        sys.modules.pop("my_entrant", None)
