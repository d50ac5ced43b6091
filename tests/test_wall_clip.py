"""The map's floor clipped behind known walls (issue 19, mapping.wall_clip): the 5 cm pixels
that straddle a wall keep no floor beyond it; a doorway's floor, and the floor on a wall's far
side, are kept."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

from eval.experiments import params_for_rules
from eval.metrics import world_to_map
from kinect_model.spec import KinectSpec
from mapping.params import PipelineParams, WallParams
from mapping.pipeline import map_capture
from mapping.wall_clip import (
    FOOT_PIECE_M,
    behind_walls,
    clip_geometry,
    clip_map,
    clip_pieces,
    wall_footings,
)
from scenes.io import scene_from_dict
from sim.capture import write_capture

H = 0.64                                     # sensor height; levelled floor at z = -H
PLANE = np.array([-1.0, 0.0, 0.0, 2.0])      # the wall x = 2, normal towards the sensor


def _face(u0: float, u1: float, z0: float = 0.0, z1: float = 2.0, n: int = 1000,
          seed: int = 0) -> np.ndarray:
    """Inliers of the plane x = 2 from y = u0 to u1, z0 - z1 above the floor, levelled."""
    rng = np.random.default_rng(seed)
    return np.column_stack([np.full(n, 2.0), rng.uniform(u0, u1, n),
                            rng.uniform(z0, z1, n) - H])


def _wall_with_door() -> np.ndarray:
    """The wall x = 2 for y in [-1.5, -0.4] and [0.4, 1.5], a 0.8 m door between them with a
    lintel from 2.0 m up."""
    return np.vstack([_face(-1.5, -0.4, seed=1), _face(0.4, 1.5, seed=2),
                      _face(-0.4, 0.4, 2.0, 2.5, 100, seed=3)])


def test_wall_footings_end_at_a_door_and_ignore_a_panel_off_the_floor():
    params = WallParams()
    # a plane fitted 1 deg off vertical: its trace at the floor would be 1 cm off the foot
    tilted = np.array([-math.cos(math.radians(1.0)), 0.0, math.sin(math.radians(1.0)), 2.0])
    pieces = wall_footings(_wall_with_door(), tilted, H, min_height_m=params.min_height_m,
                           max_height_m=params.clip_band_m, max_gap_m=params.clip_max_gap_m)
    assert pieces[:, 2] == pytest.approx(2.0, abs=1e-12)       # the foot's line is x = 2
    assert np.all(pieces[:, 1] - pieces[:, 0] <= FOOT_PIECE_M + 1e-9)
    # u runs along (-n_y, n_x) with n = (-1, 0) towards the sensor: y = -u. The stretches
    # end at the extreme inliers seen (within their spacing of the jambs), never in the door
    y = -pieces[:, :2]
    assert y.min() == pytest.approx(-1.5, abs=0.06) and y.max() == pytest.approx(1.5, abs=0.06)
    assert not np.any((y > -0.4 + 1e-9) & (y < 0.4 - 1e-9))
    assert np.sum(pieces[:, 1] - pieces[:, 0]) == pytest.approx(2.2, abs=0.12)
    # a desk's modesty panel 0.3 - 0.7 m above the floor does not stand on it
    panel = _face(-1.0, 1.0, 0.3, 0.7)
    assert wall_footings(panel, PLANE, H, min_height_m=params.min_height_m,
                         max_height_m=params.clip_band_m,
                         max_gap_m=params.clip_max_gap_m).shape == (0, 3)


def test_a_plane_a_little_off_the_walls_direction_cuts_at_the_walls_foot():
    # Kinect noise turned the library's walls 0.3 deg in every frame: one trace for the whole
    # wall would be 8 mm off at the ends of 3 m; piece by piece it stays within 1.5 mm
    turn = math.radians(0.3)
    plane = np.array([-math.cos(turn), -math.sin(turn), 0.0, 2.0])
    region = behind_walls([_frame(_face(-1.5, 1.5, n=3000), plane=plane)], PipelineParams())
    floor = box(-0.5, -1.5, 2.03, 1.5)
    clipped = clip_geometry(floor, region)
    # away from the ends' margins: nothing left 1.5 mm or more beyond the wall, all kept up
    # to 1.5 mm before it
    assert clipped.intersection(box(2.0015, -1.4, 2.1, 1.4)).area == pytest.approx(0.0,
                                                                                 abs=1e-9)
    assert clipped.intersection(box(-0.5, -1.4, 1.9985, 1.4)).area == pytest.approx(
        2.4985 * 2.8)


def _frame(points, plane=PLANE, rotation_deg=0.0, translation=(0.0, 0.0)):
    """What behind_walls reads of a FrameResult (levelled planes and their inliers)."""
    return SimpleNamespace(skipped=None, sensor_height_m=H, rotation_deg=rotation_deg,
                           translation_m=list(translation),
                           pose_planes_levelled=np.array([plane]),
                           plane_points_levelled=[points])


def test_straddling_floor_is_cut_at_the_wall_and_the_doorway_floor_is_kept():
    params = PipelineParams()
    region = behind_walls([_frame(_wall_with_door())], params)
    # the straddle: the floor's pixels reach 3 cm beyond the wall along its whole length, and
    # through the door (|y| < 0.4) the floor goes on to x = 3.5 (the next room's, seen through
    # it); the next room's floor behind the wall (x > 2.12, the wall's far side) is seen too
    floor = shapely.union_all([box(-0.5, -1.5, 2.03, 1.5), box(2.0, -0.4, 3.5, 0.4),
                               box(2.12, -1.0, 3.5, -0.6)])
    clipped = clip_geometry(floor, region)
    beyond = box(2.0, -1.5, 2.05, 1.5)
    # left beyond the wall: the doorway's 0.8 m by 5 cm, and at the four ends of the two
    # stretches the 3 cm straddle along the strip's 5 cm end margin plus what the last inlier
    # seen falls short of the wall's end (a few cm)
    assert clipped.intersection(beyond).area == pytest.approx(
        0.8 * 0.05 + 4 * 0.05 * 0.03, abs=4 * 0.06 * 0.03)
    assert floor.intersection(beyond).area == pytest.approx(0.8 * 0.05 + 2.2 * 0.03, abs=1e-9)
    # the floor in front of the wall and on its far side is all kept
    assert clipped.intersection(box(-0.5, -1.5, 2.0, 1.5)).area == pytest.approx(2.5 * 3.0)
    assert clipped.intersection(box(2.05, -1.5, 3.5, 1.5)).area == pytest.approx(
        floor.intersection(box(2.05, -1.5, 3.5, 1.5)).area)
    # the same in the map frame of a frame turned by 90 deg and moved: the strip moves with it
    turned = behind_walls([_frame(_wall_with_door(), rotation_deg=90.0,
                                  translation=(1.0, -2.0))], params)
    moved = shapely.affinity.translate(shapely.affinity.rotate(region, 90.0, origin=(0, 0)),
                                       1.0, -2.0)
    assert turned.symmetric_difference(moved).area == pytest.approx(0.0, abs=1e-9)


def test_contour_pieces_are_cut_too_and_keep_their_orientation():
    region = behind_walls([_frame(_face(-1.5, 1.5))], PipelineParams())
    outer = np.array([[-0.5, -1.5], [2.05, -1.5], [2.05, 1.5], [-0.5, 1.5], [-0.5, -1.5]])
    hole = np.array([[0.0, 0.0], [0.0, 0.5], [0.5, 0.5], [0.5, 0.0], [0.0, 0.0]])
    # a piece beyond the wall's end (y > 1.5), 1 cm behind its plane: not cut
    aside = np.array([[2.01, 1.6], [2.31, 1.6], [2.31, 1.9], [2.01, 1.9], [2.01, 1.6]])
    pieces = clip_pieces([(outer, [hole]), (aside, [])], region, 0.05)
    assert len(pieces) == 2
    ring, holes = pieces[0]
    cut = Polygon(ring, holes)
    assert cut.intersection(box(2.0, -1.35, 2.1, 1.35)).area == pytest.approx(0.0, abs=1e-12)
    # all of the piece in front of the wall is kept (and the hole)
    assert cut.intersection(box(-0.5, -1.5, 2.0, 1.5)).area == pytest.approx(2.5 * 3.0 - 0.25)
    assert Polygon(ring).exterior.is_ccw and len(holes) == 1
    assert not Polygon(holes[0]).exterior.is_ccw
    assert Polygon(*pieces[1]).area == pytest.approx(0.09)


def test_clip_map_is_off_under_the_thesis_rules():
    assert params_for_rules(PipelineParams(), "thesis").walls.clip_floor is False
    assert params_for_rules(PipelineParams(), "floorbench").walls.clip_floor is True
    floor = box(0.0, -1.0, 2.03, 1.0)
    contours = SimpleNamespace(pieces_m=[], outer_m=None, holes_m=[])
    off = PipelineParams.from_dict({"walls": {"clip_floor": False}})
    assert clip_map(floor, contours, [_frame(_face(-1.5, 1.5))], off) == (floor, contours, None)
    with pytest.raises(ValueError, match="clip_depth_m"):
        WallParams(clip_depth_m=0.0)
    with pytest.raises(ValueError, match="clip_floor"):
        WallParams(clip_floor=1)


# --------------------------------------------------------------------------------------------
# A capture: two rooms joined by a door, the sensor looking through it
# --------------------------------------------------------------------------------------------

#: Two rooms side by side, the 0.12 m wall between them (its near face x = FACE) with a 0.8 m
#: door at y = 1.1 - 1.9; the sensor 1.26 m from the wall looks through the door along +x.
#: The raster's grid starts at the far end of the floor seen through the door, which puts the
#: wall 2 cm past a pixel edge: the pixels along it have their centres on the floor side.
FACE = 3.06
ROOMS = {
    "name": "rooms", "outline": [[0, 0], [6.18, 0], [6.18, 3], [0, 3]], "wall_height_m": 2.5,
    "walls": [{"name": "middle", "start": [3.12, 0.0], "end": [3.12, 3.0], "thickness_m": 0.12,
               "height_m": 2.5, "openings": [{"offset_m": 1.1, "width_m": 0.8,
                                               "height_m": 2.0}]}],
    "trajectories": [{"name": "t", "poses": [
        {"x": 1.8, "y": 1.5, "yaw_deg": 0.0, "height_m": H, "tilt_deg": -15.0},
        {"x": 1.8, "y": 1.3, "yaw_deg": 10.0, "height_m": H, "tilt_deg": -15.0}]}],
}


@pytest.fixture(scope="module")
def rooms_maps(tmp_path_factory):
    capture = tmp_path_factory.mktemp("rooms") / "capture"
    write_capture(scene_from_dict(ROOMS), capture, spec=KinectSpec().with_resolution(160, 120),
                  seed=0)
    import json

    first = json.loads((capture / "capture.json").read_text())["frames"][0]["true_pose"]
    on = map_capture(capture, PipelineParams.for_experiment("exp2"))
    off = map_capture(capture, PipelineParams.from_dict(
        {**PipelineParams.for_experiment("exp2").to_dict(), "walls": {"clip_floor": False}}))
    return on, off, first


def _in_map(geometry, first_pose):
    return shapely.transform(geometry, lambda xy: world_to_map(xy, first_pose))


def test_a_mapped_wall_keeps_no_floor_beyond_it_and_the_door_stays_open(rooms_maps):
    on, off, first = rooms_maps
    assert on.wall_clip is not None and off.wall_clip is None
    # 5 cm beyond the wall's near face, beside the door (where the wall stands)
    beside_door = _in_map(shapely.union_all([box(FACE, 0.0, FACE + 0.05, 1.1),
                                             box(FACE, 1.9, FACE + 0.05, 3.0)]), first)
    straddle = off.floor_geometry.intersection(beside_door).area
    assert straddle > 0.002                       # the pixels straddle the wall without it
    # left: the strips stop 5 cm short of each end of the wall seen (at the jambs and at the
    # edges of the view, 2 cm of straddle along each)
    assert on.floor_geometry.intersection(beside_door).area < 0.4 * straddle
    for outer, holes in on.contour_pieces_m:
        assert Polygon(outer, holes).intersection(beside_door).area < 0.4 * straddle
    # the floor seen through the door, in the doorway and in the next room, is kept whole
    through = _in_map(box(FACE, 0.0, 6.18, 3.0), first).difference(beside_door)
    seen = off.floor_geometry.intersection(through).area
    assert seen > 0.5
    assert on.floor_geometry.intersection(through).area == pytest.approx(seen, abs=1e-4)
    # nothing else moves: the floor in front of the wall is the same
    near = _in_map(box(0.0, 0.0, FACE, 3.0), first)
    assert on.floor_geometry.intersection(near).area == pytest.approx(
        off.floor_geometry.intersection(near).area, abs=1e-5)


def test_the_cut_leaves_no_zero_area_hole():
    # a hole of 4e-18 m² (two vertices 1e-15 m apart), as the cut of a library office map left
    # two: dropped, while a real 1 cm² hole stays
    sliver = [(0.5, 0.5), (0.5 + 1e-15, 0.5), (0.4932, 0.508)]
    real = [(0.2, 0.2), (0.21, 0.2), (0.21, 0.21), (0.2, 0.21)]
    floor = Polygon([(0, 0), (1, 0), (1, 1), (0, 1)], [sliver, real])
    cut = clip_geometry(floor, box(0.9, 0.0, 1.0, 1.0))
    assert isinstance(cut, Polygon) and len(cut.interiors) == 1
    assert cut.area == pytest.approx(0.9 - 1e-4, abs=1e-12)
