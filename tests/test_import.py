"""Importing real depth images (../shared/realdata) into capture folders."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from kinect_model.errors import CaptureError, FloorbenchError
from kinect_model.importer import (DepthImportError, import_depth, list_depth_images,
                                   quaternion_to_matrix, read_depth_image, read_poses)
from kinect_model.ply import read_ply
from kinect_model.spec import KinectSpec

REAL = Path(__file__).resolve().parents[2] / "shared" / "realdata"
if not REAL.is_dir():
    REAL = Path("/work/shared/realdata")
TUM = REAL / "tum_fr3_cabinet"
NYU = REAL / "nyu_dining_room"
needs_data = pytest.mark.skipif(not TUM.is_dir(), reason="../shared/realdata not present")

TUM_SPEC = KinectSpec.from_intrinsics(640, 480, 535.4, 539.2, 320.1, 247.6,
                                      min_range_m=0.35, max_range_m=8.0)
OPTICAL_TO_KINECT = np.diag([1.0, -1.0, -1.0])


def _pgm(path: Path, values: np.ndarray, order: str) -> Path:
    header = f"P5\n# a comment\n{values.shape[1]} {values.shape[0]}\n65535\n".encode()
    path.write_bytes(header + values.astype(order + "u2").tobytes())
    return path


# ----------------------------------------------------------------------------- the readers

def test_pgm_in_either_byte_order(tmp_path):
    values = np.array([[0, 1000, 2000], [258, 65535, 1]], dtype=np.uint16)
    big = _pgm(tmp_path / "big.pgm", values, ">")
    little = _pgm(tmp_path / "little.pgm", values, "<")
    np.testing.assert_array_equal(read_depth_image(big, depth_scale=1000), values / 1000)
    np.testing.assert_array_equal(
        read_depth_image(little, depth_scale=1000, pgm_byte_order="little"), values / 1000)
    swapped = read_depth_image(little, depth_scale=1)     # read as big-endian: bytes swapped
    assert swapped[0, 1] == 0xE803                        # 1000 = 0x03E8


@needs_data
def test_real_png_and_pgm_frames():
    tum = read_depth_image(TUM / "depth" / "0000.png", depth_scale=5000)
    assert tum.shape == (480, 640) and 0.7 < np.mean(tum > 0) < 0.95
    assert 0.3 < np.median(tum[tum > 0]) < 3.0
    nyu = read_depth_image(NYU / "depth" / "3.pgm", depth_scale=1000)   # big-endian, mm
    assert nyu.shape == (480, 640) and 0.5 < np.median(nyu[nyu > 0]) < 6.0
    raw = read_depth_image(REAL / "single_frames" / "NYU_depth.pgm", depth_scale=1,
                           pgm_byte_order="little")              # raw 11-bit disparity
    assert raw.max() <= 2047 and np.mean(raw > 0) > 0.5


def test_pose_lines_with_and_without_timestamp(tmp_path):
    q = Rotation.from_euler("z", 30, degrees=True).as_quat()    # [qx, qy, qz, qw]
    path = tmp_path / "poses.txt"
    path.write_text(f"# tx ty tz qx qy qz qw\n1.5 0 0 1 {' '.join(map(str, q))}\n\n"
                    f"0 2 1 {' '.join(map(str, q))}\n")
    poses = read_poses(path)
    assert len(poses) == 2
    np.testing.assert_allclose(poses[0][0], [0, 0, 1])
    np.testing.assert_allclose(poses[1][0], [0, 2, 1])
    np.testing.assert_allclose(quaternion_to_matrix(poses[0][1]),
                               Rotation.from_quat(q).as_matrix(), atol=1e-12)


@pytest.mark.parametrize("text, match", [
    ("1 2 3\n", "expected 'tx ty tz qx qy qz qw'"),
    ("0 0 0 0 0 0 2\n", "has length 2.0000, expected 1"),
    ("a b c d e f g\n", "line 1: not numbers"),
    ("# only a comment\n", "no poses"),
])
def test_bad_pose_files(tmp_path, text, match):
    path = tmp_path / "poses.txt"
    path.write_text(text)
    with pytest.raises(DepthImportError, match=match):
        read_poses(path)


def test_bad_images(tmp_path):
    from PIL import Image

    eight = tmp_path / "eight.png"
    Image.fromarray(np.zeros((4, 4), dtype=np.uint8)).save(eight)
    with pytest.raises(DepthImportError, match="expected a 16-bit greyscale depth image"):
        read_depth_image(eight, depth_scale=1000)
    (tmp_path / "short.pgm").write_bytes(b"P5 4 4 65535\n\x00\x01")
    with pytest.raises(DepthImportError, match="truncated"):
        read_depth_image(tmp_path / "short.pgm", depth_scale=1000)
    (tmp_path / "d.tif").write_bytes(b"")
    with pytest.raises(DepthImportError, match="unknown depth image type"):
        read_depth_image(tmp_path / "d.tif", depth_scale=1000)
    with pytest.raises(ValueError, match="depth_scale must be a number > 0"):
        read_depth_image(eight, depth_scale=0)
    assert issubclass(DepthImportError, CaptureError) and issubclass(CaptureError, FloorbenchError)


# --------------------------------------------------------------------------- the capture

@pytest.fixture(scope="module")
def tum_capture(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tum")
    lines = (TUM / "groundtruth_keyframes.txt").read_text().splitlines()
    poses = tmp / "poses.txt"
    poses.write_text("\n".join(lines[:6:2]) + "\n")            # frames 0, 2, 4
    images = [TUM / "depth" / f"{k:04d}.png" for k in (0, 2, 4)]
    summary = import_depth(images, tmp / "capture", spec=TUM_SPEC, depth_scale=5000,
                           poses=poses, world_up="+z")
    return summary, read_poses(poses)


@needs_data
def test_tum_capture_is_a_real_capture(tum_capture):
    summary, _ = tum_capture
    manifest = json.loads((summary.path / "capture.json").read_text())
    assert manifest["kind"] == "real" and manifest["schema_version"] == 1
    assert not (summary.path / "ground_truth.geojson").exists()
    assert KinectSpec.from_dict(manifest["sensor"]) == TUM_SPEC
    assert manifest["sensor"]["intrinsics"] == {"fx": 535.4, "fy": 539.2, "cx": 320.1,
                                                "cy": 247.6}
    assert all("true_pose" not in f for f in manifest["frames"])
    assert manifest["frames"][0]["odometry"] == {"translation_m": [0.0, 0.0],
                                                 "rotation_deg": 0.0}
    assert summary.n_frames == 3 and min(summary.n_faces) > 300_000


@needs_data
def test_tum_floor_is_level_in_the_world(tum_capture):
    """Frame vertices (Kinect frame) moved by the pose put the floor level near z = 0: the
    camera convention, intrinsics and depth scale are all right. (TUM's world is levelled to a
    couple of degrees and its floor lies within a few cm of z = 0.)"""
    summary, poses = tum_capture
    manifest = json.loads((summary.path / "capture.json").read_text())
    for frame, (t, q) in zip(manifest["frames"], poses):
        vertices = read_ply(summary.path / frame["file"]).vertices
        world = vertices @ (Rotation.from_quat(q).as_matrix() @ OPTICAL_TO_KINECT).T + t
        counts, edges = np.histogram(world[:, 2], bins=np.arange(-0.3, 1.0, 0.01))
        floor_z = edges[counts.argmax()] + 0.005
        assert abs(floor_z) < 0.06
        on_floor = np.abs(world[:, 2] - floor_z) < 0.04
        assert np.mean(on_floor) > 0.5                              # the floor fills 55-80 %
        a = np.c_[world[on_floor, :2], np.ones(on_floor.sum())]
        slope = np.linalg.lstsq(a, world[on_floor, 2], rcond=None)[0][:2]
        assert np.hypot(*slope) < math.tan(math.radians(3.0))
        np.testing.assert_allclose(frame["pose_world"]["t"], t)
        np.testing.assert_allclose(frame["pose_world"]["q"], q)


@needs_data
def test_tum_odometry_tilt_and_height_against_scipy(tum_capture):
    summary, poses = tum_capture
    manifest = json.loads((summary.path / "capture.json").read_text())

    def forward(q):   # optical +z in the world
        return Rotation.from_quat(q).apply([0.0, 0.0, 1.0])

    f0 = forward(poses[0][1])
    yaw0 = math.atan2(f0[1], f0[0])
    for frame, (t, q) in zip(manifest["frames"], poses):
        f = forward(q)
        yaw = math.atan2(f[1], f[0])
        expected_rot = (math.degrees(yaw - yaw0) + 180) % 360 - 180
        assert frame["odometry"]["rotation_deg"] == pytest.approx(expected_rot, abs=1e-9)
        d = (t - poses[0][0])[:2]
        # map frame: first sensor's forward is -x, its left is -y
        fwd0, left0 = np.array([math.cos(yaw0), math.sin(yaw0)]), np.array(
            [-math.sin(yaw0), math.cos(yaw0)])
        np.testing.assert_allclose(frame["odometry"]["translation_m"], [-d @ fwd0, -d @ left0],
                                   atol=1e-9)
        assert frame["tilt_deg"] == pytest.approx(math.degrees(math.asin(f[2])), abs=1e-9)
        assert frame["height_m"] == pytest.approx(t[2])
        assert -50 < frame["tilt_deg"] < -35                    # looks down by 40-50°
        right, up = (Rotation.from_quat(q).apply(axis) for axis in ([1.0, 0, 0], [0, -1.0, 0]))
        assert frame["roll_deg"] == pytest.approx(math.degrees(math.atan2(right[2], up[2])),
                                                  abs=1e-9)
        assert -12 < frame["roll_deg"] < 12                     # hand-held: -5.4 to +10.2°


@pytest.mark.parametrize("tilt_deg, roll_deg", [(-45.0, 10.0), (-20.0, -30.0), (0.0, 0.0)])
def test_imported_tilt_and_roll_are_those_of_the_pose_that_made_the_camera(tilt_deg, roll_deg):
    from eval.export import camera_poses, matrix_to_quaternion
    from kinect_model.importer import _odometry

    true = {"x": 1.0, "y": 2.0, "z": 1.3, "yaw_deg": 30.0, "tilt_deg": tilt_deg,
            "roll_deg": roll_deg}
    matrix = camera_poses({"frames": [{"true_pose": true}]})[0]   # optical camera to world
    (entry,) = _odometry([(matrix[:3, 3], matrix_to_quaternion(matrix[:3, :3]))], "+z")
    assert entry["tilt_deg"] == pytest.approx(tilt_deg, abs=1e-9)
    assert entry["roll_deg"] == pytest.approx(roll_deg, abs=1e-9)
    assert entry["height_m"] == pytest.approx(1.3)


@needs_data
def test_nyu_pgm_frames_with_poses_without_gravity(tmp_path):
    lines = (NYU / "pose.txt").read_text().splitlines()
    (tmp_path / "poses.txt").write_text("\n".join(lines[2:4]) + "\n")
    spec = KinectSpec.from_intrinsics(640, 480, 518.0, 519.0, 325.5, 253.5,
                                      min_range_m=0.35, max_range_m=8.0)
    summary = import_depth([NYU / "depth" / "3.pgm", NYU / "depth" / "4.pgm"],
                           tmp_path / "cap", spec=spec, depth_scale=1000,
                           poses=tmp_path / "poses.txt", encoding="ascii")
    manifest = json.loads((summary.path / "capture.json").read_text())
    assert all("tilt_deg" not in f for f in manifest["frames"])    # no gravity, no tilt
    assert manifest["frames"][1]["odometry"]["translation_m"] != [0.0, 0.0]
    assert read_ply(summary.path / "frames" / "frame_001.ply").n_faces > 100_000


def test_import_refuses_mismatches(tmp_path):
    values = np.full((480, 640), 1500, dtype=np.uint16)
    image = _pgm(tmp_path / "a.pgm", values, ">")
    (tmp_path / "p.txt").write_text("0 0 1 0 0 0 1\n0 0 1 0 0 0 1\n")
    with pytest.raises(DepthImportError, match="2 poses for 1 depth images"):
        import_depth([image], tmp_path / "cap", spec=TUM_SPEC, depth_scale=1000,
                     poses=tmp_path / "p.txt")
    small = _pgm(tmp_path / "s.pgm", values[:10, :10], ">")
    with pytest.raises(DepthImportError, match="image is 10x10, the sensor spec is 640x480"):
        import_depth([small], tmp_path / "cap", spec=TUM_SPEC, depth_scale=1000)
    assert not (tmp_path / "cap").exists()                       # nothing half-written
    with pytest.raises(ValueError, match="world_up must be one of"):
        import_depth([image], tmp_path / "cap", spec=TUM_SPEC, depth_scale=1000,
                     poses=tmp_path / "p.txt", world_up="up")
    with pytest.raises(DepthImportError, match="no .png or .pgm depth images"):
        list_depth_images(_empty_dir(tmp_path))


def _empty_dir(tmp_path: Path) -> Path:
    empty = tmp_path / "empty"
    empty.mkdir()
    return empty


def test_single_frame_without_poses_and_fusion_mesh(tmp_path):
    values = np.full((480, 640), 1500, dtype=np.uint16)          # a wall 1.5 m away, in mm
    image = _pgm(tmp_path / "wall.pgm", values, ">")
    from kinect_model.fusion import FusionParams

    summary = import_depth([image], tmp_path / "cap", spec=TUM_SPEC, depth_scale=1000,
                           mesh="fusion", fusion=FusionParams(voxels_per_metre=64,
                                                              volume_voxels=(96, 64, 96)))
    mesh = read_ply(summary.path / "frames" / "frame_000.ply")
    np.testing.assert_allclose(mesh.vertices[:, 2], -1.5, atol=1e-6)
    manifest = json.loads((summary.path / "capture.json").read_text())
    assert manifest["mesh"]["mode"] == "fusion"
    assert manifest["mesh"]["fusion"]["voxels_per_metre"] == 64
    assert manifest["frames"][0]["odometry"]["rotation_deg"] == 0.0
