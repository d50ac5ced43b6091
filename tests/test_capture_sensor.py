"""Captures with the sensor options: presets, kinect noise, fusion mesh, PLY encodings, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from eval.cli import main
from kinect_model.fusion import FusionParams
from kinect_model.noise import KinectNoise, noise_from_dict
from kinect_model.ply import read_ply
from kinect_model.spec import KinectSpec, spec_from_preset
from scenes.builtin import get_scene
from sim.capture import write_capture

TINY = spec_from_preset("80x60")


def test_kinect_noise_capture_is_the_same_bit_for_bit(tmp_path):
    scene = get_scene("classroom")
    for name in ("a", "b"):
        write_capture(scene, tmp_path / name, spec=TINY, noise=KinectNoise(), seed=3,
                      encoding="binary_big_endian")
    manifest = json.loads((tmp_path / "a" / "capture.json").read_text())
    assert noise_from_dict(manifest["noise"]) == KinectNoise()
    assert manifest["mesh"] == {"mode": "grid", "max_jump_ratio": 0.05,
                                "encoding": "binary_big_endian"}
    assert KinectSpec.from_dict(manifest["sensor"]) == TINY
    for frame in manifest["frames"]:
        a = (tmp_path / "a" / frame["file"]).read_bytes()
        assert a == (tmp_path / "b" / frame["file"]).read_bytes()
        assert a.startswith(b"ply\nformat binary_big_endian 1.0\n")
        assert "true_pose" in frame and "odometry" in frame


def test_fusion_capture_records_its_volume(tmp_path):
    params = FusionParams(voxels_per_metre=32, volume_voxels=(128, 96, 128))
    summary = write_capture(get_scene("classroom"), tmp_path / "cap",
                            spec=spec_from_preset("320x240"), mesh="fusion", fusion=params)
    manifest = json.loads((tmp_path / "cap" / "capture.json").read_text())
    assert manifest["mesh"]["mode"] == "fusion"
    assert manifest["mesh"]["fusion"] == params.to_dict()
    mesh = read_ply(tmp_path / "cap" / manifest["frames"][0]["file"])
    assert mesh.n_faces == summary.n_faces[0] > 1000
    with pytest.raises(ValueError, match="mesh must be one of"):
        write_capture(get_scene("classroom"), tmp_path / "x", spec=TINY, mesh="poisson")


def test_cli_capture_with_preset_and_kinect_noise(tmp_path):
    out = tmp_path / "cap"
    assert main(["capture", "classroom", "--sensor", "80x60", "--noise", "kinect",
                 "--ply-encoding", "ascii", "--out", str(out)]) == 0
    manifest = json.loads((out / "capture.json").read_text())
    assert manifest["sensor"]["width"] == 80 and manifest["noise"]["name"] == "kinect"
    assert manifest["mesh"]["encoding"] == "ascii"
    near = tmp_path / "near"
    assert main(["capture", "classroom", "--sensor", "kinect-v1-near", "--resolution", "80x60",
                 "--out", str(near)]) == 0
    manifest = json.loads((near / "capture.json").read_text())
    sensor = manifest["sensor"]
    assert (sensor["width"], sensor["min_range_m"], sensor["max_range_m"]) == (80, 0.4, 3.0)
    assert manifest["renderer"] == "raycast"                 # the default --renderer


def test_cli_capture_refuses_an_unknown_renderer(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["capture", "classroom", "--renderer", "vulkan", "--out", str(tmp_path / "c")])
    assert "invalid choice: 'vulkan'" in capsys.readouterr().err


def test_cli_import_depth_then_map(tmp_path):
    # a synthetic frame: floor 0.8 m below a level camera, as a 16-bit PNG in mm
    from PIL import Image

    spec = KinectSpec.from_intrinsics(160, 120, 140.0, 140.0, 79.5, 59.5)
    rows = np.arange(120)[:, None] - spec.cy
    depth = np.where(rows > 5, 0.8 * spec.fy / np.maximum(rows, 1), 0.0) * np.ones(160)
    depth[depth > 3.0] = 0
    images = tmp_path / "depth"
    images.mkdir()
    Image.fromarray(np.rint(depth * 1000).astype(np.uint16)).save(images / "0000.png")
    capture = tmp_path / "cap"
    assert main(["import-depth", str(images), "--depth-scale", "1000", "--size", "160x120",
                 "--intrinsics", "140", "140", "79.5", "59.5", "--out", str(capture)]) == 0
    manifest = json.loads((capture / "capture.json").read_text())
    assert manifest["kind"] == "real" and len(manifest["frames"]) == 1
    assert main(["map", str(capture), "--out", str(tmp_path / "map")]) == 0
    assert (tmp_path / "map" / "map.json").is_file()
