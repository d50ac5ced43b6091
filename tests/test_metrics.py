"""Metrics against hand-computed answers."""

import math

import numpy as np
import pytest
from shapely.geometry import Polygon, box

from eval.metrics import (area_scores, contour_error_cm, contour_error_exact_cm, map_to_world,
                          rotation_errors_deg, score_map)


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
