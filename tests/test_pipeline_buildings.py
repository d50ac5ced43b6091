"""The pipeline in building-like scenes (issue 19): the heading chained when no wall matches,
pillars not taken for walls, and pose steps the planes do not constrain said so."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from kinect_model.spec import KinectSpec
from mapping.merge import match_walls, wall_extent, wall_mask
from mapping.params import PipelineParams, WallParams
from mapping.pipeline import map_capture
from scenes.io import scene_from_dict
from sim.capture import write_capture
from sim.odometry import OdometryNoise

SPEC = KinectSpec().with_resolution(160, 120)
H = 0.64                                  # sensor height; levelled floor at z = -H


def _wrap(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


# --------------------------------------------------------------------------------------------
# The wall test (known geometry, no sensor)
# --------------------------------------------------------------------------------------------

def _strip(u0: float, u1: float, n: int = 400) -> np.ndarray:
    """Points on the plane x = 2 (normal along x) from y = u0 to u1, 0.1 - 1.0 m above the
    floor, levelled frame."""
    rng = np.random.default_rng(0)
    y = rng.uniform(u0, u1, n)
    z = rng.uniform(0.1, 1.0, n) - H
    return np.column_stack([np.full(n, 2.0), y, z])


PLANE = np.array([-1.0, 0.0, 0.0, 2.0])      # x = 2, normal towards the sensor


def test_wall_extent_of_a_wall_a_pillar_and_a_plane_across_a_corridor():
    assert wall_extent(_strip(-1.0, 1.0), PLANE, H)[0] == pytest.approx(2.0, abs=0.06)
    # the chord of a 0.3 m pillar a plane picks up: 0.15 m
    pillar = _strip(0.3, 0.45, 100)
    assert wall_extent(pillar, PLANE, H)[0] == pytest.approx(0.15, abs=0.06)
    # a plane across a corridor through a pillar and two 3 cm strips of the side walls
    # 1.7 m apart: the gaps are not bridged, the longest run is the pillar's
    across = np.vstack([_strip(-0.85, -0.82, 40), pillar, _strip(0.82, 0.85, 40)])
    extent, n = wall_extent(across, PLANE, H)
    assert extent == pytest.approx(0.15, abs=0.06) and n == 100
    # the floor's strip at the plane's foot does not count
    foot = np.column_stack([np.full(200, 2.0), np.linspace(-1, 1, 200), np.full(200, -H)])
    assert wall_extent(foot, PLANE, H) == (0.0, 0)


def test_wall_mask_keeps_walls_and_horizontal_planes_drops_pillars():
    planes = np.array([PLANE, PLANE, [0.0, 0.0, 1.0, H]])
    mask = wall_mask([_strip(-1.0, 1.0), _strip(0.3, 0.45, 100), np.zeros((0, 3))], planes, H,
                     WallParams())
    assert mask.tolist() == [True, False, True]
    # too few inliers, however long
    sparse = _strip(-1.0, 1.0, 20)
    assert wall_mask([sparse], PLANE[None], H, WallParams(max_gap_m=1.0)).tolist() == [False]


def test_default_wall_test_keeps_a_desk_front_cut_by_the_view_and_drops_a_square_pillar():
    # exp2 (--odometry-noise 0.05 2, frames 3-6): a desk's 0.75 m high front is seen only
    # 0.40-0.45 m wide at the edge of the view, yet it is the plane that fixes the pose's
    # second translation axis; at min_extent_m 0.5 it was dropped and the boundary error
    # went 1.74 -> 3.10 cm (--pose icp). A 0.3 m square pillar's face stays out.
    def face(u0, u1):
        rng = np.random.default_rng(1)
        n = 400
        z = rng.uniform(0.05, 0.75, n) - H
        return np.column_stack([np.full(n, 2.0), rng.uniform(u0, u1, n), z])
    desk_front, pillar_face = face(1.35, 1.75), face(0.3, 0.6)
    assert wall_extent(desk_front, PLANE, H)[0] == pytest.approx(0.40, abs=1e-9)
    assert wall_extent(pillar_face, PLANE, H)[0] == pytest.approx(0.30, abs=1e-9)
    mask = wall_mask([desk_front, pillar_face], np.array([PLANE, PLANE]), H, WallParams())
    assert mask.tolist() == [True, False]


def test_a_pillar_plane_nearest_the_prior_is_not_matched_when_ineligible():
    # frame a: a wall along y (normal +x) and a pillar's plane 4 deg off it; frame b, turned
    # by 10 deg, sees both. The prior (10 deg) is nearer the pillar's normal: with the pillar
    # ineligible the wall is matched to the wall.
    def plane(deg, d):
        t = math.radians(deg)
        return [math.cos(t), math.sin(t), 0.0, d]
    a = np.array([plane(0, -2.0), plane(4, -1.0)])
    b = np.array([plane(-10.5, -2.0), plane(-6.0, -1.0)])
    both = match_walls(a, b, prior_deg=10.0, gate_deg=10.0)
    assert sorted((m.plane_a, m.plane_b) for m in both) == [(0, 0), (1, 1)]
    walls = match_walls(a, b, prior_deg=10.0, gate_deg=10.0, eligible_a=[True, False],
                        eligible_b=[True, False])
    assert [(m.plane_a, m.plane_b) for m in walls] == [(0, 0)]
    assert walls[0].angle_deg == pytest.approx(10.5)


# --------------------------------------------------------------------------------------------
# The heading chained on a step where no wall matches (a capture)
# --------------------------------------------------------------------------------------------

#: A 12 x 12 m hall. Frames 0 and 1 look at the wall x = 0 from 2 m; frame 2 turns to face
#: the open hall (the nearest wall 9.8 m ahead, the side walls 5.6 and 6.4 m away: none in
#: the 3.5 m range), so it shares no wall with frame 1.
HALL = {
    "name": "hall", "outline": [[0, 0], [12, 0], [12, 12], [0, 12]], "wall_height_m": 2.5,
    "trajectories": [{"name": "t", "poses": [
        {"x": 2.0, "y": 6.0, "yaw_deg": 180.0, "height_m": H, "tilt_deg": -15.0},
        {"x": 2.0, "y": 5.6, "yaw_deg": 170.0, "height_m": H, "tilt_deg": -15.0},
        {"x": 2.2, "y": 5.6, "yaw_deg": 0.0, "height_m": H, "tilt_deg": -15.0}]}],
}
DRIFT_DEG = 3.0


@pytest.fixture(scope="module")
def hall_capture(tmp_path_factory):
    out = tmp_path_factory.mktemp("hall") / "capture"
    write_capture(scene_from_dict(HALL), out, spec=SPEC, seed=0,
                  odometry_noise=OdometryNoise(drift_rotation_deg=DRIFT_DEG))
    return out


def test_no_wall_match_chains_the_previous_estimate_and_the_odometry_step(hall_capture):
    manifest = json.loads((hall_capture / "capture.json").read_text())
    odometry = [f["odometry"]["rotation_deg"] for f in manifest["frames"]]
    true = [f["true_pose"]["yaw_deg"] - manifest["frames"][0]["true_pose"]["yaw_deg"]
            for f in manifest["frames"]]
    assert odometry[2] - true[2] == pytest.approx(2 * DRIFT_DEG)      # two drifting steps
    result = map_capture(hall_capture, PipelineParams(rotation_source="planes"))
    f1, f2 = result.frames[1], result.frames[2]
    assert f1.rotation_from == "planes"
    assert _wrap(f1.rotation_deg - true[1]) == pytest.approx(0.0, abs=0.5)
    assert f2.rotation_from == "odometry_step" and f2.estimated_rotation_deg is None
    # the previous estimate plus the odometry's step: one step's drift, not two
    assert f2.rotation_deg == pytest.approx(f1.rotation_deg + odometry[2] - odometry[1],
                                            abs=1e-9)
    assert _wrap(f2.rotation_deg - true[2]) == pytest.approx(DRIFT_DEG, abs=0.5)
    assert any("frame 2" in note and "odometry's step" in note for note in result.notes)


def test_a_pose_step_no_wall_constrains_is_recorded_as_such(hall_capture):
    result = map_capture(hall_capture, PipelineParams(pose_source="planes"))
    f1, f2 = result.frames[1].pose, result.frames[2].pose
    assert f1["planes_constrain"]["rotation"] is True and f1["n_walls"] >= 1
    assert f2["planes_constrain"] == {"rotation": False, "translation_axes": 0,
                                      "walls_dropped": 0, "walls_disagreeing": 0}
    assert f2["rotation_from"] == "odometry" and f2["n_walls"] == 0
    assert any("frame 2" in note and "do not constrain" in note for note in result.notes)
    # the step itself is the odometry's, chained onto frame 1's plane pose
    manifest = json.loads((hall_capture / "capture.json").read_text())
    odometry = [f["odometry"]["rotation_deg"] for f in manifest["frames"]]
    assert result.frames[2].rotation_deg == pytest.approx(
        result.frames[1].rotation_deg + odometry[2] - odometry[1], abs=1e-6)


def test_wall_params_are_checked():
    with pytest.raises(ValueError, match="min_points"):
        WallParams(min_points=-1)
    params = PipelineParams.from_dict({"walls": {"min_extent_m": 0.8}})
    assert params.walls.min_extent_m == 0.8
    assert dataclasses.asdict(params)["walls"]["max_normal_residual_deg"] == 2.0


def test_floor_just_behind_a_standing_wall_is_moved_onto_it_not_through_a_door():
    from mapping.merge import trim_beyond_walls

    # the wall x = 2 (normal -x, towards the sensor at the origin) stands on the floor for
    # y in [-1, 0.2] and [1.2, 2]; a door between y = 0.2 and 1.2 (no inliers low down)
    wall = np.vstack([_strip(-1.0, 0.2), _strip(1.2, 2.0)])
    lintel = _strip(0.2, 1.2)
    lintel = lintel[lintel[:, 2] + H > 0.5]
    floor = np.array([[2.02, -0.5, -H],      # 2 cm behind the wall: moved onto it
                      [2.02, 0.7, -H],       # 2 cm behind, in the doorway: kept
                      [2.5, -0.5, -H],       # half a metre behind (seen over something): kept
                      [1.9, -0.5, -H]])      # in front: kept
    out = trim_beyond_walls(floor, np.arange(4), PLANE[None], np.array([True]),
                            [np.vstack([wall, lintel])], H, WallParams())
    assert out[0] == pytest.approx([2.0, -0.5, -H])
    assert out[1:] == pytest.approx(floor[1:])
    assert floor[0, 0] == 2.02                               # the input is not modified
    off = trim_beyond_walls(floor, np.arange(4), PLANE[None], np.array([True]),
                            [wall], H, WallParams(trim_depth_m=0.0))
    assert off is floor


# --------------------------------------------------------------------------------------------
# The thesis's experiment 2 with noisy odometry: the desk fronts fix the pose
# --------------------------------------------------------------------------------------------

#: exp2's true trajectory (thesis 3.2): three 70 cm steps, a 28 deg turn, three 70 cm steps
#: to the left; map frame (frame 0's levelled frame), metres.
EXP2_TRUE_XY = [(0.0, 0.0), (-0.7, 0.0), (-1.4, 0.0), (-2.1, 0.0), (-2.1, -0.7), (-2.1, -1.4),
                (-2.1, -2.1)]


@pytest.mark.parametrize("pose_source", ["planes", "icp"])
def test_exp2_with_noisy_odometry_keeps_the_translation_the_desk_fronts_fix(tmp_path,
                                                                          pose_source):
    # Frame 3 sees the side wall and, cut by the edge of the view, 0.45 m of a desk's front
    # parallel to it; that front fixes the translation across the wall, which the odometry
    # (5 cm / 2 deg per step) has 6 cm off. With min_extent_m 0.5 the front was no wall: frame
    # 3 was 11 cm off and frames 5-6 lost their second translation axis (boundary error 1.74
    # -> 3.10 cm at 640x480 with --pose icp).
    from scenes.builtin import get_scene

    capture = tmp_path / "capture"
    write_capture(get_scene("classroom"), capture, spec=SPEC, seed=0,
                  odometry_noise=OdometryNoise(sigma_translation_m=0.05, sigma_rotation_deg=2.0))
    result = map_capture(capture, PipelineParams.from_dict({"pose_source": pose_source,
                                                            "seed": 0}))
    frames = result.frames
    assert len(frames) == len(EXP2_TRUE_XY)
    errors_m = [math.dist(f.translation_m, xy) for f, xy in zip(frames, EXP2_TRUE_XY)]
    assert max(errors_m[:4]) < 0.01
    assert all(abs(_wrap(f.rotation_deg - 28.0)) < 0.2 for f in frames[3:])
    assert [f.pose["planes_constrain"]["translation_axes"] for f in frames[5:]] == [2, 2]
