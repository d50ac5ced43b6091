"""``floorbench bench`` never overwrites a file that is not its own (the output rule, issue 15).

``--out`` (markdown) and ``--json`` are single files the bench rewrites, keeping the other
suites' sections; an existing file that is not an earlier bench output is refused before any
suite runs (one line, exit code 2) unless ``--force`` is given.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from eval.cli import main
from eval.commands.bench import (
    _replace_section,
    check_bench_outputs,
    is_bench_json,
    is_bench_markdown,
)
from eval.outputs import OutputError

ROOT = Path(__file__).resolve().parent.parent


def _one_line_refusal(capsys, *args) -> str:
    code = main([str(a) for a in args])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_bench_refuses_a_markdown_file_that_is_not_its_own(tmp_path, capsys):
    notes = tmp_path / "NOTES.md"
    notes.write_text("# My notes\n\nnot a benchmark\n")
    line = _one_line_refusal(capsys, "bench", "--suite", "sensor", "--out", notes,
                             "--json", tmp_path / "b.json")
    assert "--out" in line and "NOTES.md" in line and "--force" in line
    assert notes.read_text() == "# My notes\n\nnot a benchmark\n"
    assert not (tmp_path / "b.json").exists()


def test_bench_refuses_a_json_file_that_is_not_its_own(tmp_path, capsys):
    data = tmp_path / "data.json"
    data.write_text(json.dumps({"rows": [1, 2, 3]}))
    line = _one_line_refusal(capsys, "bench", "--suite", "env", "--out", tmp_path / "B.md",
                             "--json", data)
    assert "--json" in line and "data.json" in line
    assert json.loads(data.read_text()) == {"rows": [1, 2, 3]}
    assert not (tmp_path / "B.md").exists()


def test_bench_refuses_a_folder_and_one_file_for_both(tmp_path):
    with pytest.raises(OutputError, match="is a folder"):
        check_bench_outputs(tmp_path, tmp_path / "b.json")
    with pytest.raises(ValueError, match="the same file"):
        check_bench_outputs(tmp_path / "x", tmp_path / "x")


def test_earlier_bench_outputs_and_new_files_are_accepted(tmp_path):
    md, js = tmp_path / "B.md", tmp_path / "b.json"
    assert check_bench_outputs(md, js) == (md, js)              # new files
    md.write_text(_replace_section("", "sensor", "## Sensor\n\nnumbers"))
    js.write_text(json.dumps({"sensor": {"suite": "sensor", "median_s": {}}}))
    assert is_bench_markdown(md) and is_bench_json(js)
    assert check_bench_outputs(md, js) == (md, js)
    # the project's own BENCHMARKS.md is one
    assert is_bench_markdown(ROOT / "BENCHMARKS.md")
    # an empty markdown file holds nothing to lose; an empty or foreign JSON object is not one
    md.write_text("")
    assert is_bench_markdown(md)
    for text in ("{}", "[]", '{"sensor": 1}', '{"sensor": {}, "other": {}}', "not json"):
        js.write_text(text)
        assert not is_bench_json(js), text


def test_force_lets_the_bench_replace_another_file(tmp_path):
    notes, data = tmp_path / "NOTES.md", tmp_path / "data.json"
    notes.write_text("# My notes\n")
    data.write_text("[1, 2]")
    with pytest.raises(OutputError, match="refusing to overwrite"):
        check_bench_outputs(notes, tmp_path / "b.json")
    assert check_bench_outputs(notes, data, force=True) == (notes, data)


def test_the_user_path_times_each_frame_inside_a_real_capture_process(tmp_path):
    # the corner's 3 poses at 80x60: the CLI's own capture, its frames' clocks noted as each PLY
    # is written (one more frame = frame 2 -> 3 and 1 -> 2), the capture folder complete
    from eval.bench_capture import bench_capture_processes, capture_markdown

    result = bench_capture_processes(tmp_path, 1, scene="corner",
                                     configs=(("small", ("--resolution", "80x60")),))
    assert result["n_frames"] == 3 and result["runs"] == 1
    (row,) = result["rows"]
    assert 0 < row["per_frame_s"] < row["process_wall_s"]
    assert row["per_frame_cpu_s"] > 0 and row["process_cpu_s"] > 0
    assert row["startup_s"] == pytest.approx(row["process_wall_s"] - 3 * row["per_frame_s"])
    assert len(list((tmp_path / "capture_0" / "frames").glob("*.ply"))) == 3
    lines = capture_markdown(result)
    assert lines[-1].startswith("| small | ") and lines[-1].count("|") == 6
