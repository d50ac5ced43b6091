"""A step that shares no wall with the frame before takes its heading from a wall the map
already holds (issue 19, ``PoseParams.map_walls``; mapping.pose_step)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from kinect_model.spec import KinectSpec
from mapping.capture_io import FrameInput
from mapping.params import PipelineParams
from mapping.pipeline import map_capture
from mapping.pose_step import moved_in_map, step_prior
from mapping.results import FrameResult, PreviousFrame
from scenes.io import scene_from_dict
from sim.capture import write_capture
from sim.odometry import OdometryNoise

SPEC = KinectSpec().with_resolution(160, 120)
H = 0.64
DRIFT_DEG = 3.0

#: A 12 x 12 m hall. Frame 0 looks at the wall x = 0 from 2 m; frame 1 turns to the open hall
#: (the nearest wall 9.8 m ahead, the side walls 5.6 and 6.4 m away: none within the 3.5 m
#: range), so it shares no wall with frame 0; frame 2 turns back to the wall x = 0, which it
#: shares with frame 0 only.
HALL = {
    "name": "hall", "outline": [[0, 0], [12, 0], [12, 12], [0, 12]], "wall_height_m": 2.5,
    "trajectories": [{"name": "t", "poses": [
        {"x": 2.0, "y": 6.0, "yaw_deg": 180.0, "height_m": H, "tilt_deg": -15.0},
        {"x": 2.2, "y": 5.6, "yaw_deg": 0.0, "height_m": H, "tilt_deg": -15.0},
        {"x": 2.2, "y": 5.4, "yaw_deg": 172.0, "height_m": H, "tilt_deg": -15.0}]}],
}


def _wrap(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


@pytest.fixture(scope="module")
def hall(tmp_path_factory):
    out = tmp_path_factory.mktemp("hall_map_walls") / "capture"
    write_capture(scene_from_dict(HALL), out, spec=SPEC, seed=0,
                  odometry_noise=OdometryNoise(drift_rotation_deg=DRIFT_DEG))
    manifest = json.loads((out / "capture.json").read_text())
    true = [f["true_pose"]["yaw_deg"] - manifest["frames"][0]["true_pose"]["yaw_deg"]
            for f in manifest["frames"]]
    odometry = [f["odometry"]["rotation_deg"] for f in manifest["frames"]]
    return out, true, odometry


@pytest.mark.parametrize("share", [False, True])
@pytest.mark.parametrize("source", [{"rotation_source": "planes"}, {"pose_source": "planes"}])
def test_frame_that_shares_a_wall_only_with_the_frame_two_back_takes_its_heading(hall, source,
                                                                                 share):
    capture, true, odometry = hall
    assert _wrap(odometry[2] - true[2]) == pytest.approx(2 * DRIFT_DEG)   # two drifting steps
    # --rotation planes alone takes map walls only with rotation_map_walls
    pose = {"share_closure": share, **({"rotation_map_walls": True}
                                       if "rotation_source" in source else {})}
    params = PipelineParams.from_dict({**source, "pose": pose})
    result = map_capture(capture, params)
    f1, f2 = result.frames[1], result.frames[2]
    # frame 1 sees no wall: the odometry's step, one step's drift ...
    assert f1.rotation_from in ("odometry_step", "odometry") and f1.pose["anchor"] is None
    if share:
        # ... until frame 2's wall closes the loop: the 6 deg between the wall's heading and
        # the chained one go to the two odometry steps alike (the chain's least squares), so
        # frame 1 turns back by 3
        link, = f2.pose["heading_links"]
        assert link["file"] == result.frames[0].file and link["frames_back"] == 2
        assert link["used"] is True
        assert link["innovation_deg"] == pytest.approx(-2 * DRIFT_DEG, abs=0.5)
        assert link["sd_deg"] == pytest.approx(math.hypot(0.25, 2.0 * math.sqrt(2)))
        assert f1.pose["closure"]["file"] == f2.file
        assert f1.pose["closure"]["turn_deg"] == pytest.approx(-DRIFT_DEG, abs=0.25)
        assert _wrap(f1.rotation_deg - true[1]) == pytest.approx(0.0, abs=0.25)
    else:
        assert "closure" not in f1.pose and "heading_links" not in f2.pose
        assert _wrap(f1.rotation_deg - true[1]) == pytest.approx(DRIFT_DEG, abs=0.5)
    # frame 2 shares the wall x = 0 with frame 0 alone: its heading from that wall
    assert f2.rotation_from == "map_walls"
    assert f2.pose["anchor"]["file"] == result.frames[0].file
    assert f2.pose["anchor"]["frames_back"] == 2 and len(f2.pose["anchor"]["walls"]) >= 1
    assert f2.pose["previous_file"] == f1.file
    assert _wrap(f2.rotation_deg - true[2]) == pytest.approx(0.0, abs=0.5)
    assert any("frame 2" in n and "2 used frames back" in n for n in result.notes)
    if "pose_source" in source:
        assert f2.pose["planes_constrain"]["rotation"] is True
        # the translation across the wall x = 0 (the map's x: frame 0 faces -x) fixed
        # against frame 0: the odometry's drifted heading put it 1 cm off
        reading = json.loads((capture / "capture.json").read_text())["frames"][2]
        assert abs(reading["odometry"]["translation_m"][0] - 0.2) > 0.01
        assert f2.translation_m[0] == pytest.approx(2.2 - 2.0, abs=0.003)


@pytest.mark.parametrize("source", [{"rotation_source": "planes", "pose": {"map_walls": False}},
                                    {"pose_source": "planes", "pose": {"map_walls": False}},
                                    {"rotation_source": "planes"}])
def test_without_map_walls_the_drift_of_both_steps_stays(hall, source):
    # the third case: --rotation planes alone keeps chaining the odometry's step by default
    # (PoseParams.rotation_map_walls off)
    capture, true, _ = hall
    params = PipelineParams.from_dict(source)
    f2 = map_capture(capture, params).frames[2]
    assert f2.rotation_from in ("odometry_step", "odometry") and f2.pose["anchor"] is None
    assert _wrap(f2.rotation_deg - true[2]) == pytest.approx(2 * DRIFT_DEG, abs=0.5)


def test_thesis_rules_turn_map_walls_off():
    from mapping.params import RULE_PARAMS, merge_params_dicts

    thesis = PipelineParams.from_dict(merge_params_dicts(PipelineParams().to_dict(),
                                                         RULE_PARAMS["thesis"]))
    assert thesis.pose.map_walls is False and PipelineParams().pose.map_walls is True
    with pytest.raises(ValueError, match="map_walls"):
        PipelineParams.from_dict({"pose": {"map_walls": "yes"}})


def _used(file: str, rotation_deg: float, translation_m, odometry_deg: float, odometry_xy
          ) -> PreviousFrame:
    result = FrameResult(file=file, n_vertices=0, n_faces=0, n_faces_decimated=0, planes=[],
                         floor_plane=[0.0, 1.0, 0.0, H], n_floor_faces=1, sensor_height_m=H,
                         rotation_deg=rotation_deg, estimated_rotation_deg=None,
                         translation_m=list(translation_m), skipped=None, timings_s={})
    reading = FrameInput(file=file, path=Path(file), translation_m=tuple(odometry_xy),
                         rotation_deg=odometry_deg)
    return PreviousFrame(result=result, odometry=reading, walls=np.ones(0, bool),
                         anchors=np.ones(0, bool))


@pytest.mark.parametrize("pose_source", ["odometry", "planes"])
def test_step_prior_relates_the_predicted_frame_to_an_earlier_estimate(pose_source):
    # earlier frame placed at -20 deg, (0.5, 0.5); the previous one at 12 deg, (1.1, 2.0)
    # (its odometry read 10 deg, (1, 2)); the new frame's odometry reads 15 deg, (1.4, 2.1)
    earlier = _used("e.ply", -20.0, (0.5, 0.5), -21.0, (0.4, 0.5))
    previous = _used("p.ply", 12.0, (1.1, 2.0), 10.0, (1.0, 2.0))
    previous = PreviousFrame(previous.result, previous.odometry, previous.walls,
                             previous.anchors, earlier=(earlier,))
    frame = FrameInput(file="f.ply", path=Path("f.ply"), translation_m=(1.4, 2.1),
                       rotation_deg=15.0)
    params = PipelineParams(pose_source=pose_source)
    near = step_prior(previous, frame, params)
    assert near.frames_back == 1 and near.rotation_deg == pytest.approx(5.0)
    far = step_prior(previous, frame, params, frames_back=2)
    assert far.reference is earlier and far.frames_back == 2
    assert far.rotation_deg == pytest.approx(12.0 + 5.0 + 20.0)
    if pose_source == "odometry":
        predicted = np.array([1.4, 2.1])            # the odometry's translation stands
    else:                                           # the previous estimate + the odometry step
        t = math.radians(2.0)                       # R(12) R(-10) (0.4, 0.1)
        predicted = np.array([1.1, 2.0]) + np.array([0.4 * math.cos(t) - 0.1 * math.sin(t),
                                                     0.4 * math.sin(t) + 0.1 * math.cos(t)])
    assert far.translation_b == pytest.approx(tuple(predicted))
    assert far.translation_a == pytest.approx((0.5, 0.5))
    t = math.radians(20.0)                          # into the earlier frame: R(+20)
    d = predicted - np.array([0.5, 0.5])
    assert far.step[0] == pytest.approx(37.0)
    assert far.step[1] == pytest.approx([d[0] * math.cos(t) - d[1] * math.sin(t),
                                         d[0] * math.sin(t) + d[1] * math.cos(t), 0.0])
    with pytest.raises(ValueError, match="frames_back"):
        step_prior(previous, frame, params, frames_back=3)


def _placed(file: str, rotation_from: str, translation_m) -> FrameResult:
    triangle = np.array([[[2.0, 0.0, -H], [2.0, 1.0, -H], [3.0, 0.0, -H]]])
    return FrameResult(file=file, n_vertices=0, n_faces=0, n_faces_decimated=0, planes=[],
                       floor_plane=[0.0, 1.0, 0.0, H], n_floor_faces=1, sensor_height_m=H,
                       rotation_deg=0.0, estimated_rotation_deg=None,
                       translation_m=list(translation_m), skipped=None, timings_s={},
                       rotation_from=rotation_from, floor_triangles_map=triangle,
                       pose={"rotation_from": rotation_from})


def test_moved_in_map_turns_a_frame_about_its_sensor():
    frame = _placed("1.ply", "odometry_step", (1.0, 0.0))
    moved = moved_in_map(frame, 90.0, (1.0, 1.0), "9.ply")
    # (2, 0) is 1 m ahead of the sensor along x: turned 90 deg it is 1 m along y of (1, 1)
    assert moved.floor_triangles_map[0] == pytest.approx(
        np.array([[1.0, 2.0, -H], [0.0, 2.0, -H], [1.0, 3.0, -H]]))
    assert moved.rotation_deg == 90.0 and moved.translation_m == [1.0, 1.0]
    assert moved.pose["closure"] == {"turn_deg": 90.0, "file": "9.ply"}
    assert frame.floor_triangles_map[0, 0, 0] == 2.0                 # the input is not modified


#: The same hall: frame 1 walks 4 m and turns to the wall y = 12 (it sees no wall frame 0
#: saw); frame 2 turns on the spot towards the corner and sees both y = 12 (shared with frame
#: 1, which fixes its step) and x = 0 (frame 0's), across frame 1's odometry step.
LOOP = {**HALL, "trajectories": [{"name": "t", "poses": [
    {"x": 2.0, "y": 6.0, "yaw_deg": 180.0, "height_m": H, "tilt_deg": -15.0},
    {"x": 2.0, "y": 10.0, "yaw_deg": 90.0, "height_m": H, "tilt_deg": -15.0},
    {"x": 2.0, "y": 10.0, "yaw_deg": 135.0, "height_m": H, "tilt_deg": -15.0}]}]}


@pytest.fixture(scope="module")
def loop(tmp_path_factory):
    capture = tmp_path_factory.mktemp("hall_loop") / "capture"
    write_capture(scene_from_dict(LOOP), capture, spec=SPEC, seed=0,
                  odometry_noise=OdometryNoise(drift_rotation_deg=DRIFT_DEG))
    return capture


@pytest.mark.parametrize("share", [False, True])
def test_a_step_its_walls_fix_closes_a_loop_across_an_odometry_step(loop, share):
    capture = loop
    manifest = json.loads((capture / "capture.json").read_text())
    true = [f["true_pose"]["yaw_deg"] - 180.0 for f in manifest["frames"]]
    params = PipelineParams.from_dict({"pose_source": "planes",
                                       "pose": {"share_closure": share}})
    f0, f1, f2 = map_capture(capture, params).frames
    assert f1.rotation_from == "odometry"                           # no wall: one step's drift
    assert f2.rotation_from == "planes" and f2.pose["anchor"]["frames_back"] == 1
    if not share:
        assert "heading_links" not in f2.pose
        assert [_wrap(f.rotation_deg - t) for f, t in zip((f1, f2), true[1:])] == \
            pytest.approx([DRIFT_DEG, DRIFT_DEG], abs=0.5)
        return
    # frame 2's wall x = 0 gives frame 0's heading back: the 3 deg of frame 1's odometry step
    # (the only one in the loop) come out of frames 1 and 2 alike
    link, = f2.pose["heading_links"]
    assert link["file"] == f0.file and link["frames_back"] == 2 and link["used"] is True
    assert link["innovation_deg"] == pytest.approx(-DRIFT_DEG, abs=0.5)
    assert [_wrap(f.rotation_deg - t) for f, t in zip((f1, f2), true[1:])] == \
        pytest.approx([0.0, 0.0], abs=0.5)
    # the loop's misfit r by the least squares: the odometry step (sigma 2) takes
    # r 2^2 / (2^2 + 2 x 0.25^2), each wall link (sigma 0.25) r 0.25^2 / (...): frame 1 turns
    # by the odometry step's share, frame 2 by it and the link 1 -> 2's
    odometry_share, wall_share = 4.0 / 4.125, 0.0625 / 4.125
    assert f1.pose["closure"]["turn_deg"] / f2.pose["closure"]["turn_deg"] == \
        pytest.approx(odometry_share / (odometry_share + wall_share))
    assert f2.rotation_deg - f1.rotation_deg == pytest.approx(true[2] - true[1], abs=0.5)
