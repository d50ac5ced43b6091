"""Captures out: TUM RGB-D sequences and ROS 2 bags (eval/export.py, ``floorbench export``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

from eval.cli import main
from eval.export import capture_depth, export_rosbag, export_tum
from kinect_model.errors import CaptureError
from kinect_model.mesh import organized_mesh
from kinect_model.spec import KinectSpec

SPEC = KinectSpec().with_resolution(160, 120)


@pytest.fixture(scope="module")
def capture(tmp_path_factory) -> Path:
    from scenes.builtin import get_scene
    from sim.capture import write_capture

    out = tmp_path_factory.mktemp("export") / "corner"
    write_capture(get_scene("corner"), out, spec=SPEC)
    return out


@pytest.fixture(scope="module")
def tum(capture) -> Path:
    out = capture.parent / "tum"
    export_tum(capture, out)
    return out


def test_depth_from_an_organized_mesh_is_the_depth_image():
    rng = np.random.default_rng(3)
    spec = KinectSpec().with_resolution(40, 30)
    depth = rng.uniform(1.0, 3.0, (30, 40))
    depth[5:9, 10:20] = 0.0                          # no reading
    vertices, _ = organized_mesh(depth, spec, max_jump_ratio=10.0)
    back = capture_depth(vertices, spec)
    np.testing.assert_allclose(back, depth, atol=1e-12)


def test_nearest_vertex_wins_a_shared_pixel():
    spec = KinectSpec().with_resolution(40, 30)
    ray = spec.pixel_rays()[12, 7]
    back = capture_depth(np.array([2.0 * ray, 1.5 * ray, 3.0 * ray]), spec)
    assert back[12, 7] == pytest.approx(1.5)
    assert np.count_nonzero(back) == 1


def test_tum_layout(capture, tum):
    manifest = json.loads((capture / "capture.json").read_text())
    n = len(manifest["frames"])
    listing = [line.split() for line in (tum / "depth.txt").read_text().splitlines()
               if not line.startswith("#")]
    assert [float(t) for t, _ in listing] == [1.0 + k for k in range(n)]
    for _, name in listing:
        with Image.open(tum / name) as image:
            assert image.mode.startswith("I;16") and image.size == (160, 120)
    # names sort in time order across a change of digit count (9 s -> 10 s)
    late = export_tum(capture, capture.parent / "late", start_s=9.0)
    names = [f for f in late.files if f.startswith("depth/")]
    assert names == sorted(names) == [f"depth/{t:017.6f}.png" for t in (9.0, 10.0, 11.0)]
    fx, fy, cx, cy, w, h = (tum / "camera.txt").read_text().splitlines()[1].split()
    assert (float(fx), float(cx), int(w), int(h)) == (pytest.approx(SPEC.fx), 79.5, 160, 120)
    for name in ("groundtruth.txt", "odometry.txt"):
        rows = np.loadtxt(tum / name)
        assert rows.shape == (n, 8)
        for row, frame in zip(rows, manifest["frames"]):
            pose = frame["true_pose"]
            np.testing.assert_allclose(row[1:4], [pose["x"], pose["y"], pose["z"]], atol=1e-9)
            rotation = Rotation.from_quat(row[4:]).as_matrix()
            yaw, tilt = math.radians(pose["yaw_deg"]), math.radians(pose["tilt_deg"])
            forward = [math.cos(tilt) * math.cos(yaw), math.cos(tilt) * math.sin(yaw),
                       math.sin(tilt)]
            # optical frame: z forward, x right (horizontal), y down
            np.testing.assert_allclose(rotation[:, 2], forward, atol=1e-9)
            np.testing.assert_allclose(rotation[:, 0], [math.sin(yaw), -math.cos(yaw), 0],
                                       atol=1e-9)
            assert rotation[2, 1] < 0


def test_tum_depth_is_the_mesh_depth(capture, tum):
    from kinect_model.ply import read_ply

    depth = capture_depth(read_ply(capture / "frames" / "frame_001.ply").vertices, SPEC)
    raw = np.asarray(Image.open(tum / "depth" / "0000000002.000000.png"), dtype=float)
    np.testing.assert_allclose(raw / 5000.0, depth, atol=0.5 / 5000.0 + 1e-12)
    assert np.count_nonzero(raw) > 0.5 * raw.size


def test_tum_round_trip_through_import_depth_gives_the_same_map(capture, tum, tmp_path):
    from eval.score import score_capture_map

    hint = json.loads((tum / "export.json").read_text())["import_depth"]
    args = hint.replace("OUT/", f"{tum}/").replace("CAPTURE", str(tmp_path / "back")).split()
    assert main(args[1:]) == 0
    scores = []
    for source, out in ((capture, tmp_path / "map_a"), (tmp_path / "back", tmp_path / "map_b")):
        assert main(["map", str(source), "--out", str(out)]) == 0
        scores.append(score_capture_map(capture, out))
    assert abs(scores[0].boundary_error_cm - scores[1].boundary_error_cm) <= 0.1
    assert abs(scores[0].iou - scores[1].iou) <= 0.005


def test_open3d_reads_the_tum_export(tum):
    o3d = pytest.importorskip("open3d", reason="open3d (floorbench[open3d]) not installed",
                              exc_type=ImportError)
    intrinsic = o3d.io.read_pinhole_camera_intrinsic(str(tum / "intrinsics.json"))
    assert (intrinsic.width, intrinsic.height) == (160, 120)
    assert intrinsic.get_focal_length()[0] == pytest.approx(SPEC.fx)
    image = np.asarray(o3d.io.read_image(str(tum / "depth" / "0000000001.000000.png")))
    assert image.dtype == np.uint16 and image.shape == (120, 160)


def test_evo_reads_the_tum_trajectories(tum):
    file_interface = pytest.importorskip("evo.tools.file_interface",
                                         reason="evo (floorbench[evo]) not installed",
                                         exc_type=ImportError)
    trajectory = file_interface.read_tum_trajectory_file(str(tum / "groundtruth.txt"))
    assert trajectory.num_poses == 3
    np.testing.assert_allclose(trajectory.timestamps, [1.0, 2.0, 3.0])


def test_rosbag_reads_back_every_message(capture, tmp_path):
    pytest.importorskip("rosbags", reason="rosbags (floorbench[ros]) not installed",
                        exc_type=ImportError)
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from kinect_model.ply import read_ply

    summary = export_rosbag(capture, tmp_path / "bag", frame_period_s=0.5)
    assert summary.n_frames == 3
    store = get_typestore(Stores.ROS2_HUMBLE)
    seen: dict[str, list[int]] = {}
    with Reader(tmp_path / "bag") as reader:
        for connection, stamp, raw in reader.messages():
            message = store.deserialize_cdr(raw, connection.msgtype)
            seen.setdefault(connection.topic, []).append(stamp)
            header = message.transforms[0].header if connection.topic == "/tf" \
                else message.header
            assert header.stamp.sec * 10**9 + header.stamp.nanosec == stamp
            if connection.topic == "/camera/depth/image_raw":
                k = round((stamp / 1e9 - 1.0) / 0.5)
                assert (message.encoding, message.width, message.height) == ("16UC1", 160, 120)
                mm = np.frombuffer(message.data.tobytes(), "<u2").reshape(120, 160)
                depth = capture_depth(read_ply(capture / f"frames/frame_{k:03d}.ply").vertices,
                                      SPEC)
                np.testing.assert_array_equal(mm, np.rint(depth * 1000).astype(np.uint16))
            if connection.topic == "/camera/depth/camera_info":
                assert message.k[0] == pytest.approx(SPEC.fx)
    stamps = [10**9, 1_500_000_000, 2 * 10**9]
    assert seen == {topic: stamps for topic in (
        "/camera/depth/image_raw", "/camera/depth/camera_info", "/tf", "/odom",
        "/ground_truth/pose")}


def test_rosbag_32fc1_in_metres(capture, tmp_path):
    pytest.importorskip("rosbags", reason="rosbags (floorbench[ros]) not installed",
                        exc_type=ImportError)
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    export_rosbag(capture, tmp_path / "bag", depth_encoding="32FC1")
    store = get_typestore(Stores.ROS2_HUMBLE)
    with Reader(tmp_path / "bag") as reader:
        connection = [c for c in reader.connections if c.topic == "/camera/depth/image_raw"]
        _, _, raw = next(reader.messages(connections=connection))
    message = store.deserialize_cdr(raw, "sensor_msgs/msg/Image")
    metres = np.frombuffer(message.data.tobytes(), "<f4")
    assert message.encoding == "32FC1" and message.step == 160 * 4
    assert 0.8 <= metres[metres > 0].min() and metres.max() <= 3.5


def test_export_cli_and_errors(capture, tmp_path, capsys):
    assert main(["export", str(capture), "--out", str(tmp_path / "t")]) == 0
    assert (tmp_path / "t" / "groundtruth.txt").is_file()
    assert main(["export", str(capture), "--out", str(tmp_path / "t")]) == 0   # its own: again
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("precious")
    assert main(["export", str(capture), "--out", str(tmp_path / "mine")]) == 2
    assert "not a TUM export folder" in capsys.readouterr().err
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "precious"
    assert main(["export", str(capture), "--out", str(capture)]) == 2
    assert main(["export", str(capture), "--format", "rosbag", "--out",
                 str(tmp_path / "t")]) == 2                     # a TUM folder is not a bag
    capsys.readouterr()
    assert main(["export", str(tmp_path / "nothing"), "--out", str(tmp_path / "u")]) == 2
    assert "nothing: capture folder not found" in capsys.readouterr().err
    assert main(["export", str(capture), "--out", str(tmp_path / "v"),
                 "--depth-encoding", "32FC1"]) == 2
    with pytest.raises(ValueError, match="frame_period_s"):
        export_tum(capture, tmp_path / "w", frame_period_s=0.0)
    real = tmp_path / "real"
    real.mkdir()
    manifest = json.loads((capture / "capture.json").read_text())
    del manifest["frames"][0]["true_pose"]
    (real / "capture.json").write_text(json.dumps(manifest))
    with pytest.raises(CaptureError, match=r"frames\[0\].true_pose missing"):
        export_tum(real, tmp_path / "x")


def test_evo_trajectory_errors_match_the_definitions(capture):
    pytest.importorskip("evo", reason="evo (floorbench[evo]) not installed",
                        exc_type=ImportError)
    from eval.trajectory import odometry_errors, trajectory_errors

    rng = np.random.default_rng(7)
    true, estimated = [], []
    for _ in range(5):
        for poses, scale in ((true, 1.0), (estimated, 0.0)):
            pose = np.eye(4)
            if scale:
                pose[:3, :3] = Rotation.from_rotvec(rng.normal(0, 0.5, 3)).as_matrix()
                pose[:3, 3] = rng.normal(0, 2.0, 3)
            else:
                pose[:3, :3] = true[-1][:3, :3] @ Rotation.from_rotvec(
                    rng.normal(0, 0.02, 3)).as_matrix()
                pose[:3, 3] = true[-1][:3, 3] + rng.normal(0, 0.05, 3)
            poses.append(pose)
    errors = trajectory_errors(true, estimated)
    ate = [np.linalg.norm(p[:3, 3] - q[:3, 3]) for p, q in zip(estimated, true)]
    np.testing.assert_allclose(errors["ate_m"]["values"], ate, rtol=1e-9)
    by_hand_t, by_hand_r = [], []
    for a in range(4):
        q_rel = np.linalg.inv(true[a]) @ true[a + 1]
        p_rel = np.linalg.inv(estimated[a]) @ estimated[a + 1]
        e = np.linalg.inv(q_rel) @ p_rel
        by_hand_t.append(np.linalg.norm(e[:3, 3]))
        by_hand_r.append(np.degrees(np.arccos(np.clip((np.trace(e[:3, :3]) - 1) / 2, -1, 1))))
    np.testing.assert_allclose(errors["rpe_translation_m"]["values"], by_hand_t, rtol=1e-7)
    np.testing.assert_allclose(errors["rpe_rotation_deg"]["values"], by_hand_r, rtol=1e-6)
    # a capture without odometry noise: its odometry is the truth
    assert odometry_errors(capture)["ate_m"]["max"] == pytest.approx(0.0, abs=1e-9)


def test_odometry_poses_follow_the_map_frame_convention():
    from eval.export import camera_poses

    true = {"x": 1.0, "y": 2.0, "z": 0.5, "yaw_deg": 90.0, "tilt_deg": 0.0}
    manifest = {"frames": [
        {"true_pose": true, "odometry": {"translation_m": [0.0, 0.0], "rotation_deg": 0.0}},
        # one metre along the first sensor's forward (the map frame's -x), turned 10 degrees
        {"true_pose": dict(true, x=9.0), "odometry": {"translation_m": [-1.0, 0.0],
                                                      "rotation_deg": 10.0}}]}
    first, second = camera_poses(manifest, "odometry")
    np.testing.assert_allclose(first[:3, 3], [1.0, 2.0, 0.5])
    np.testing.assert_allclose(second[:3, 3], [1.0, 3.0, 0.5], atol=1e-12)
    yaw = math.radians(100.0)
    np.testing.assert_allclose(second[:3, 2], [math.cos(yaw), math.sin(yaw), 0.0], atol=1e-12)
    truth = camera_poses(manifest, "groundtruth")[1]
    np.testing.assert_allclose(truth[:3, 3], [9.0, 2.0, 0.5])


def test_a_rolled_true_pose_turns_the_exported_camera_about_its_optical_axis():
    from eval.export import camera_poses

    pose = {"x": 0.0, "y": 0.0, "z": 1.0, "yaw_deg": 0.0, "tilt_deg": 0.0}
    upright = camera_poses({"frames": [{"true_pose": pose}]})[0]
    rolled = camera_poses({"frames": [{"true_pose": {**pose, "roll_deg": 30.0}}]})[0]
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    np.testing.assert_allclose(upright[:3, 0], [0.0, -1.0, 0.0], atol=1e-12)  # optical x: right
    np.testing.assert_allclose(rolled[:3, 2], [1.0, 0.0, 0.0], atol=1e-12)   # still looks ahead
    np.testing.assert_allclose(rolled[:3, 0], [0.0, -c, s], atol=1e-12)     # right side up 30°
    np.testing.assert_allclose(rolled[:3, 1], [0.0, -s, -c], atol=1e-12)    # optical y: down
