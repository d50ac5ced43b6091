"""Properties every score must have (issue 16): no dependence on the world's axes, continuity
under tiny moves, every piece and every ring counted, and the thesis's own rules reproducing
the figures measured on experiment 2."""

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPolygon, Polygon, box

from eval.metrics import (
    boundary_distances,
    boundary_error_cm,
    contour_error_cm,
    contour_error_phases,
    map_to_world,
    score_map,
    world_to_map,
)

# A room with a pillar (a hole in the observed floor) and a second, separate room.
ROOM = Polygon([(0, 0), (5.1, 0), (5.1, 3.0), (2.0, 3.0), (2.0, 5.0), (0, 5.0)],
               holes=[[(3.0, 1.0), (3.0, 1.4), (3.4, 1.4), (3.4, 1.0)]])
SECOND = box(7.0, 0.5, 9.0, 2.5)
TRUTH_WORLD = MultiPolygon([ROOM, SECOND])
FREE_WORLD = box(-1, -1, 10, 6)
POSE = {"x": 1.0, "y": 1.5, "yaw_deg": 20.0}

SCALARS = ("boundary_error_cm", "hausdorff95_cm", "contour_error_cm", "contour_error_std_cm",
           "contour_error_single_cm", "contour_error_exact_cm", "gt_to_map_error_cm", "iou",
           "precision", "recall", "false_floor_m2", "coverage")


def rigid(geometry, angle_deg: float, offset: tuple[float, float]):
    """``geometry`` turned about the origin by ``angle_deg`` and moved by ``offset``."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    return shapely.transform(geometry, lambda xy: xy @ np.array([[c, s], [-s, c]])
                             + np.asarray(offset))


def rigid_pose(pose: dict, angle_deg: float, offset: tuple[float, float]) -> dict:
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    x, y = pose["x"], pose["y"]
    return {"x": c * x - s * y + offset[0], "y": s * x + c * y + offset[1],
            "yaw_deg": pose["yaw_deg"] + angle_deg}


def in_map(geometry, pose):
    return shapely.transform(geometry, lambda xy: world_to_map(xy, pose))


def a_map() -> MultiPolygon:
    """A map of TRUTH_WORLD in the map frame of POSE: the room 2 cm too wide to the east, the
    second room 1 cm off to the north, the pillar's shadow 3 cm too large."""
    room = Polygon([(0, 0), (5.12, 0), (5.12, 3.0), (2.0, 3.0), (2.0, 5.0), (0, 5.0)],
                   holes=[[(2.97, 0.97), (2.97, 1.43), (3.43, 1.43), (3.43, 0.97)]])
    second = shapely.affinity.translate(SECOND, 0.0, 0.01)
    return in_map(MultiPolygon([room, second]), POSE)


def score_of(mapped_map, truth_world, free_world, pose):
    """Scored as ``floorbench score`` does: the truth brought into the map's frame."""
    pieces = [(np.asarray(g.exterior.coords), [np.asarray(r.coords) for r in g.interiors])
              for g in mapped_map.geoms]
    return score_map(pieces[0][0], mapped_map, in_map(truth_world, pose),
                     in_map(free_world, pose), used_rotation_deg=[0.0], true_yaw_deg=[0.0],
                     timings_s={}, contour_pieces=pieces)


@settings(max_examples=4, deadline=None)
@given(angle=st.floats(0.0, 360.0), dx=st.floats(-50.0, 50.0), dy=st.floats(-50.0, 50.0))
def test_turning_and_moving_the_world_changes_no_score(angle, dx, dy):
    # the scene and the trajectory (its first pose) turned and moved together; the map, made
    # in the first sensor's frame, is the same map
    mapped = a_map()
    before = score_of(mapped, TRUTH_WORLD, FREE_WORLD, POSE).to_dict()
    after = score_of(mapped, rigid(TRUTH_WORLD, angle, (dx, dy)),
                     rigid(FREE_WORLD, angle, (dx, dy)),
                     rigid_pose(POSE, angle, (dx, dy))).to_dict()
    for key in SCALARS:
        assert after[key] == pytest.approx(before[key], rel=0.01, abs=0.02), key


def test_the_single_placement_in_the_world_frame_is_what_moved_with_the_world():
    # the measurement: a perfect 5.1 x 5.0 m map 1 cm off scores differently with the
    # room turned in the world; in the map's frame the expectation does not
    truth = box(0, 0, 5.1, 5.0)
    mapped = box(0.01, 0, 5.11, 5.0)
    world = [contour_error_cm(rigid(mapped, a, (0, 0)), rigid(truth, a, (0, 0)), phases=1)
             for a in (0.0, 10.0, 37.0, 45.0)]
    assert max(world) - min(world) > 0.1
    in_frame = contour_error_cm(mapped, truth)
    assert boundary_error_cm(mapped, truth) == pytest.approx(100 * 0.01 * 10.0 / 20.2,
                                                             abs=1e-3)
    assert 0.0 < in_frame < 1.5


@settings(max_examples=4, deadline=None)
@given(x=st.floats(-3.0, 3.0), y=st.floats(-3.0, 3.0), angle=st.floats(0.0, 90.0))
def test_a_tenth_of_a_millimetre_moves_the_boundary_scores_by_at_most_that(x, y, angle):
    truth = rigid(Polygon(ROOM.exterior, ROOM.interiors), angle, (x, y))
    mapped = shapely.affinity.translate(truth, 0.013, -0.007)
    moved = shapely.affinity.translate(mapped, 0.0001, 0.0)
    a, b = boundary_distances(mapped, truth), boundary_distances(moved, truth)
    for key in ("boundary_error_cm", "map_to_truth_cm", "truth_to_map_cm", "hausdorff95_cm"):
        assert abs(a[key] - b[key]) <= 0.02, key
    # the thesis's metric is not continuous: at one placement of its 3 cm grid a wall crossing
    # a grid line jumps by a pixel times the wall's share; the mean over 4 x 4 placements
    # jumps by a quarter of that per axis at most (a weaker bound than 0.02 cm)
    single = abs(contour_error_cm(moved, truth, phases=1) - contour_error_cm(mapped, truth,
                                                                              phases=1))
    mean = abs(contour_error_cm(moved, truth) - contour_error_cm(mapped, truth))
    assert mean <= 0.3 and single <= 3.0


@settings(max_examples=5, deadline=None)
@given(d=st.floats(0.001, 0.05))
def test_moving_one_wall_by_d_costs_d_times_its_share_of_the_boundary(d):
    truth = box(0, 0, 5.1, 5.0)
    mapped = box(0, 0, 5.1 + d, 5.0)      # the east wall d too far east
    # both east walls (5 m each) lie d from the other boundary; the two d-long stubs of the
    # map's north and south walls add d^2 / 2 each (their distance to the truth's corner grows
    # from 0 to d), and the truth's east wall's last d at each end is that much nearer the
    # map's walls than d: the integral is 10 d exactly, over both boundaries' lengths
    total = 2 * 2 * (5.1 + 5.0) + 2 * d
    assert boundary_error_cm(mapped, truth) == pytest.approx(100 * 10 * d / total, abs=1e-6)


@settings(max_examples=5, deadline=None)
@given(dx=st.floats(-0.05, 0.05), dy=st.floats(-0.05, 0.05))
def test_two_disjoint_pieces_score_as_each_piece_alone(dx, dy):
    a, b = box(0, 0, 3, 2), box(6, 1, 9, 3)       # two rooms of one shape, apart
    a_map, b_map = (shapely.affinity.translate(g, dx, dy) for g in (a, b))
    both = boundary_distances(MultiPolygon([a_map, b_map]), MultiPolygon([a, b]))
    alone = [boundary_distances(m, t) for m, t in ((a_map, a), (b_map, b))]
    # each piece has the same error along its length, so the whole has it too
    assert both["boundary_error_cm"] == pytest.approx(alone[0]["boundary_error_cm"], abs=1e-6)
    assert both["boundary_error_cm"] == pytest.approx(alone[1]["boundary_error_cm"], abs=1e-6)


def test_a_map_of_both_correct_pieces_scores_zero_and_the_largest_alone_does_not():
    truth = MultiPolygon([box(0, 0, 3, 2), box(6, 0, 8, 4)])
    pieces = [(np.asarray(g.exterior.coords), []) for g in truth.geoms]
    score = score_map(pieces[0][0], truth, truth, box(-1, -1, 9, 5), used_rotation_deg=[0],
                      true_yaw_deg=[0], timings_s={}, contour_pieces=pieces)
    assert score.n_pieces == 2
    assert score.boundary_error_cm == pytest.approx(0.0, abs=1e-9)
    assert score.hausdorff95_cm == pytest.approx(0.0, abs=1e-9)
    assert score.contour_error_cm == 0.0 and score.iou == pytest.approx(1.0)
    largest_only = boundary_distances(pieces[0][0], truth)
    # the unmapped second room (12 m of truth boundary) is 3 m or more from the first
    assert largest_only["truth_to_map_cm"] > 100.0


def test_a_truth_with_a_hole_and_a_map_with_the_same_hole_score_zero():
    truth = Polygon([(0, 0), (4, 0), (4, 3), (0, 3)], holes=[[(1, 1), (1, 2), (2, 2), (2, 1)]])
    assert boundary_error_cm(truth, truth) == pytest.approx(0.0, abs=1e-9)
    assert boundary_distances(truth, truth)["hausdorff95_cm"] == pytest.approx(0.0, abs=1e-9)
    assert contour_error_phases(truth, truth)["max_cm"] == 0.0
    # without the hole the map misses the hole's 4 m of true boundary: its left, bottom and
    # top sides lie 1 m from the outer walls, its right side (x = 2) min(y, 3 - y), whose
    # integral over y in [1, 2] is 1.25; over the truth's 14 + 4 m
    outer = Polygon(truth.exterior)
    assert boundary_distances(outer, truth)["truth_to_map_cm"] == pytest.approx(
        100 * (1 + 1 + 1 + 1.25) / (14 + 4), abs=1e-3)


# ----------------------------------------------------------------------------- the figures


@pytest.mark.slow
def test_the_thesis_rules_give_the_figures_measured_on_exp2_seed_0(tmp_path, monkeypatch):
    """Issue 16 measured on experiment 2, seed 0 (640x480, no depth noise), the 2.7 metric at
    the single placement of its grid in the world frame: 0.87 cm with floorbench's rules, 2.17
    with the thesis's back conversion, 2.82 with its points fill, 2.88 with both."""
    from eval.cli import main
    from eval.experiments import experiment_params, get_experiment, params_for_rules
    import mapping.pipeline as pipeline
    from eval.score import _read_truth
    from mapping.params import PipelineParams, merge_params_dicts

    # Decimation is deterministic and the slow stage: each frame is decimated once and the
    # four maps reuse it (the same arrays the pipeline would compute again).
    cache = {}
    decimate = pipeline.decimate

    def decimate_once(vertices, faces, target):
        key = (vertices.tobytes(), faces.tobytes(), target)
        if key not in cache:
            cache[key] = decimate(vertices, faces, target)
        return cache[key]

    monkeypatch.setattr(pipeline, "decimate", decimate_once)
    assert main(["capture", "classroom-v1", "--resolution", "640x480", "--out",
                 str(tmp_path / "cap")]) == 0
    manifest, truth = _read_truth(tmp_path / "cap")
    pose = manifest["frames"][0]["true_pose"]
    # The issue measured these before issue 19's wall test, trim, wall clip, raised-floor cut
    # and full-resolution refinement: with those off, the same map.
    before_walls = {"walls": {"min_extent_m": 0.0, "min_points": 0, "min_anchor_extent_m": 0.0,
                              "trim_depth_m": 0.0, "clip_floor": False},
                    "raised_floor": {"enabled": False},
                    "region_growing": {"refine_full_resolution": False}}
    exp2 = experiment_params(get_experiment("exp2"), seed=0)
    base = PipelineParams.from_dict(merge_params_dicts(exp2.to_dict(), before_walls))

    def with_rules(overrides):
        return PipelineParams.from_dict(merge_params_dicts(base.to_dict(), overrides))

    figures = {}
    for name, params in (("floorbench", base), ("thesis", params_for_rules(base, "thesis")),
                         ("back conversion only", with_rules({"contour": {
                             "pixel_to_world": "thesis"}})),
                         ("points only", with_rules({"raster": {"fill": "points"}}))):
        result = pipeline.map_capture(tmp_path / "cap", params)
        figures[name] = contour_error_cm(map_to_world(result.contour_m, pose),
                                         truth["observed_floor"], phases=1, which="outer")
    assert figures["floorbench"] == pytest.approx(0.87, abs=0.05)
    assert figures["back conversion only"] == pytest.approx(2.17, abs=0.05)
    assert figures["points only"] == pytest.approx(2.82, abs=0.05)
    assert figures["thesis"] == pytest.approx(2.88, abs=0.05)
