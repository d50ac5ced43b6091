"""``floorbench scenes``: the list, ``show`` (eval/scene_plot.py) and ``export``."""

from __future__ import annotations

import json
import re

import matplotlib.image
import pytest

from eval.cli import main
from eval.scene_plot import plot_scene, save_scene_plot
from scenes.builtin import get_scene, list_scenes
from scenes.io import load_scene_file, scene_to_dict


def test_scenes_lists_every_scene_and_its_trajectories(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    for name in list_scenes():
        assert name in out
    assert "through-door (8)" in out and "pass-through (2)" in out     # two_rooms-v1's two
    assert "thesis-table5 (7)" in out
    assert "procedural:<seed>" in out
    assert main(["scenes", "list"]) == 0


@pytest.mark.parametrize("name", ["two_rooms", "procedural:3"])
def test_scenes_show_draws_the_plan(tmp_path, capsys, name):
    out = tmp_path / "plots" / "scene.png"
    assert main(["scenes", "show", name, "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = matplotlib.image.imread(out)
    assert image.shape[0] > 300 and image.shape[1] > 400
    assert [p.name for p in out.parent.iterdir()] == ["scene.png"]     # no temp file left
    assert "wrote" in capsys.readouterr().out


def test_scenes_show_a_scene_file_and_a_named_trajectory(tmp_path):
    scene_file = tmp_path / "room.json"
    assert main(["scenes", "export", "two_rooms-v1", "--out", str(scene_file)]) == 0
    assert load_scene_file(scene_file) == get_scene("two_rooms-v1")
    out = tmp_path / "room.png"
    assert main(["scenes", "show", "--scene-file", str(scene_file), "--trajectory",
                 "pass-through", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000


def test_export_of_a_procedural_seed_is_its_json(tmp_path):
    out = tmp_path / "p.json"
    assert main(["scenes", "export", "procedural:7", "--out", str(out)]) == 0
    from scenes.procedural import procedural_scene_dict

    assert json.loads(out.read_text()) == procedural_scene_dict(7)


@pytest.mark.parametrize("argv, match", [
    (["scenes", "show", "office"], (r"floorbench scenes: error: 'floorbench scenes show' needs "
                                   r"--out")),
    (["scenes", "show", "--out", "x.png"], r"needs a scene NAME"),
    (["scenes", "show", "kitchen", "--out", "x.png"], r"unknown scene 'kitchen'"),
    (["scenes", "show", "procedural:abc", "--out", "x.png"], r"the seed must be an integer"),
    (["scenes", "show", "office", "--trajectory", "nope", "--out", "x.png"],
     r"scene 'office-v1' has no trajectory 'nope' \(known: aisles\)"),
    (["scenes", "list", "office"], r"takes no NAME"),
])
def test_scenes_errors_are_one_line_and_exit_2(tmp_path, capsys, monkeypatch, argv, match):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert re.search(match, err), err
    assert not (tmp_path / "x.png").exists()


def test_invalid_scene_file_is_refused_naming_the_field(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    data = json.loads(json.dumps(scene_to_dict(get_scene("two_rooms"))))
    data["walls"][0]["openings"][1]["offset_m"] = 3.5
    bad.write_text(json.dumps(data))
    assert main(["scenes", "show", "--scene-file", str(bad), "--out",
                 str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "bad.json: walls[0].openings[1] offset_m + width_m = 4.4 must not exceed" in err


def test_plot_scene_checks_its_inputs():
    with pytest.raises(TypeError, match=r"scene must be a Scene, got str"):
        plot_scene("office")
    with pytest.raises(ValueError, match=r"dpi must be a positive integer, got 0"):
        save_scene_plot(get_scene("corner"), "x.png", dpi=0)
