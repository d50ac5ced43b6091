"""``floorbench calibrate`` and ``floorbench realism`` follow the output rule (eval/outputs.py):
they replace only their own earlier output, anything else only with ``--force``, and never
their inputs."""

from __future__ import annotations

import json

import pytest
from test_calibrate import SPEC, _frames, _write_tum

from eval.cli import main
from kinect_model.noise import NoNoise

INTRINSICS = [str(v) for v in SPEC.intrinsics]


@pytest.fixture(scope="module")
def tum(tmp_path_factory):
    folder = tmp_path_factory.mktemp("real") / "tum"
    _write_tum(folder, _frames(NoNoise()))
    return folder


def _calibrate(tum, out, *extra):
    return main(["calibrate", str(tum), "--intrinsics", *INTRINSICS, "--out", str(out),
                 "--iterations", "1", "--max-frames", "2", *extra])


def _one_error_line(capsys, *words):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for word in words:
        assert word in err, err


def test_calibrate_replaces_its_own_outputs_and_refuses_other_files(tum, tmp_path, capsys):
    out, stats = tmp_path / "preset.toml", tmp_path / "stats.json"
    assert _calibrate(tum, out, "--json", str(stats)) == 0
    assert "[calibration]" in out.read_text()
    assert {"real", "simulated", "noise"} <= set(json.loads(stats.read_text()))
    assert _calibrate(tum, out, "--json", str(stats)) == 0    # its own earlier outputs
    notes = tmp_path / "notes.toml"
    notes.write_text("[mine]\nvalue = 1\n")
    capsys.readouterr()
    assert _calibrate(tum, notes) == 2
    _one_error_line(capsys, "notes.toml", "not an earlier output", "--force")
    assert notes.read_text() == "[mine]\nvalue = 1\n"
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"other": 1}))
    assert _calibrate(tum, tmp_path / "new.toml", "--json", str(other)) == 2
    _one_error_line(capsys, "--json", "other.json")
    assert json.loads(other.read_text()) == {"other": 1}
    assert not (tmp_path / "new.toml").exists()               # refused before any work
    assert _calibrate(tum, notes, "--json", str(other), "--force") == 0
    assert "[calibration]" in notes.read_text() and "noise" in json.loads(other.read_text())


def test_calibrate_never_overwrites_its_inputs_even_with_force(tum, capsys):
    poses = tum / "groundtruth_keyframes.txt"
    before = poses.read_bytes()
    assert _calibrate(tum, poses, "--force") == 2
    _one_error_line(capsys, "groundtruth_keyframes.txt", "input")
    assert poses.read_bytes() == before
    assert _calibrate(tum, tum, "--force") == 2               # the frames' folder itself
    _one_error_line(capsys, "input")


def _realism(tum, out, *extra):
    return main(["realism", str(tum), "--intrinsics", *INTRINSICS, "--max-frames", "1",
                 "--noise", "none", "--out", str(out), *extra])


def test_realism_replaces_its_own_folder_and_refuses_another(tum, tmp_path, capsys):
    out = tmp_path / "realism"
    assert _realism(tum, out) == 0
    assert {p.name for p in out.iterdir()} == {"realism.json", "realism.md", "realism.png"}
    assert str(out / "realism.png") in (out / "realism.json").read_text()
    assert _realism(tum, out) == 0                            # its own earlier folder
    (out / "mine.txt").write_text("keep me")
    capsys.readouterr()
    assert _realism(tum, out) == 2
    _one_error_line(capsys, "mine.txt")
    assert (out / "mine.txt").read_text() == "keep me"
    other = tmp_path / "other"
    other.mkdir()
    (other / "a.txt").write_text("a")
    assert _realism(tum, other) == 2
    _one_error_line(capsys, "not a realism folder")
    assert [p.name for p in other.iterdir()] == ["a.txt"]
    assert _realism(tum, other, "--force") == 0
    assert (other / "realism.json").is_file() and not (other / "a.txt").exists()


def test_realism_never_replaces_its_input(tum, capsys):
    listing = sorted(p.name for p in tum.rglob("*"))
    for target in (tum, tum / "depth", tum.parent):
        assert _realism(tum, target, "--force") == 2
        _one_error_line(capsys, "input")
    assert sorted(p.name for p in tum.rglob("*")) == listing
