"""Metrics against hand-computed answers."""

import math

import numpy as np
import pytest
from shapely.geometry import Polygon, box

from eval.metrics import (
    area_scores,
    contour_error_cm,
    contour_error_exact_cm,
    map_to_world,
    rotation_errors_deg,
    score_map,
)


def square(half: float, cx: float = 0.0, cy: float = 0.0) -> np.ndarray:
    return np.array([[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half],
                     [cx - half, cy + half]])


# The exact mean distance from a 2.2 m square to a concentric 2 m square (offset a = 0.1 m):
# along each 2.2 m side, 2 m at distance a and two 0.1 m ends at sqrt(t^2 + a^2), whose integral
# is a^2/2 (sqrt 2 + ln(1 + sqrt 2)).
A = 0.1
END = A * A / 2 * (math.sqrt(2) + math.log(1 + math.sqrt(2)))
OFFSET_MEAN_CM = 100 * 4 * (2 * A + 2 * END) / 8.8


def test_contour_on_the_truth_has_no_error():
    truth = Polygon(square(1.0, 0.013, 0.027))
    assert contour_error_cm(square(1.0, 0.013, 0.027), truth) < 0.5
    exact = contour_error_exact_cm(square(1.0, 0.013, 0.027), truth)
    assert exact["map_to_gt_cm"] < 1e-6 and exact["gt_to_map_cm"] < 1e-6


def test_offset_contour_error_matches_the_hand_computed_mean():
    truth = Polygon(square(1.0))
    exact = contour_error_exact_cm(square(1.1), truth, spacing_m=0.001)
    assert exact["map_to_gt_cm"] == pytest.approx(OFFSET_MEAN_CM, abs=0.02)
    # truth to map: every point of the smaller square is 0.1 m from the larger one
    assert exact["gt_to_map_cm"] == pytest.approx(10.0, abs=0.02)
    assert exact["hausdorff95_cm"] == pytest.approx(10.0, abs=0.5)
    # the raster version is within about a pixel (3 cm) of the exact value
    assert contour_error_cm(square(1.1), truth) == pytest.approx(OFFSET_MEAN_CM, abs=1.5)


def test_contour_error_grows_with_pixel_size_as_a_raster_error():
    truth = Polygon(square(1.0))
    fine = contour_error_cm(square(1.1), truth, gt_pixel_size_m=0.01)
    assert fine == pytest.approx(OFFSET_MEAN_CM, abs=0.6)


def test_metrics_leave_their_inputs_unchanged():
    contour = square(1.1)
    before = contour.copy()
    contour_error_cm(contour, Polygon(square(1.0)))
    contour_error_exact_cm(contour, Polygon(square(1.0)))
    np.testing.assert_array_equal(contour, before)


def test_area_scores_of_two_offset_unit_squares():
    scores = area_scores(box(0.5, 0, 1.5, 1), box(0, 0, 1, 1), free_floor=box(0, 0, 1.25, 1))
    assert scores["iou"] == pytest.approx(1 / 3)
    assert scores["precision"] == pytest.approx(0.5)
    assert scores["recall"] == pytest.approx(0.5)
    assert scores["false_floor_m2"] == pytest.approx(0.25)


def test_rotation_errors_are_relative_and_wrapped():
    assert rotation_errors_deg([0, 12.5, 27.8], [0, 12, 28]) == pytest.approx([0.5, -0.7])
    assert rotation_errors_deg([0, 179], [0, -179]) == pytest.approx([-2.0])
    with pytest.raises(ValueError, match="differ in length"):
        rotation_errors_deg([0, 1], [0])


def test_map_to_world_follows_the_common_frame():
    pose = {"x": 1.0, "y": 2.0, "yaw_deg": 90.0}
    # 1 m forward is map -x; facing +y, forward is world +y
    np.testing.assert_allclose(map_to_world([[-1.0, 0.0]], pose), [[1.0, 3.0]], atol=1e-12)
    # 1 m to the right is map +y; facing +y, right is world +x
    np.testing.assert_allclose(map_to_world([[0.0, 1.0]], pose), [[2.0, 2.0]], atol=1e-12)


def test_bad_contour_is_refused_naming_the_parameter():
    with pytest.raises(ValueError, match="contour_xy"):
        contour_error_cm(np.zeros((2, 2)), box(0, 0, 1, 1))
    with pytest.raises(ValueError, match="non-finite"):
        contour_error_cm(np.array([[0, 0], [1, 0], [np.nan, 1]]), box(0, 0, 1, 1))


def test_score_map_of_a_perfect_map():
    truth = box(0, 0, 2, 1)
    score = score_map(np.asarray(truth.exterior.coords)[:-1], truth, truth, box(0, 0, 4, 1),
                      used_rotation_deg=[0, 28], true_yaw_deg=[90, 118], timings_s={"read": 1.0})
    assert score.iou == pytest.approx(1.0)
    assert score.coverage == pytest.approx(0.5)
    assert score.rotation_error_deg == pytest.approx([0.0])
    assert score.to_dict()["schema_version"] == 1


# ----------------------------------------------------------------------------- thesis 2.7


def test_thesis_error_is_pixel_distance_times_pixel_size():
    # True contour: the line y = 0 (the bottom of a wide box); output: the segment y = 0.09 m,
    # 3 pixels away at 3 cm pixels. Every output pixel sits 3 pixels from the true contour, so
    # the mean is 3 px x 3 cm = 9 cm however densely the output contour is sampled.
    truth = box(-1.0, 0.0, 1.0, 2.0)
    output = np.array([[-0.5, 0.0901], [0.5, 0.0901], [0.0, 0.0902]])
    # the third point closes the thin triangle along the same pixel row
    assert contour_error_cm(output, truth) == pytest.approx(9.0, abs=1e-9)


def test_thesis_error_ignores_holes_of_the_truth():
    # the output contour is an outer contour: a hole in the true floor (an obstacle) is not
    # part of the contour it is compared with
    outer = square(1.0)
    truth = Polygon(outer, holes=[square(0.2)[::-1]])
    assert contour_error_cm(outer, truth) < 0.5
    exact = contour_error_exact_cm(outer, truth)
    assert exact["gt_to_map_cm"] < 1e-6


def test_thesis_error_refuses_bad_pixel_and_empty_truth():
    with pytest.raises(ValueError, match="gt_pixel_size_m"):
        contour_error_cm(square(1.0), Polygon(square(1.0)), gt_pixel_size_m=0)
    with pytest.raises(ValueError, match="empty"):
        contour_error_cm(square(1.0), Polygon())
    with pytest.raises(ValueError, match="spacing_m"):
        contour_error_exact_cm(square(1.0), Polygon(square(1.0)), spacing_m=-1.0)


def test_exact_errors_of_a_contour_inside_a_rectangle():
    # map: the 2 x 1 rectangle's left half; truth: the whole rectangle.
    # map -> truth: 3 sides (2 m) on the truth, the 1 m cut at x = 1 has mean distance to the
    # truth's boundary of (integral over y of min(y, 1 - y, 1)) / 1 = 0.25 m; over 4 m of
    # contour: 0.25 / 4 = 6.25 cm. truth -> map: the truth's 6 m boundary; its left half (3 m)
    # lies on the map, the right half's top and bottom (1 m each, x from 1 to 2) are x - 1 from
    # the cut (integral 0.5 each), its right side (1 m) is 1 m away (integral 1):
    # (0.5 + 0.5 + 1) / 6 = 33.33 cm.
    truth = box(0, 0, 2, 1)
    ours = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    exact = contour_error_exact_cm(ours, truth, spacing_m=0.001)
    assert exact["map_to_gt_cm"] == pytest.approx(6.25, abs=0.01)
    assert exact["gt_to_map_cm"] == pytest.approx(100 * 2 / 6, abs=0.02)


# ----------------------------------------------------------------------------- areas, frames


def test_coverage_and_false_floor_against_the_free_floor():
    from eval.metrics import coverage

    mapped = box(0, 0, 2, 1)                      # 2 m2
    free = box(0, 0, 4, 1).difference(box(1.5, 0, 2, 1))  # 3.5 m2, an obstacle at x 1.5-2
    assert coverage(mapped, free) == pytest.approx(1.5 / 3.5)
    scores = area_scores(mapped, box(0, 0, 1, 1), free_floor=free)
    assert scores["false_floor_m2"] == pytest.approx(0.5)   # mapped onto the obstacle
    assert scores["precision"] == pytest.approx(0.5)
    with pytest.raises(TypeError, match="mapped must be a shapely geometry"):
        area_scores(np.zeros((3, 2)), box(0, 0, 1, 1))
    with pytest.raises(ValueError, match="free_floor has no area"):
        coverage(mapped, Polygon())


def test_world_to_map_inverts_map_to_world():
    from eval.metrics import world_to_map

    pose = {"x": 1.2, "y": 0.88, "yaw_deg": 28.0}
    xy = np.array([[-2.1, -0.7], [0.0, 0.0], [0.3, 1.1]])
    np.testing.assert_allclose(world_to_map(map_to_world(xy, pose), pose), xy, atol=1e-12)
    # facing +x from (1, 2): 1 m forward in the world is map (-1, 0)
    np.testing.assert_allclose(world_to_map([[2.0, 2.0]], {"x": 1, "y": 2, "yaw_deg": 0}),
                               [[-1.0, 0.0]], atol=1e-12)


# ----------------------------------------------------------------------------- MapScore


def test_score_map_scores_the_subpixel_contour_in_its_own_fields():
    truth = box(0, 0, 2, 1)
    pixel_contour = np.array([[0, 0], [2, 0], [2, 1.05], [0, 1.05]], dtype=float)  # 5 cm off
    subpixel = np.asarray(truth.exterior.coords)[:-1]
    score = score_map(pixel_contour, truth, truth, truth, used_rotation_deg=[0, 12.5, 24.0],
                      true_yaw_deg=[0, 12, 24], timings_s={}, contour_subpixel_world=subpixel)
    assert score.contour_error_exact_subpixel_cm == pytest.approx(0.0, abs=1e-6)
    assert score.contour_error_subpixel_cm < score.contour_error_cm
    # 2 m of the pixel contour's 6.1 m sit 5 cm off, the two 5 cm ends at 2.5 cm on average
    assert score.contour_error_exact_cm == pytest.approx(100 * (2 * 0.05 + 2 * 0.05 * 0.025)
                                                         / 6.1, abs=0.01)
    assert score.rotation_error_deg == pytest.approx([0.5, -0.5])
    assert score.rotation_error_max_deg == pytest.approx(0.5)
    d = score.to_dict()
    assert d["hausdorff95_subpixel_cm"] == pytest.approx(0.0, abs=1e-6)
    # without a sub-pixel contour the fields are None (and JSON null)
    plain = score_map(pixel_contour, truth, truth, truth, used_rotation_deg=[0],
                      true_yaw_deg=[0], timings_s={})
    assert plain.contour_error_subpixel_cm is None and plain.rotation_error_max_deg == 0.0


def test_summarise_scores_gives_mean_and_sample_spread():
    from eval.metrics import summarise_scores

    scores = [{"schema_version": 1, "a": 1.0, "r": [0.0, 2.0], "s": None, "t": {"x": 1}},
              {"schema_version": 1, "a": 3.0, "r": [2.0, 4.0], "s": None, "t": {"x": 2}}]
    summary = summarise_scores(scores)
    assert summary["a"] == {"mean": 2.0, "std": pytest.approx(math.sqrt(2)), "min": 1.0,
                            "max": 3.0, "n": 2}
    assert summary["r"]["mean"] == [1.0, 3.0]
    assert "s" not in summary and "t" not in summary and "schema_version" not in summary
    assert summarise_scores(scores[:1])["a"]["std"] == 0.0
    with pytest.raises(ValueError, match="at least one"):
        summarise_scores([])


# ----------------------------------------------------------------------------- issue 16


def test_exact_error_is_a_mean_over_length_whatever_the_vertices():
    # the 2.2 m square of OFFSET_MEAN_CM with its bottom side cut into 1000 segments: a mean
    # over samples at the vertices would weigh that side more; the mean over length does not
    truth = Polygon(square(1.0))
    bottom = np.column_stack([np.linspace(-1.1, 1.1, 1001)[:-1], np.full(1000, -1.1)])
    ring = np.vstack([bottom, [[1.1, -1.1], [1.1, 1.1], [-1.1, 1.1]]])
    for contour in (square(1.1), ring):
        exact = contour_error_exact_cm(contour, truth)
        assert exact["map_to_gt_cm"] == pytest.approx(OFFSET_MEAN_CM, abs=1e-4)


def test_boundary_error_is_the_mean_over_both_boundaries_and_every_ring():
    from eval.metrics import boundary_distances, boundary_error_cm

    # the 2.2 m and 2 m squares: 8.8 m at OFFSET_MEAN_CM, 8 m at 10 cm
    d = boundary_distances(Polygon(square(1.1)), Polygon(square(1.0)))
    assert d["boundary_error_cm"] == pytest.approx((8.8 * OFFSET_MEAN_CM + 8 * 10.0) / 16.8,
                                                   abs=1e-4)
    assert d["map_length_m"] == pytest.approx(8.8) and d["truth_length_m"] == pytest.approx(8)
    # the 2.2 m square's corners are the farthest points, sqrt(2) x 0.1 m off; the nearest
    # sample of the midpoint rule lies 0.5 mm from a corner
    assert d["hausdorff_cm"] == pytest.approx(100 * math.sqrt(2) * 0.1, abs=0.05)
    assert d["hausdorff_cm"] <= 100 * math.sqrt(2) * 0.1
    # a pillar in the truth that the map has too costs nothing; one it misses costs its ring
    pillar = square(0.2)[::-1]
    with_hole = Polygon(square(1.0), holes=[pillar])
    assert boundary_error_cm(with_hole, with_hole) == pytest.approx(0.0, abs=1e-12)
    assert boundary_error_cm(Polygon(square(1.0)), with_hole) > 5.0
    with pytest.raises(ValueError, match="spacing_m"):
        boundary_error_cm(square(1.0), with_hole, spacing_m=0.0)
    with pytest.raises(ValueError, match="truth is an empty geometry"):
        boundary_error_cm(square(1.0), Polygon())


def test_the_single_placement_is_quantised_and_the_mean_over_placements_is_not():
    # issue 16's measurement: a perfect 5.1 x 5.0 m map scores 0 aligned with the grid and
    # 0.748 cm at every shift from 0.1 to 15 mm at the single placement
    truth = box(0, 0, 5.1, 5.0)
    assert contour_error_cm(truth, truth, phases=1) == 0.0
    for shift in (0.0001, 0.005, 0.015):
        moved = box(shift, 0, 5.1 + shift, 5.0)
        assert contour_error_cm(moved, truth, phases=1) == pytest.approx(0.748, abs=0.001)
    # over 4 x 4 placements: the shift of one 5 m wall pair (10 of 20.2 m) crosses a grid line
    # in as many placements as it is quarters of a pixel long
    from eval.metrics import contour_error_phases

    tiny = contour_error_phases(box(0.0001, 0, 5.1001, 5.0), truth)
    assert tiny["mean_cm"] == 0.0 and tiny["phases"] == 4
    half = contour_error_phases(box(0.015, 0, 5.115, 5.0), truth)
    assert half["mean_cm"] == pytest.approx(0.743, abs=0.001) and half["std_cm"] > 0


def test_the_literal_imresize_metric_compares_images_of_one_size():
    from eval.metrics import contour_error_imresize_cm

    # a 0.3 m square is a 10 x 10 true image at 3 cm; a 10 x 10 output image whose contour is
    # its outer ring matches it pixel for pixel, one whose contour is a ring one pixel inside
    # lies 1 pixel (3 cm) from it everywhere
    truth = box(0, 0, 0.3, 0.3)
    ring = np.zeros((10, 10), dtype=bool)
    ring[[0, -1], :] = ring[:, [0, -1]] = True
    assert contour_error_imresize_cm(ring, truth) == pytest.approx(0.0)
    inner = np.zeros((10, 10), dtype=bool)
    inner[[1, -2], 1:-1] = inner[1:-1, [1, -2]] = True
    assert contour_error_imresize_cm(inner, truth) == pytest.approx(3.0)
    # a 5 x 5 output image is stretched onto the true image (nearest neighbour): its ring
    # becomes two pixels thick, the true ring (36 pixels) and the one inside it (28 pixels,
    # 1 pixel off): 28 / 64 pixel
    small = np.zeros((5, 5), dtype=bool)
    small[[0, -1], :] = small[:, [0, -1]] = True
    assert contour_error_imresize_cm(small, truth) == pytest.approx(3.0 * 28 / 64)
    with pytest.raises(ValueError, match="contour_mask"):
        contour_error_imresize_cm(np.zeros((3, 3), dtype=bool), truth)


def test_score_map_puts_the_primary_score_first_and_counts_every_piece():
    truth = box(0, 0, 2, 1).union(box(3, 0, 4, 1))
    pieces = [(np.asarray(g.exterior.coords), []) for g in truth.geoms]
    score = score_map(pieces[0][0], truth, truth, truth, used_rotation_deg=[0],
                      true_yaw_deg=[0], timings_s={}, contour_pieces=pieces)
    d = score.to_dict()
    assert list(d)[:3] == ["schema_version", "boundary_error_cm", "hausdorff95_cm"]
    assert d["n_pieces"] == 2 and d["boundary_error_cm"] == pytest.approx(0.0, abs=1e-12)
    assert d["contour_error_phases"] == 4 and d["contour_error_single_cm"] == 0.0
    # the largest piece alone leaves the 1 m room unscored on the map's side only
    alone = score_map(pieces[0][0], truth, truth, truth, used_rotation_deg=[0],
                      true_yaw_deg=[0], timings_s={})
    assert alone.n_pieces == 1 and alone.gt_to_map_error_cm > 30.0
