"""Nothing the user already has is lost, whatever they type as an output (issue 15).

Every reproducer of the issue's "data loss" and "torn outputs" lists, through the command line
(``eval.cli.main``, in this process: a capture of the corner at 80x60 takes about a second).
"""

import json
import os
import re
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest

from eval.cli import main
from kinect_model.atomic import (
    CAPTURE_FOLDER,
    OutputError,
    Terminated,
    building_dir,
    check_output_dir,
    clean_stale_temporaries,
)

SMALL = ["--resolution", "80x60"]


def run_cli(capsys, *args) -> tuple[int, str]:
    """Exit code and stderr of one command."""
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err


def one_line(capsys, *args) -> str:
    code, err = run_cli(capsys, *args)
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "PosixPath" not in lines[0] and ".tmp" not in lines[0], lines[0]
    return lines[0]


def tree(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` with its bytes."""
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".")
                  and (p.name.endswith(".tmp") or p.name.endswith(".old")))


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """One small capture and its fast map, to copy from."""
    root = tmp_path_factory.mktemp("made")
    assert main(["capture", "corner", *SMALL, "--out", str(root / "cap")]) == 0
    assert main(["map", str(root / "cap"), "--mode", "fast", "--out", str(root / "map")]) == 0
    return root


# ----------------------------------------------------------------------------- data loss

def test_capture_refuses_a_folder_of_the_users_files(tmp_path, capsys):
    folder = tmp_path / "v"
    (folder / "sub").mkdir(parents=True)
    (folder / "precious.txt").write_text("x")
    (folder / "sub" / "notes.md").write_text("y")
    before = tree(folder)
    line = one_line(capsys, "capture", "corner", *SMALL, "--out", folder)
    assert "is not a capture folder (no capture.json)" in line and "--force" in line
    assert tree(folder) == before
    # the user says so: replaced
    code, _ = run_cli(capsys, "capture", "corner", *SMALL, "--out", folder, "--force")
    assert code == 0
    assert sorted(p.name for p in folder.iterdir()) == ["capture.json", "frames",
                                                         "ground_truth.geojson"]


def test_capture_never_replaces_the_folder_of_its_scene_file(tmp_path, capsys):
    folder = tmp_path / "v2"
    folder.mkdir()
    assert main(["scenes", "export", "corner", "--out", str(folder / "scene.json")]) == 0
    before = tree(folder)
    for extra in ([], ["--force"]):
        line = one_line(capsys, "capture", "--scene-file", folder / "scene.json", *SMALL,
                        "--out", folder, *extra)
        assert "contains the input" in line and "scene.json" in line
    assert tree(folder) == before


def test_a_previous_capture_with_a_file_of_the_user_inside_is_not_replaced(made, tmp_path,
                                                                           capsys):
    cap = tmp_path / "cap"
    shutil.copytree(made / "cap", cap)
    (cap / "frames" / "my_notes.txt").write_text("mine")
    line = one_line(capsys, "capture", "corner", *SMALL, "--out", cap)
    assert "holds 'frames/my_notes.txt'" in line
    assert (cap / "frames" / "my_notes.txt").read_text() == "mine"


def write_depth_png(path: Path, value: int = 1500, size=(64, 48)) -> None:
    from PIL import Image

    Image.fromarray(np.full(size[::-1], value, dtype=np.uint16)).save(path)


def test_import_depth_never_replaces_the_folder_of_its_images(tmp_path, capsys):
    folder = tmp_path / "dp" / "ok"
    folder.mkdir(parents=True)
    for k in range(2):
        write_depth_png(folder / f"{k:04d}.png")
    before = tree(folder)
    common = ["--depth-scale", 1000, "--intrinsics", 60, 60, 32, 24, "--size", "64x48"]
    for out, extra in ((folder, []), (folder, ["--force"]), (tmp_path / "dp", ["--force"]),
                       (folder / "cap", [])):
        line = one_line(capsys, "import-depth", folder, *common, "--out", out, *extra)
        assert "input" in line
    assert tree(folder) == before
    code, err = run_cli(capsys, "import-depth", folder, *common, "--out", tmp_path / "cap")
    assert code == 0, err
    assert len(list((tmp_path / "cap" / "frames").glob("*.ply"))) == 2


@pytest.mark.parametrize("out, message", [
    ("/", "is the root folder"),
    ("", "--out is empty"),
    (".", "is the current folder"),
    ("..", "contains the"),  # the current folder and the home folder beside it
    ("~", "home folder"),
])
def test_map_refuses_root_home_current_and_empty(made, tmp_path, capsys, monkeypatch, out,
                                                 message):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    (tmp_path / "home").mkdir()
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    for extra in ([], ["--force"]):
        line = one_line(capsys, "map", made / "cap", "--mode", "fast", "--out", out, *extra)
        assert message in line
    assert list(work.iterdir()) == [] and list((tmp_path / "home").iterdir()) == []
    assert not Path("/map.json").exists()


def test_map_keeps_clear_of_its_capture(made, tmp_path, capsys):
    cap = tmp_path / "cap"
    shutil.copytree(made / "cap", cap)
    before = tree(cap)
    for out, message in ((cap, "is the input"), (tmp_path, "contains the input"),
                         (cap / "frames", "lies inside the input"),
                         (cap / "map", "lies inside the input")):
        line = one_line(capsys, "map", cap, "--mode", "fast", "--out", out, "--force")
        assert message in line
    assert tree(cap) == before


def test_map_replaces_its_own_earlier_map_whole(made, tmp_path, capsys):
    out = tmp_path / "map"
    shutil.copytree(made / "map", out)
    (out / "artifacts.npz").write_bytes(b"from an older --artifacts run")
    (out / "metrics.json").write_text("{}")
    code, _ = run_cli(capsys, "map", made / "cap", "--mode", "fast", "--pixel-size", 0.1,
                      "--out", out)
    assert code == 0
    # a folder of one run: no file of the older map is left beside the new map.json
    assert sorted(p.name for p in out.iterdir()) == ["map.json", "map.png"]
    assert json.loads((out / "map.json").read_text())["raster"]["pixel_size_m"] == 0.1
    assert temporaries(tmp_path) == []


def test_a_file_where_the_map_folder_should_go_is_refused(made, tmp_path, capsys):
    (tmp_path / "m").write_text("a file")
    assert "is a file, not a folder" in one_line(capsys, "map", made / "cap", "--mode", "fast",
                                                 "--out", tmp_path / "m")
    assert (tmp_path / "m").read_text() == "a file"


# ----------------------------------------------------------------------------- single files

def test_score_refuses_to_overwrite_an_input_or_a_foreign_file(made, tmp_path, capsys):
    cap, the_map = tmp_path / "cap", tmp_path / "map"
    shutil.copytree(made / "cap", cap)
    shutil.copytree(made / "map", the_map)
    before_cap, before_map = tree(cap), tree(the_map)
    for out, message in ((cap / "capture.json", "input"), (the_map / "map.json", "input"),
                         (cap / "metrics.json", "inside the input capture")):
        assert message in one_line(capsys, "score", cap, the_map, "--out", out, "--force")
    (tmp_path / "notes.txt").write_text("mine")
    assert "not an earlier output" in one_line(capsys, "score", cap, the_map, "--out",
                                               tmp_path / "notes.txt")
    assert (tmp_path / "notes.txt").read_text() == "mine"
    assert tree(cap) == before_cap and tree(the_map) == before_map
    for _ in range(2):  # the default, MAP/metrics.json, twice: its own earlier file
        assert run_cli(capsys, "score", cap, the_map)[0] == 0
    assert json.loads((the_map / "metrics.json").read_text())["iou"] > 0.3


def test_scenes_export_never_overwrites_its_scene_file_nor_names_a_temporary(tmp_path, capsys):
    scene = tmp_path / "a.json"
    assert main(["scenes", "export", "corner", "--out", str(scene)]) == 0
    before = scene.read_bytes()
    assert "is the input" in one_line(capsys, "scenes", "export", "--scene-file", scene,
                                      "--out", scene, "--force")
    assert scene.read_bytes() == before
    assert "is a folder" in one_line(capsys, "scenes", "export", "corner", "--out", tmp_path)
    # a folder that cannot be made (its parent is a file): the line names the user's path
    line = one_line(capsys, "scenes", "export", "corner", "--out", scene / "b.json")
    assert "a.json" in line


# ----------------------------------------------------------------------------- sweep and run

def test_a_sweep_name_that_leaves_the_sweeps_folder_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name in ("../../../x", "/abs/x", "a/b", "..", ""):
        path = tmp_path / "s.toml"
        path.write_text(f'name = {json.dumps(name)}\n[base]\nscene = "corner"\n')
        line = one_line(capsys, "sweep", path, "--list")
        assert "name must be a plain name" in line and "s.toml" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_sweep_and_run_and_regress_refuse_a_folder_of_the_users_files(tmp_path, capsys):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "thesis.pdf").write_text("x")
    sweep = tmp_path / "s.toml"
    sweep.write_text('[base]\nscene = "corner"\nsensor = {resolution = "80x60"}\n')
    assert "not a sweep folder" in one_line(capsys, "sweep", sweep, "--out", folder)
    assert "not a run folder" in one_line(capsys, "run", "exp1", "--out", folder)
    assert "not a regress folder" in one_line(capsys, "regress", "--out", folder)
    assert "contains the input" in one_line(capsys, "sweep", sweep, "--out", tmp_path,
                                            "--force")
    assert [p.name for p in folder.iterdir()] == ["thesis.pdf"]


# ----------------------------------------------------------------------------- the machinery

def test_stale_temporaries_of_dead_writers_go_and_live_ones_stay(tmp_path):
    target = tmp_path / "map"
    dead = tmp_path / ".map.999999999-abcd1234.tmp"      # no such PID
    legacy = tmp_path / ".map.abcd1234.tmp"               # written before PIDs were recorded
    alive = tmp_path / f".map.{os.getppid()}-abcd1234.tmp"  # a live process's
    other = tmp_path / ".capture.999999999-abcd1234.tmp"  # another target's
    for folder in (dead, legacy, alive, other):
        folder.mkdir()
        (folder / "map.png").write_bytes(b"x" * 100)
    clean_stale_temporaries(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([alive.name, other.name])


def test_a_swap_cut_between_its_renames_is_undone(tmp_path):
    """Killed after moving the old folder aside, before moving the new one in: the previous
    complete output comes back."""
    target = tmp_path / "cap"
    old = tmp_path / ".cap.old"
    old.mkdir()
    (old / "capture.json").write_text("{}")
    clean_stale_temporaries(target)
    assert (target / "capture.json").read_text() == "{}" and not old.exists()


def test_sigterm_while_building_leaves_the_previous_output_and_no_temporary(tmp_path):
    target = tmp_path / "cap"
    target.mkdir()
    (target / "capture.json").write_text("old")
    previous = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Terminated):
        with building_dir(target, CAPTURE_FOLDER) as tmp:
            (tmp / "capture.json").write_text("new, half")
            os.kill(os.getpid(), signal.SIGTERM)
    assert (target / "capture.json").read_text() == "old"
    assert temporaries(tmp_path) == []
    assert signal.getsignal(signal.SIGTERM) is previous


def test_the_rule_directly(tmp_path):
    (tmp_path / "empty").mkdir()
    assert check_output_dir(tmp_path / "empty", CAPTURE_FOLDER) == tmp_path / "empty"
    assert check_output_dir(tmp_path / "absent", CAPTURE_FOLDER) == tmp_path / "absent"
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "a.ply").write_text("x")
    with pytest.raises(OutputError, match=re.escape("is not a capture folder")):
        check_output_dir(tmp_path / "data", CAPTURE_FOLDER)
    with pytest.raises(OutputError, match="lies inside the input"):
        check_output_dir(tmp_path / "data" / "out", CAPTURE_FOLDER, inputs=[tmp_path / "data"],
                         force=True)
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "data")
    with pytest.raises(OutputError, match="is the input"):  # through a symbolic link too
        check_output_dir(link, CAPTURE_FOLDER, inputs=[tmp_path / "data"], force=True)


def test_nav_eval_out_never_overwrites_a_file_it_did_not_write(tmp_path, capsys):
    theirs = tmp_path / "notes.json"
    theirs.write_text('{"mine": 1}')
    line = one_line(capsys, "nav-eval", "--agent", "random", "--episodes", "1",
                    "--max-steps", "2", "--resolution", "80x60", "--out", theirs)
    assert "notes.json" in line and "--force" in line
    assert theirs.read_text() == '{"mine": 1}'
    ours = tmp_path / "nav.json"
    for _ in range(2):  # its own earlier output is replaced without --force
        code, err = run_cli(capsys, "nav-eval", "--agent", "random", "--episodes", "1",
                            "--max-steps", "2", "--resolution", "80x60", "--out", ours)
        assert code == 0, err
    written = json.loads(ours.read_text())
    assert written["agent"] == "random" and len(written["episodes"]) == 1
    code, err = run_cli(capsys, "nav-eval", "--agent", "random", "--episodes", "1",
                        "--max-steps", "2", "--resolution", "80x60", "--out", theirs, "--force")
    assert code == 0, err
    assert json.loads(theirs.read_text())["agent"] == "random"


def test_train_rl_refuses_a_folder_of_the_users_files_before_training(tmp_path, capsys):
    folder = tmp_path / "results"
    folder.mkdir()
    (folder / "curve.csv").write_text("my,own\n1,2\n")
    (folder / "thesis.pdf").write_bytes(b"%PDF")
    line = one_line(capsys, "train-rl", "--steps", "10", "--out", folder)
    assert "results" in line and "train-rl folder" in line and "--force" in line
    assert (folder / "curve.csv").read_text() == "my,own\n1,2\n"
    assert sorted(p.name for p in folder.iterdir()) == ["curve.csv", "thesis.pdf"]
    # an earlier train-rl folder with a file train-rl never writes is refused too
    (folder / "curve.json").write_text("{}")
    line = one_line(capsys, "train-rl", "--steps", "10", "--out", folder)
    assert "thesis.pdf" in line
