"""FolderWriter: the files of a folder being built, written and synced in a background thread
(what write_capture uses for its frames), all complete before the folder is swapped in."""

import json
import os
import stat

import numpy as np
import pytest

from kinect_model.atomic import FolderWriter, building_dir
from kinect_model.mesh import write_grid_ply
from kinect_model.ply import write_ply
from kinect_model.spec import KinectSpec


def test_files_are_complete_with_their_modes_when_the_block_ends(tmp_path):
    payloads = {f"f{k}.bin": bytes([k]) * (100_000 + k) for k in range(7)}
    (tmp_path / "sub").mkdir()
    with FolderWriter(tmp_path, max_pending=1) as writer:
        for name, data in payloads.items():
            writer.write(tmp_path / name, np.frombuffer(data, dtype=np.uint8), mode=0o640)
        writer.write(tmp_path / "sub" / "a.json", b'{"a": 1}\n')
    for name, data in payloads.items():
        assert (tmp_path / name).read_bytes() == data
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o640
    assert json.loads((tmp_path / "sub" / "a.json").read_text()) == {"a": 1}
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE((tmp_path / "sub" / "a.json").stat().st_mode) == 0o666 & ~umask


def test_grid_ply_through_the_writer_has_write_grid_plys_bytes(tmp_path):
    spec = KinectSpec().with_resolution(16, 12)
    depth = np.random.default_rng(3).uniform(1.0, 3.0, (12, 16))
    depth[2:4, 5:9] = 0.0
    direct = write_grid_ply(tmp_path / "direct.ply", depth, spec)
    (tmp_path / "w").mkdir()
    with FolderWriter(tmp_path / "w") as writer:
        through = write_grid_ply(tmp_path / "w" / "x.ply", depth, spec, writer=writer)
    assert through == direct
    assert (tmp_path / "w" / "x.ply").read_bytes() == (tmp_path / "direct.ply").read_bytes()
    assert stat.S_IMODE((tmp_path / "w" / "x.ply").stat().st_mode) == 0o644


@pytest.mark.parametrize("encoding", ["binary_little_endian", "ascii"])
def test_write_ply_through_the_writer_has_the_same_bytes_and_mode(tmp_path, encoding):
    # what import-depth and fusion-mesh captures now hand to the writer
    vertices = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.5], [0.0, 1.0, 2.0], [1.0, 1.0, 2.5]])
    faces = np.array([[0, 1, 2], [1, 3, 2]])
    write_ply(tmp_path / "direct.ply", vertices, faces, encoding=encoding)
    (tmp_path / "w").mkdir()
    with FolderWriter(tmp_path / "w") as writer:
        write_ply(tmp_path / "w" / "x.ply", vertices, faces, encoding=encoding, writer=writer)
    assert (tmp_path / "w" / "x.ply").read_bytes() == (tmp_path / "direct.ply").read_bytes()
    assert stat.S_IMODE((tmp_path / "w" / "x.ply").stat().st_mode) == 0o644


def test_a_write_error_names_the_file_and_the_folder_is_not_swapped_in(tmp_path):
    target = tmp_path / "out"
    with pytest.raises(OSError, match=r"cannot write .*missing/x\.bin"):
        with building_dir(target) as tmp, FolderWriter(tmp) as writer:
            writer.write(tmp / "missing" / "x.bin", b"abc")   # its folder does not exist
            writer.write(tmp / "y.bin", b"def")
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


def test_an_interrupt_drops_the_queue_and_building_dir_removes_the_temporary(tmp_path):
    target = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        with building_dir(target) as tmp, FolderWriter(tmp) as writer:
            writer.write(tmp / "a.bin", b"x" * 1000)
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_paths_outside_the_folder_are_refused(tmp_path):
    (tmp_path / "inside").mkdir()
    with FolderWriter(tmp_path / "inside") as writer:
        with pytest.raises(ValueError, match="lies outside"):
            writer.write(tmp_path / "elsewhere.bin", b"x")
    assert not (tmp_path / "elsewhere.bin").exists()
    with pytest.raises(ValueError, match="max_pending"):
        FolderWriter(tmp_path, max_pending=0)


def test_a_capture_has_every_file_on_disk_before_its_folder_is_swapped_in(tmp_path, monkeypatch):
    """write_capture: each frame, capture.json and ground_truth.geojson are fsynced (and their
    folders) before replace_dir puts the folder in place."""
    import kinect_model.atomic as atomic
    from scenes.builtin import get_scene
    from sim.capture import write_capture

    synced, real_fsync = set(), os.fsync

    def noting_fsync(fd):
        real_fsync(fd)
        synced.add(os.path.realpath(f"/proc/self/fd/{fd}"))

    swapped, real_replace = [], atomic.replace_dir

    def checking_replace(new, target):
        files = {os.path.realpath(os.path.join(root, name))
                 for root, _, names in os.walk(new) for name in names}
        folders = {os.path.realpath(new), os.path.realpath(os.path.join(new, "frames"))}
        assert len(files) == 3 + 2         # corner: 3 poses
        assert files | folders <= synced
        swapped.append(target)
        real_replace(new, target)

    monkeypatch.setattr(os, "fsync", noting_fsync)
    monkeypatch.setattr(atomic, "replace_dir", checking_replace)
    spec = KinectSpec().with_resolution(32, 24)
    write_capture(get_scene("corner"), tmp_path / "cap", spec=spec)
    assert swapped == [tmp_path / "cap"]
    monkeypatch.undo()
    json.loads((tmp_path / "cap" / "capture.json").read_text())
