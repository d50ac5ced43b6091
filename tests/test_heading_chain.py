"""The headings of the used frames by one least-squares solve over the chain (issue 19,
mapping.heading_chain): known answers worked out by hand."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from mapping.capture_io import FrameInput
from mapping.heading_chain import (
    HeadingChain,
    HeadingLink,
    TranslationLink,
    link_innovation,
    solve_headings,
    solve_translations,
    translation_innovation,
)
from mapping.params import PipelineParams
from mapping.results import FrameResult, PreviousFrame

H = 0.64


def test_two_closures_through_one_odometry_step_are_solved_together():
    # 4 frames: the odometry's step 0 -> 1 (sigma 2), the walls' 1 -> 2 and 2 -> 3 (sigma 1)
    # and two closures through the odometry step, walls 0 -> 2 and 0 -> 3 (sigma 1). The
    # normal equations, by hand (x0 = 0):
    #   x1:  (x1 - 10) / 4 - (x2 - x1 - 20)                   = 0  ->  1.25 x1 - x2 = -17.5
    #   x2:  (x2 - x1 - 20) - (x3 - x2 - 30) + (x2 - 26)      = 0  ->  -x1 + 3 x2 - x3 = 16
    #   x3:  (x3 - x2 - 30) + (x3 - 58)                       = 0  ->  -x2 + 2 x3 = 88
    # so x2 = 460/17, x1 = 130/17, x3 = 978/17 (the last closure alone would give x3 = 58 and
    # the first x2 = 26: neither wins, both pull)
    links = [HeadingLink(0, 1, 10.0, 2.0, "odometry"), HeadingLink(1, 2, 20.0, 1.0, "walls"),
             HeadingLink(2, 3, 30.0, 1.0, "walls"), HeadingLink(0, 2, 26.0, 1.0, "walls"),
             HeadingLink(0, 3, 58.0, 1.0, "walls")]
    solved = solve_headings([0.0, 10.0, 30.0, 60.0], links)
    assert solved == pytest.approx([0.0, 130 / 17, 460 / 17, 978 / 17], abs=1e-9)
    # the starting headings only pick the whole turn: a link given 360 deg off is the same
    wrapped = links[:4] + [HeadingLink(0, 3, 58.0 - 360.0, 1.0, "walls")]
    assert solve_headings([0.0, 10.0, 30.0, 60.0], wrapped) == pytest.approx(solved, abs=1e-9)


def test_a_chain_without_loops_is_the_chain():
    links = [HeadingLink(0, 1, 10.0, 2.0, "odometry"), HeadingLink(1, 2, -4.5, 0.25, "walls"),
             HeadingLink(2, 3, 1.25, 2.0, "odometry")]
    solved = solve_headings([3.0, 0.0, 0.0, 0.0], links)
    assert solved == pytest.approx([3.0, 13.0, 8.5, 9.75], abs=1e-12)
    assert solve_headings([7.0], []) == pytest.approx([7.0])


def test_link_innovation_is_the_misfit_over_its_standard_deviation():
    # the chain 0 -> 1 (sigma 2), 1 -> 2 (sigma 1) puts frame 2 at 30 with variance 4 + 1; a
    # link 0 -> 2 of 26 (sigma 1) is 4 deg off with sd sqrt(1 + 5)
    links = [HeadingLink(0, 1, 10.0, 2.0, "odometry"), HeadingLink(1, 2, 20.0, 1.0, "walls")]
    headings = solve_headings([0.0, 0.0, 0.0], links)
    innovation, sd = link_innovation(headings, links, HeadingLink(0, 2, 26.0, 1.0, "walls"))
    assert innovation == pytest.approx(-4.0) and sd == pytest.approx(math.sqrt(6.0))


@pytest.mark.parametrize("kwargs, match", [
    ({"earlier": 2, "later": 2}, "earlier must be < later"),
    ({"earlier": -1}, "earlier must be an int"),
    ({"sigma_deg": 0.0}, "sigma_deg"),
    ({"delta_deg": math.nan}, "delta_deg"),
    ({"source": "icp"}, "source"),
])
def test_bad_links_are_refused(kwargs, match):
    link = {"earlier": 0, "later": 1, "delta_deg": 1.0, "sigma_deg": 1.0, "source": "walls"}
    with pytest.raises(ValueError, match=match):
        HeadingLink(**{**link, **kwargs})


def test_a_frame_without_a_link_is_refused():
    with pytest.raises(ValueError, match="frame 2 has no link"):
        solve_headings([0.0, 1.0, 2.0], [HeadingLink(0, 1, 1.0, 1.0, "odometry")])
    with pytest.raises(ValueError, match=r"links\[0\].later must be < n_frames"):
        solve_headings([0.0, 1.0], [HeadingLink(0, 1, 1.0, 1.0, "odometry"),
                                    HeadingLink(0, 2, 1.0, 1.0, "odometry")][::-1])


def _frame(k: int, rotation_from: str, links=None) -> tuple[FrameInput, FrameResult]:
    """Frame k 1 m along x of frame k - 1, heading 0, one floor triangle 1 m ahead."""
    triangle = np.array([[[k + 1.0, 0.0, -H], [k + 1.0, 1.0, -H], [k + 2.0, 0.0, -H]]])
    pose = {"rotation_from": rotation_from, "anchor": None}
    if links:
        pose["heading_links"] = links
    result = FrameResult(file=f"{k}.ply", n_vertices=0, n_faces=0, n_faces_decimated=0,
                         planes=[], floor_plane=[0.0, 1.0, 0.0, H], n_floor_faces=1,
                         sensor_height_m=H, rotation_deg=0.0, estimated_rotation_deg=None,
                         translation_m=[float(k), 0.0], skipped=None, timings_s={},
                         rotation_from=rotation_from, floor_triangles_map=triangle,
                         pose=pose if k else None)
    reading = FrameInput(file=result.file, path=Path(result.file), translation_m=(k, 0.0),
                         rotation_deg=0.0)
    return reading, result


def _run(change_deg: float, pose_source: str = "planes"):
    chain = HeadingChain(PipelineParams(pose_source=pose_source))
    previous, unremoved, notes = None, [], []
    link = {"file": "0.ply", "frames_back": 2, "heading_change_deg": change_deg, "walls": 1}
    for k, rotation_from, links in [(0, "odometry", None), (1, "odometry", None),
                                    (2, "planes", [link])]:
        reading, result = _frame(k, rotation_from, links)
        previous, result = chain.add(k, reading, result, previous, unremoved, notes)
        unremoved.append((k, result))
        earlier = () if previous is None else (previous,) + previous.earlier
        previous = PreviousFrame(result, reading, np.ones(0, bool), np.ones(0, bool),
                                 earlier=tuple(PreviousFrame(e.result, e.odometry, e.walls,
                                                             e.anchors) for e in earlier))
    return [r for _, r in unremoved], previous, notes


@pytest.mark.parametrize("pose_source", ["planes", "odometry"])
def test_heading_chain_turns_and_moves_the_frames_to_the_solved_headings(pose_source):
    # the odometry step 0 -> 1 (sigma 2 deg), the walls' 1 -> 2 (0 deg, sigma 0.25) and a wall
    # of frame 0 seen by frame 2 that says -3 deg (sigma 0.25): the misfit -3 goes to the
    # links in proportion to their variances, 4 : 0.0625 : 0.0625
    frames, previous, notes = _run(-3.0, pose_source)
    turn_1, turn_2 = -3.0 * 4.0 / 4.125, -3.0 * 4.0625 / 4.125
    assert [f.rotation_deg for f in frames] == pytest.approx([0.0, turn_1, turn_2])
    assert frames[1].pose["step_link"] == {"source": "odometry", "heading_change_deg": 0.0,
                                          "sigma_deg": 2.0}
    assert frames[2].pose["step_link"]["source"] == "walls"
    assert frames[0].pose is None and frames[1].pose["closure"] == {
        "turn_deg": pytest.approx(turn_1), "file": "2.ply"}
    link, = frames[2].pose["heading_links"]
    assert link["used"] is True and link["innovation_deg"] == pytest.approx(-3.0)
    assert link["sd_deg"] == pytest.approx(math.sqrt(0.0625 + 4.0 + 0.0625))
    assert notes == []
    # with a chained pose frame 2's 1 m step from frame 1 turns with frame 1; else the
    # odometry's translations stay
    t = math.radians(turn_1)
    expected = (1.0 + math.cos(t), math.sin(t)) if pose_source == "planes" else (2.0, 0.0)
    assert frames[1].translation_m == pytest.approx([1.0, 0.0])
    assert frames[2].translation_m == pytest.approx(expected)
    # each frame's floor turns about its sensor: frame 1's triangle corner 1 m ahead of it
    assert frames[1].floor_triangles_map[0, 0, :2] == pytest.approx(
        [1.0 + math.cos(t), math.sin(t)])
    assert previous.result is frames[2] and previous.earlier[0].result is frames[1]


def test_a_link_far_off_the_chain_is_left_out_and_noted():
    # 8 deg against the chain's sd sqrt(4.125) = 2.03: more than 3 sds, not the same wall
    frames, _, notes = _run(-8.0)
    assert [f.rotation_deg for f in frames] == [0.0, 0.0, 0.0]
    link, = frames[2].pose["heading_links"]
    assert link["used"] is False and link["innovation_deg"] == pytest.approx(-8.0)
    assert "closure" not in frames[1].pose
    assert len(notes) == 1 and "frame 2 (2.ply)" in notes[0] and "0.ply" in notes[0]


def test_pose_params_check_the_chain_settings():
    for name in ("odometry_heading_sigma_deg", "wall_heading_sigma_deg", "link_gate_sigma",
                 "odometry_translation_sigma_m", "wall_offset_sigma_m"):
        with pytest.raises(ValueError, match=name):
            PipelineParams.from_dict({"pose": {name: 0.0}})


def _x_y_links(earlier, later, x, y, sigma, source):
    return [TranslationLink(earlier, later, (1.0, 0.0), x, sigma, source),
            TranslationLink(earlier, later, (0.0, 1.0), y, sigma, source)]


def test_translations_are_solved_along_the_directions_each_link_fixes():
    # three frames heading 90 deg (their levelled x is the map's y): the odometry's 1 m step
    # 0 -> 1 (sigma 5 cm), a wall across x fixing 1 -> 2 at 1 m (sigma 2 cm) with the
    # odometry's 0 along y, and a wall of frame 0 that frame 2 sees at 1.9 m (sigma 2 cm). By
    # hand, along x: 400 (x1 - 1) - 2500 (x2 - x1 - 1) = 0 and (x2 - x1 - 1) + (x2 - 1.9) = 0,
    # so x2 = 631/330, x1 = 305/330 (the odometry step takes most of the 10 cm misfit)
    links = (_x_y_links(0, 1, 1.0, 0.0, 0.05, "odometry")
             + [TranslationLink(1, 2, (1.0, 0.0), 1.0, 0.02, "walls"),
                TranslationLink(1, 2, (0.0, 1.0), 0.0, 0.05, "odometry"),
                TranslationLink(0, 2, (1.0, 0.0), 1.9, 0.02, "walls")])
    solved = solve_translations([90.0, 90.0, 90.0], np.zeros((3, 2)), links)
    assert solved == pytest.approx(np.array([[0.0, 0.0], [0.0, 305 / 330],
                                             [0.0, 631 / 330]]), abs=1e-9)
    # the first frame's translation is kept and the others follow it
    shifted = solve_translations([90.0, 90.0, 90.0], np.array([[5.0, 1.0]] * 3), links)
    assert shifted == pytest.approx(solved + [5.0, 1.0], abs=1e-9)
    # the misfit of the link 0 -> 2 against the other links alone: 1.9 - 2 = -0.1 m, its sd
    # sqrt(0.02^2 + 0.05^2 + 0.02^2)
    chain = solve_translations([90.0, 90.0, 90.0], np.zeros((3, 2)), links[:-1])
    innovation, sd = translation_innovation([90.0, 90.0, 90.0], chain, links[:-1], links[-1])
    assert innovation == pytest.approx(-0.1) and sd == pytest.approx(math.sqrt(0.0033))


def test_translations_left_open_are_refused():
    with pytest.raises(ValueError, match="translation open"):
        solve_translations([0.0, 0.0], np.zeros((2, 2)),
                           [TranslationLink(0, 1, (1.0, 0.0), 1.0, 0.05, "odometry")])
    with pytest.raises(ValueError, match="direction must be a unit"):
        TranslationLink(0, 1, (1.0, 1.0), 1.0, 0.05, "odometry")
    with pytest.raises(ValueError, match="TranslationLink.sigma_m"):
        TranslationLink(0, 1, (1.0, 0.0), 1.0, -0.05, "odometry")


#: A 12 x 12 m hall, three frames 2-2.4 m from the wall x = 0 facing it, a few degrees apart:
#: every step's walls fix it (a chain of wall steps, no odometry step between).
WALL_CHAIN = {
    "name": "hall", "outline": [[0, 0], [12, 0], [12, 12], [0, 12]], "wall_height_m": 2.5,
    "trajectories": [{"name": "t", "poses": [
        {"x": 2.0, "y": 6.0, "yaw_deg": 180.0, "height_m": H, "tilt_deg": -15.0},
        {"x": 2.2, "y": 6.1, "yaw_deg": 176.0, "height_m": H, "tilt_deg": -15.0},
        {"x": 2.4, "y": 6.2, "yaw_deg": 183.0, "height_m": H, "tilt_deg": -15.0}]}],
}


@pytest.fixture(scope="module")
def wall_chain(tmp_path_factory):
    from kinect_model.spec import KinectSpec
    from scenes.io import scene_from_dict
    from sim.capture import write_capture
    from sim.odometry import OdometryNoise

    out = tmp_path_factory.mktemp("wall_chain") / "capture"
    write_capture(scene_from_dict(WALL_CHAIN), out, spec=KinectSpec().with_resolution(160, 120),
                  seed=0, odometry_noise=OdometryNoise(drift_rotation_deg=2.0))
    return out


@pytest.mark.parametrize("chain_links", ["loops", "all"])
def test_links_across_a_chain_of_wall_steps_only_with_chain_links_all(wall_chain, chain_links):
    from mapping.pipeline import map_capture

    params = PipelineParams.from_dict({"pose_source": "planes",
                                       "pose": {"chain_links": chain_links}})
    f0, f1, f2 = map_capture(wall_chain, params).frames
    assert [f.rotation_from for f in (f1, f2)] == ["planes", "planes"]
    assert f2.pose["step_link"]["source"] == "walls"
    if chain_links == "loops":
        # the walls between fix every step: frame 0's wall would only weigh them again
        assert "heading_links" not in f2.pose and "closure" not in f1.pose
        return
    link, = f2.pose["heading_links"]
    assert link["file"] == f0.file and link["frames_back"] == 2 and link["used"] is True
    # the same wall x = 0 seen from frames 0 and 2: its heading change is theirs, 3 deg
    assert link["heading_change_deg"] == pytest.approx(3.0, abs=0.3)


@pytest.mark.parametrize("recorded, sigma_deg, sigma_m", [
    ({"model": "gaussian_per_step", "sigma_rotation_deg": 1.0, "sigma_translation_m": 0.02},
     1.0, 0.02),
    ({"model": "gaussian_per_step", "sigma_rotation_deg": 0.0, "drift_rotation_deg": 3.0},
     2.0, 0.05),                                  # a drift alone records no per-step error
    (None, 2.0, 0.05)])
def test_odometry_links_are_weighted_by_the_captures_odometry_noise(recorded, sigma_deg,
                                                                    sigma_m):
    chain = HeadingChain(PipelineParams(pose_source="planes"), recorded)
    reading, result = _frame(0, "odometry")
    chain.add(0, reading, result, None, [], [])
    reading, result = _frame(3, "odometry")        # three capture steps on from frame 0
    link = chain.step_link(3, reading, result)
    assert link.source == "odometry" and link.sigma_deg == pytest.approx(sigma_deg * math.sqrt(3))
    x, y = chain.step_translation_links(3, reading, result)
    assert x.sigma_m == pytest.approx(sigma_m * math.sqrt(3)) and x.offset_m == pytest.approx(3.0)
    assert y.offset_m == pytest.approx(0.0)


def test_a_frame_placed_by_walls_the_gate_leaves_out_falls_back_to_the_odometrys_step():
    # frame 2 shares no wall with frame 1; a wall of frame 0 put its heading at -10 deg, more
    # than 3 sds from the odometry's chain (sd sqrt(0.0625 + 2 x 4) = 2.85): left out, the
    # frame turns back to the odometry's step (0 deg) and its translation to the odometry's
    # step from frame 1
    chain = HeadingChain(PipelineParams(pose_source="planes"))
    previous, unremoved, notes = None, [], []
    link = {"file": "0.ply", "frames_back": 2, "heading_change_deg": -10.0, "walls": 1,
            "translation_fixed": [{"direction": [0.0, 1.0], "offset_m": 0.3}]}
    for k, rotation_from in enumerate(["odometry", "odometry", "map_walls"]):
        reading, result = _frame(k, rotation_from, [link] if k == 2 else None)
        if k == 2:
            result = dataclasses.replace(result, rotation_deg=-10.0, translation_m=[2.0, 0.3],
                                         pose={**result.pose, "anchor": {"frames_back": 2},
                                               "relative_levelled": {
                                                   "translation_m": [2.0, 0.3, 0.0]},
                                               "translation_components": [
                                                   {"direction": [0.0, 1.0, 0.0],
                                                    "from": "walls"}]})
        previous, result = chain.add(k, reading, result, previous, unremoved, notes)
        unremoved.append((k, result))
        previous = PreviousFrame(result, reading, np.ones(0, bool), np.ones(0, bool))
    f2 = unremoved[2][1]
    assert f2.pose["heading_links"][0]["used"] is False
    assert f2.pose["heading_links"][0]["translation_fixed"][0]["used"] is False
    assert f2.rotation_deg == pytest.approx(0.0, abs=1e-9)
    assert f2.translation_m == pytest.approx([2.0, 0.0], abs=1e-9)
    assert f2.pose["closure"]["turn_deg"] == pytest.approx(10.0) and len(notes) == 1
