"""Limits checked before any work, and inputs no longer accepted silently (issue 15).

Each case is one of the issue's reproducers, through the command line: one line naming the
file and field, exit code 2, and (for the range check) the known answer of the map.
"""

import json
import math
import os
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from eval.cli import main
from kinect_model.ply import read_ply_arrays, write_ply

SMALL = ["--resolution", "80x60"]


def one_line(capsys, *args) -> str:
    code = main([str(a) for a in args])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    root = tmp_path_factory.mktemp("limits")
    assert main(["capture", "corner", *SMALL, "--out", str(root / "cap")]) == 0
    assert main(["map", str(root / "cap"), "--mode", "fast", "--out", str(root / "map")]) == 0
    return root


@pytest.fixture
def cap(made, tmp_path):
    """A fresh copy of the small capture, to break."""
    import shutil

    shutil.copytree(made / "cap", tmp_path / "cap")
    return tmp_path / "cap"


def edit_manifest(capture: Path, edit) -> None:
    manifest = json.loads((capture / "capture.json").read_text())
    edit(manifest)
    (capture / "capture.json").write_text(json.dumps(manifest))  # allows NaN, as a hand would


# ----------------------------------------------------------------------------- limits

def test_deeply_nested_json_is_refused_before_parsing(tmp_path, capsys, cap):
    deep = "[" * 100000 + "]" * 100000
    (tmp_path / "scene.json").write_text(deep)
    line = one_line(capsys, "scenes", "show", "--scene-file", tmp_path / "scene.json", "--out",
                    tmp_path / "p.png")
    assert "scene.json: nested 100000 levels deep (at most 64)" in line
    (cap / "capture.json").write_text('{"frames": ' + deep + "}")
    line = one_line(capsys, "map", cap, "--out", tmp_path / "m")
    assert "capture.json" in line and "nested 100001 levels deep" in line


def test_a_sweep_of_a_trillion_cells_is_refused_even_for_list(tmp_path, capsys):
    path = tmp_path / "big.toml"
    path.write_text('[base]\nscene = "corner"\n[grid]\nseed = "0..999999999999"\n'
                    '"pipeline.raster.pixel_size_m" = [0.05, 0.1]\n')
    for extra in (["--list"], []):
        line = one_line(capsys, "sweep", path, *extra, "--out", tmp_path / "out")
        assert "big.toml: 2000000000000 cells, more than the limit 10000" in line
    assert not (tmp_path / "out").exists()
    # lifted by the flag: 4 cells listed
    small = tmp_path / "small.toml"
    small.write_text('[base]\nscene = "corner"\n[grid]\nseed = "0..3"\n')
    assert "4 cells, more than the limit 3" in one_line(capsys, "sweep", small, "--list",
                                                        "--max-cells", 3)
    assert main(["sweep", str(small), "--list", "--max-cells", "4"]) == 0
    assert capsys.readouterr().out.strip().endswith("4 cells")


def test_a_huge_resolution_and_a_huge_trajectory_are_refused_before_rendering(tmp_path,
                                                                             capsys):
    line = one_line(capsys, "capture", "corner", "--resolution", "100000x100000", "--out",
                    tmp_path / "c")
    assert "resolution 100000x100000 is 10000000000 pixels a frame, more than the limit" in line
    room = {"name": "room", "outline": [[0, 0], [4, 0], [4, 3], [0, 3]], "wall_height_m": 2.5}
    pose = {"x": 0.6, "y": 1.5, "yaw_deg": 0, "height_m": 0.64, "tilt_deg": -15}
    (tmp_path / "s.json").write_text(json.dumps(
        {**room, "trajectories": [{"name": "t", "poses": [pose] * 10000}]}))
    line = one_line(capsys, "capture", "--scene-file", tmp_path / "s.json", "--out",
                    tmp_path / "c")
    assert "s.json: trajectories hold 10000 poses, more than 5000" in line
    (tmp_path / "s.json").write_text(json.dumps(
        {**room, "trajectories": [{"name": "t", "poses": [pose] * 3}]}))
    line = one_line(capsys, "capture", "--scene-file", tmp_path / "s.json", "--out",
                    tmp_path / "c", "--max-frames", 2)
    assert "trajectory 't' has 3 poses, more than the limit 2" in line
    outline = [[2 + 1.5 * math.cos(t), 1.5 + 1.4 * math.sin(t)]
               for t in np.linspace(0, 2 * math.pi, 5000, endpoint=False)]
    (tmp_path / "s.json").write_text(json.dumps(
        {**room, "outline": outline, "trajectories": [{"name": "t", "poses": [pose]}]}))
    assert "outline has 5000 vertices, more than 1000" in one_line(
        capsys, "capture", "--scene-file", tmp_path / "s.json", "--out", tmp_path / "c")
    assert not (tmp_path / "c").exists()


def png_header_only(path: Path, width: int, height: int) -> None:
    """A 16-bit greyscale PNG that claims width x height (its pixel data is a few bytes)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))
    ihdr = struct.pack(">IIBBBBB", width, height, 16, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
                     + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b""))


def test_a_decompression_bomb_png_is_refused_from_its_header(tmp_path, capsys):
    png_header_only(tmp_path / "0000.png", 20000, 20000)
    line = one_line(capsys, "import-depth", tmp_path / "0000.png", "--depth-scale", 1000,
                    "--intrinsics", 500, 500, 320, 240, "--out", tmp_path / "cap")
    assert "0000.png" in line and "more than 16777216 pixels" in line


@pytest.mark.parametrize("make, message", [
    (lambda p: p.symlink_to(p), "is a symbolic link loop"),
    (lambda p: os.mkfifo(p), "is not a regular file (a FIFO"),
    (lambda p: p.mkdir(), "is a folder, not a PLY file"),
])
def test_a_frame_that_is_a_loop_a_fifo_or_a_folder_is_named_as_such(tmp_path, capsys, cap,
                                                                    make, message):
    frame = cap / "frames" / "frame_001.ply"
    frame.unlink()
    make(frame)
    line = one_line(capsys, "map", cap, "--mode", "fast", "--out", tmp_path / "m")
    assert "frames[1].file: 'frames/frame_001.ply' " + message in line


def test_a_depth_image_that_is_a_fifo_is_named_as_such(tmp_path, capsys):
    os.mkfifo(tmp_path / "0000.png")
    line = one_line(capsys, "import-depth", tmp_path / "0000.png", "--depth-scale", 1000,
                    "--intrinsics", 500, 500, 320, 240, "--out", tmp_path / "cap")
    assert "0000.png: not a regular file (a FIFO" in line


def test_odometry_of_1e30_is_refused_in_both_modes(tmp_path, capsys, cap):
    edit_manifest(cap, lambda m: m["frames"][1]["odometry"].update(translation_m=[1e30, 0]))
    for mode in ("fast", "faithful"):
        line = one_line(capsys, "map", cap, "--mode", mode, "--out", tmp_path / "m")
        assert "frames[1].odometry.translation_m must be 2 finite numbers" in line


# ----------------------------------------------------------------------------- the manifest

@pytest.mark.parametrize("edit, message", [
    (lambda m: m.update(seed=float("nan")), "capture.json: seed must be an integer >= 0, got nan"),
    (lambda m: m.update(sensor="kinect"), "capture.json: sensor must be an object"),
    (lambda m: m["sensor"].update(max_range_m=-1), "sensor.max_range_m must be a finite number"),
    (lambda m: m.update(kind=7), "capture.json: kind must be a name"),
    (lambda m: m.update(mesh={"mode": "poisson"}), "mesh.mode must be 'grid' or 'fusion'"),
    (lambda m: m.update(scene=[1, 2]), "capture.json: scene must be an object"),
    (lambda m: m["frames"][0]["true_pose"].update(x=float("nan")),
     r"frames[0].true_pose.x must be a finite number"),
])
def test_garbage_in_the_manifest_is_refused_by_map_and_score(tmp_path, capsys, made, cap, edit,
                                                             message):
    edit_manifest(cap, edit)
    assert message in one_line(capsys, "map", cap, "--mode", "fast", "--out", tmp_path / "m")
    assert message in one_line(capsys, "score", cap, made / "map", "--out", tmp_path / "s.json")


@pytest.mark.parametrize("field", ["sensor", "kind", "seed", "mesh", "scene", "noise"])
def test_score_needs_every_field_of_a_simulated_capture(tmp_path, capsys, made, cap, field):
    edit_manifest(cap, lambda m: m.pop(field))
    line = one_line(capsys, "score", cap, made / "map", "--out", tmp_path / "s.json")
    assert f"capture.json: {field} missing" in line


def test_score_against_another_capture_is_one_line(tmp_path, capsys, made):
    other = tmp_path / "other"
    assert main(["capture", "corner", *SMALL, "--seed", "1", "--noise", "gaussian", "--out",
                 str(other)]) == 0
    line = one_line(capsys, "score", other, made / "map", "--out", tmp_path / "s.json")
    assert "map.json: the map was made from" in line and "not from" in line
    # a map of a capture with other frames, written before maps recorded their capture
    the_map = tmp_path / "map"
    import shutil

    shutil.copytree(made / "map", the_map)
    data = json.loads((the_map / "map.json").read_text())
    data["capture_manifest_sha256"] = None
    data["frames"] = data["frames"][:2]
    (the_map / "map.json").write_text(json.dumps(data))
    line = one_line(capsys, "score", made / "cap", the_map, "--out", tmp_path / "s.json")
    assert "2 frames mapped, the capture has 3" in line


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(floor_geometry={"type": "Polygon", "coordinates": [
        [[0, 0], [1, 1], [1, 0], [0, 1], [0, 0]]]}), "floor_geometry is not a valid polygon"),
    (lambda d: d["contour_m"].__setitem__(0, [1e300, 0.0]), "contour_m holds a coordinate beyond"),
    (lambda d: d.update(floor_geometry={"type": "Polygon", "coordinates": [
        [[0, 0], [1e300, 0], [1, 1], [0, 0]]]}), "floor_geometry holds a coordinate beyond"),
])
def test_a_broken_map_is_refused_before_scoring(tmp_path, capsys, made, edit, message):
    import shutil

    shutil.copytree(made / "map", tmp_path / "map")
    data = json.loads((tmp_path / "map" / "map.json").read_text())
    edit(data)
    (tmp_path / "map" / "map.json").write_text(json.dumps(data))
    line = one_line(capsys, "score", made / "cap", tmp_path / "map", "--out", tmp_path / "s.json")
    assert "map.json" in line and message in line


# ----------------------------------------------------------------------------- declared range

def test_points_beyond_the_declared_range_are_dropped_with_a_warning(tmp_path, capsys, made, cap,
                                                                   monkeypatch):
    """Frame 1 gains a copy of itself 50 m farther away (the sensor's range is 3.5 m): the map
    warns, and is the map of the capture without the copy; with --strict it is an error."""
    import tempfile

    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    manifest = json.loads((cap / "capture.json").read_text())
    max_range = manifest["sensor"]["max_range_m"]
    frame = cap / "frames" / "frame_001.ply"
    vertices, faces = read_ply_arrays(frame)
    vertices, faces = np.asarray(vertices, float), np.asarray(faces, np.int64)
    far = vertices + [0.0, 0.0, -50.0]
    assert (-far[:, 2] > max_range * 1.1).all()
    write_ply(frame, np.vstack([vertices, far]), np.vstack([faces, faces + len(vertices)]))
    line = one_line(capsys, "map", cap, "--mode", "fast", "--strict", "--out", tmp_path / "m")
    assert f"frame_001.ply: {len(vertices)} vertices beyond the capture's declared range" in line
    assert main(["map", str(cap), "--mode", "fast", "--out", str(tmp_path / "m")]) == 0
    err = capsys.readouterr().err
    assert f"frames/frame_001.ply: {len(vertices)} vertices beyond the declared range" in err
    got = json.loads((tmp_path / "m" / "map.json").read_text())
    want = json.loads((made / "map" / "map.json").read_text())
    assert got["floor_area_m2"] == pytest.approx(want["floor_area_m2"], abs=1e-9)
    assert got["contour_m"] == want["contour_m"]
    assert any("beyond the declared range" in w for w in got["warnings"])
    assert list(scratch.iterdir()) == []  # the in-range copy is gone


def test_a_two_vertex_face_is_named_as_such_not_as_truncated_data(tmp_path, capsys, cap):
    header = (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
              b"property float y\nproperty float z\nelement face 2\n"
              b"property list uchar int vertex_indices\nend_header\n")
    vertices = struct.pack("<9f", 0, 0, -1, 1, 0, -1, 0, 1, -1)
    faces = struct.pack("<B2i", 2, 0, 1) + struct.pack("<B3i", 3, 0, 1, 2)
    (cap / "frames" / "frame_002.ply").write_bytes(header + vertices + faces)
    line = one_line(capsys, "map", cap, "--out", tmp_path / "m")
    assert "frame_002.ply: face 0 has 2 vertex indices; a face needs at least 3" in line
