"""Issue 19's pose fixes: the walls of a step agree on its heading, a wall with a door anchors a
step, and ICP leaves the heading alone where no plane fixed it (mapping.pose_step, merge)."""

import math

import numpy as np
import pytest

from mapping.merge import WallMatch, wall_extent, wall_mask
from mapping.params import PipelineParams, PoseParams, WallParams
from mapping.pose import yaw_deg_of
from mapping.pose_step import _pose_from_planes, anchor_mask, heading_consensus
from mapping.results import FrameResult

HEIGHT = 0.6          # sensor above the floor, metres (levelled frame: floor at z = -0.6)


def _match(a: int, b: int, angle_deg: float) -> WallMatch:
    return WallMatch(plane_a=a, plane_b=b, angle_deg=angle_deg, residual_deg=0.0,
                     offset_residual_m=0.0, weight=1)


def _pairs(matches):
    return [(m.plane_a, m.plane_b) for m in matches]


ALL = np.ones(4, dtype=bool)


def test_a_wall_disagreeing_with_the_best_supported_one_is_left_out():
    # The T-junction step of issue 19: a 1.9 m wall (525 / 532 inliers) says -0.12 deg, a
    # 0.55 m face (448 / 1140) -2.90 deg; Kabsch between them was 1.4 deg off.
    matches = [_match(1, 1, -0.12), _match(2, 2, -2.90)]
    kept, disagreeing = heading_consensus(matches, [], ALL, ALL, np.array([2000, 525, 448]),
                                          np.array([2000, 532, 1140]), 1.0)
    assert _pairs(kept) == [(1, 1)] and disagreeing == 1


def test_walls_that_agree_are_all_kept_the_reference_first():
    matches = [_match(1, 1, 10.0), _match(2, 3, 10.6), _match(3, 2, 9.5)]
    kept, disagreeing = heading_consensus(matches, [], ALL, ALL, np.array([9, 100, 300, 200]),
                                          np.array([9, 400, 250, 350]), 1.2)
    # weights min(a, b): (1,1) 100, (2,3) 300, (3,2) 200 -> (2,3) is the reference
    assert _pairs(kept) == [(2, 3), (1, 1), (3, 2)] and disagreeing == 0
    # (3, 2) is 1.1 deg from the reference's 10.6: out with a tolerance of 1 deg
    kept, disagreeing = heading_consensus(matches, [], ALL, ALL, np.array([9, 100, 300, 200]),
                                          np.array([9, 400, 250, 350]), 1.0)
    assert _pairs(kept) == [(2, 3), (1, 1)] and disagreeing == 1


def test_the_thesis_pair_the_assignment_gave_away_comes_back():
    # The narrow-door step: the pose paired wall 1 with a smaller plane 2 (439 inliers) beside
    # the same wall, 2.25 deg turned; the thesis paired it with plane 1 (969).
    pose = [_match(1, 2, -2.38)]
    thesis = [_match(1, 1, -0.13)]
    kept, disagreeing = heading_consensus(pose, thesis, ALL, ALL, np.array([2000, 744]),
                                          np.array([2000, 969, 439]), 1.0)
    assert _pairs(kept) == [(1, 1)] and kept[0].angle_deg == -0.13 and disagreeing == 1
    # ... but not a thesis pair of two parallel walls 0.6 m apart (no offset gate in 2.5)
    far = [WallMatch(plane_a=1, plane_b=1, angle_deg=-0.13, residual_deg=0.0,
                     offset_residual_m=0.6, weight=1)]
    kept, disagreeing = heading_consensus(pose, far, ALL, ALL, np.array([2000, 744]),
                                          np.array([2000, 969, 439]), 1.0, max_offset_m=0.25)
    assert _pairs(kept) == [(1, 2)] and disagreeing == 0


def test_only_anchoring_pairs_set_the_reference():
    # the large pair's planes are too short to anchor: the smaller anchored pair decides
    anchors_a = np.array([True, False, True])
    matches = [_match(1, 1, 5.0), _match(2, 2, 0.0)]
    kept, disagreeing = heading_consensus(matches, [], anchors_a, ALL, np.array([9, 900, 100]),
                                          np.array([9, 900, 100]), 1.0)
    assert _pairs(kept) == [(2, 2)] and disagreeing == 1
    # none anchors: nothing to judge by, the matches stay as they were
    kept, disagreeing = heading_consensus(matches, [], np.zeros(3, bool), ALL,
                                          np.array([9, 900, 100]), np.array([9, 900, 100]), 1.0)
    assert _pairs(kept) == [(1, 1), (2, 2)] and disagreeing == 0


def test_heading_differences_wrap_around_a_half_turn():
    matches = [_match(1, 1, 179.8), _match(2, 2, -179.7)]      # 0.5 deg apart across +-180
    kept, _ = heading_consensus(matches, [], ALL, ALL, np.array([9, 500, 400]),
                                np.array([9, 500, 400]), 1.0)
    assert _pairs(kept) == [(1, 1), (2, 2)]


def _wall_points(pieces, y=-1.0, step=0.05):
    """Inliers of the wall y = const (levelled frame) along x: a column of points at the centre
    of every 5 cm bin of each ``(start, stop)`` piece, and one 1 mm short of the last piece's
    end (the bins start at that extreme point; the others then lie mid-bin, not on bin
    edges where rounding would decide), 0.3 - 1.5 m above the floor."""
    xs = np.concatenate([np.arange(a + step / 2, b - 1e-9, step) for a, b in pieces]
                        + [[pieces[-1][1] - 0.001]])
    zs = np.linspace(0.3, 1.5, 5) - HEIGHT
    x, z = np.meshgrid(xs, zs)
    return np.column_stack([x.ravel(), np.full(x.size, y), z.ravel()])


WALL = np.array([0.0, 1.0, 0.0, 1.0])          # y = -1, normal towards the sensor


def test_a_wall_in_pieces_measures_its_pieces_summed():
    door = _wall_points([(0.0, 0.40), (1.15, 1.55)])        # 0.40 m, a 0.75 m door, 0.40 m
    assert wall_extent(door, WALL, HEIGHT)[0] == pytest.approx(0.40)
    extent, n = wall_extent(door, WALL, HEIGHT, min_piece_m=0.35)
    assert extent == pytest.approx(0.80) and n == (2 * 8 + 1) * 5
    # a plane cut through a 0.3 m pillar and two 0.1 m strips of other walls: no piece counts
    cut = _wall_points([(0.0, 0.10), (0.6, 0.9), (1.4, 1.5)])
    assert wall_extent(cut, WALL, HEIGHT, min_piece_m=0.35)[0] == 0.0


def test_a_wall_with_a_door_anchors_a_step_and_a_pillar_or_a_desk_front_does_not():
    planes = np.array([[0.0, 0.0, 1.0, HEIGHT], WALL, WALL, WALL, WALL])
    points = [np.zeros((0, 3)),
              _wall_points([(0.0, 0.40), (1.15, 1.55)]),        # the door's wall
              _wall_points([(0.0, 0.30)]),                      # a pillar's face
              _wall_points([(0.0, 0.45)]),                      # a desk's front
              _wall_points([(0.0, 0.30), (1.0, 1.3)])]          # two pillars in a row
    params = PipelineParams()
    assert anchor_mask(points, planes, HEIGHT, params).tolist() == [True, True, False, False,
                                                                    False]
    # the walls' own mask (the longest piece) is unchanged: the desk's front is a wall
    assert wall_mask(points, planes, HEIGHT, params.walls).tolist() == [True, True, False, True,
                                                                        False]
    # pieces must each be a wall's min_extent_m long
    shorter = PipelineParams(walls=WallParams(min_extent_m=0.45))
    assert anchor_mask(points, planes, HEIGHT, shorter).tolist() == [True, False, False, False,
                                                                     False]


def _corner_points() -> np.ndarray:
    """Floor and two walls of a corner (levelled frame a) with their normals, (n, 6)."""
    g = np.linspace(-1.0, 1.0, 21)
    u, v = np.meshgrid(g, g)
    floor = np.column_stack([u.ravel() + 2.0, v.ravel(), np.full(u.size, -HEIGHT)])
    h = np.linspace(0.1, 1.2, 12) - HEIGHT
    s, z = np.meshgrid(g, h)
    front = np.column_stack([np.full(s.size, 3.0), s.ravel(), z.ravel()])     # x = 3
    side = np.column_stack([s.ravel() + 2.0, np.full(s.size, 1.5), z.ravel()])  # y = 1.5
    return np.vstack([np.column_stack([floor, np.tile([0.0, 0.0, 1.0], (len(floor), 1))]),
                      np.column_stack([front, np.tile([-1.0, 0.0, 0.0], (len(front), 1))]),
                      np.column_stack([side, np.tile([0.0, -1.0, 0.0], (len(side), 1))])])


@pytest.mark.parametrize("free_heading, expected_yaw", [(False, 0.0), (True, 3.0)])
def test_icp_turns_the_heading_only_where_allowed(free_heading, expected_yaw):
    # Frame b is frame a turned by 3 deg; no wall was matched, the odometry's step says 0.
    # ICP on the corner's points finds the 3 deg only when it may turn the heading.
    a = _corner_points()
    turn = math.radians(3.0)
    r = np.array([[math.cos(turn), -math.sin(turn), 0.0], [math.sin(turn), math.cos(turn), 0.0],
                  [0.0, 0.0, 1.0]])
    b_points = a[:, :3] @ r          # p_a = R p_b  ->  p_b = R^T p_a (rows: p @ R)
    previous = FrameResult(file="a.ply", n_vertices=0, n_faces=0, n_faces_decimated=0,
                           planes=[], floor_plane=[0.0, -1.0, 0.0, HEIGHT], n_floor_faces=1,
                           sensor_height_m=HEIGHT, rotation_deg=0.0,
                           estimated_rotation_deg=None, translation_m=[0.0, 0.0],
                           skipped=None, timings_s={}, icp_points_levelled=a,
                           pose_planes_levelled=np.array([[0.0, 0.0, 1.0, HEIGHT]]))
    params = PipelineParams(pose_source="icp",
                            pose=PoseParams(icp_free_heading=free_heading, icp_iterations=30))
    relative, source, *_ , refined = _pose_from_planes(
        previous, HEIGHT, np.array([[0.0, 0.0, 1.0, HEIGHT]]), [], (0.0, np.zeros(3)), params,
        np.column_stack([b_points, a[:, 3:]]), [], [])
    assert refined
    assert yaw_deg_of(relative.rotation) == pytest.approx(expected_yaw, abs=0.05)
    assert source == ("icp" if free_heading else "odometry")


def test_pose_params_refuse_bad_values():
    with pytest.raises(ValueError, match="heading_tolerance_deg"):
        PoseParams(heading_tolerance_deg=0.0)
    with pytest.raises(ValueError, match="icp_free_heading"):
        PoseParams(icp_free_heading=1)


def _rotation_step(extra: bool, turn_deg: float = 2.0):
    """A step whose only shared wall is among the pose-only planes: frame b turned by
    ``turn_deg`` from frame a, the odometry saying 0.5 deg; the thesis matched no wall."""
    from pathlib import Path

    from mapping.capture_io import FrameInput
    from mapping.pose_step import FrameSurfaces, extend_pose
    from mapping.ransac import Plane
    from mapping.results import PreviousFrame

    t = math.radians(turn_deg)
    floor_row = [0.0, 0.0, 1.0, HEIGHT]
    planes_a = np.array([floor_row, [0.0, 1.0, 0.0, 1.5]])
    planes_b = np.array([floor_row, [math.sin(t), math.cos(t), 0.0, 1.5]])
    sizes = np.array([3000, 400])
    result = FrameResult(file="a.ply", n_vertices=0, n_faces=0, n_faces_decimated=0,
                         planes=[], floor_plane=[0.0, -1.0, 0.0, HEIGHT], n_floor_faces=1,
                         sensor_height_m=HEIGHT, rotation_deg=10.0, estimated_rotation_deg=None,
                         translation_m=[1.0, 2.0], skipped=None, timings_s={},
                         pose_planes_levelled=planes_a, pose_plane_sizes=sizes)
    before = FrameInput(file="a.ply", path=Path("a.ply"), translation_m=(1.0, 2.0),
                        rotation_deg=7.0)
    after = FrameInput(file="b.ply", path=Path("b.ply"), translation_m=(1.0, 2.0),
                       rotation_deg=7.5)
    both = np.ones(2, dtype=bool)
    previous = PreviousFrame(result=result, odometry=before, walls=both, anchors=both)
    surfaces = FrameSurfaces([], planes_b, sizes, [np.zeros((0, 3))] * 2, both, both,
                             np.zeros((0, 6)), [])
    floor = Plane(abcd=np.array([0.0, -1.0, 0.0, HEIGHT]), inliers=np.zeros(0, np.int64),
                  centroid=np.zeros(3))
    params = PipelineParams(rotation_source="planes",
                            pose=PoseParams(rotation_extra_planes=extra))
    return extend_pose(previous, after, floor, surfaces, None, params, [])


def test_rotation_planes_takes_the_heading_from_pose_only_walls_when_asked():
    step = _rotation_step(extra=True)
    assert step.rotation_from == "pose_planes"
    assert step.rotation_deg == pytest.approx(10.0 + 2.0, abs=1e-9)
    assert [(m.plane_a, m.plane_b) for m in step.matches] == [(1, 1)]
    # off (the default): the previous rotation plus the odometry's 0.5 deg step
    step = _rotation_step(extra=False)
    assert step.rotation_from == "odometry_step"
    assert step.rotation_deg == pytest.approx(10.5, abs=1e-12)
    # a turn beyond the match gate (10 deg from the odometry's step) is no match: chained
    step = _rotation_step(extra=True, turn_deg=12.0)
    assert step.rotation_from == "odometry_step"


def test_the_pose_record_says_how_many_walls_disagreed():
    from pathlib import Path

    from mapping.capture_io import FrameInput
    from mapping.pose import RelativePose
    from mapping.pose_step import PoseStep, pose_record
    from mapping.ransac import Plane
    from mapping.results import PreviousFrame

    result = FrameResult(file="a.ply", n_vertices=0, n_faces=0, n_faces_decimated=0,
                         planes=[], floor_plane=[0.0, 1.0, 0.0, HEIGHT], n_floor_faces=1,
                         sensor_height_m=HEIGHT, rotation_deg=0.0, estimated_rotation_deg=None,
                         translation_m=[0.0, 0.0], skipped=None, timings_s={})
    before = FrameInput(file="a.ply", path=Path("a.ply"), translation_m=(0.0, 0.0),
                        rotation_deg=0.0)
    previous = PreviousFrame(result=result, odometry=before, walls=np.ones(0, bool),
                             anchors=np.ones(0, bool))
    step = PoseStep(0.5, "planes", (0.7, 0.0), RelativePose(np.eye(3), np.zeros(3), 3, 2, 2),
                    [], [_match(1, 1, 0.5)], disagreeing=2)
    floor = Plane(abcd=np.array([0.0, 1.0, 0.0, HEIGHT]), inliers=np.zeros(0, np.int64),
                  centroid=np.zeros(3))
    after = FrameInput(file="b.ply", path=Path("b.ply"), translation_m=(0.7, 0.0),
                       rotation_deg=2.0)
    record = pose_record(previous, after, floor, np.eye(3), 0.5, (0.7, 0.0), "planes", step, [],
                         PipelineParams(pose_source="planes"))
    assert record["planes_constrain"]["walls_disagreeing"] == 2 and record["n_walls"] == 1
