"""Rasterising the floor and tracing its contour (thesis 2.6)."""

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from mapping.contour import (
    contour_polygon,
    floor_geometry,
    rasterise,
    signed_area,
    subpixel_contour,
    trace_boundary,
    trace_contours,
)


def _rectangle_triangles(x0, y0, width, height):
    a, b, c, d = [x0, y0], [x0 + width, y0], [x0 + width, y0 + height], [x0, y0 + height]
    return np.array([[a, b, c], [a, c, d]], dtype=float)


def test_a_1_by_2_m_rectangle_at_5_cm_is_20_by_40_pixels():
    raster = rasterise(_rectangle_triangles(-3.0, -0.5, 2.0, 1.0), 0.05)
    # Convention: rows = ceil(|y extent| / pixel), cols = ceil(|x extent| / pixel);
    # row 0 at y_max, column 0 at x_min.
    assert raster.shape == (20, 40)
    assert raster.origin == (-3.0, 0.5)
    assert raster.mask.all()
    np.testing.assert_allclose(raster.extent, (-3.0, -1.0, -0.5, 0.5))


def test_a_grid_phase_shifts_the_pixels_and_keeps_the_floor():
    # 10 cm pixels shifted by 0.4 of a pixel: the grid starts 4 cm left of and above the floor,
    # so the centres fall at x = -2.99, -2.89, ... and y = 0.49, 0.39, ...: still 20 x 10 floor
    # pixels, in a raster one pixel larger each way.
    raster = rasterise(_rectangle_triangles(-3.0, -0.5, 2.0, 1.0), 0.1, phase=(0.4, 0.4))
    assert raster.shape == (11, 21)
    np.testing.assert_allclose(raster.origin, (-3.04, 0.54))
    assert raster.mask[:10, :20].all() and raster.mask.sum() == 200
    # a shift past the floor's far edge by more than half a pixel drops that column of centres
    shifted = rasterise(_rectangle_triangles(-3.0, -0.5, 2.05, 1.0), 0.1, phase=(0.6, 0.0))
    assert shifted.mask.sum(axis=1).max() == 20  # centres at -3.01 (out) ... -0.91 (out)
    with pytest.raises(ValueError, match="phase must be two numbers in"):
        rasterise(_rectangle_triangles(0, 0, 1, 1), 0.1, phase=(1.0, 0.0))


def test_contour_of_the_rectangle_has_its_area_and_place():
    raster = rasterise(_rectangle_triangles(-3.0, -0.5, 2.0, 1.0), 0.05)
    contour = trace_contours(raster).outer_m
    np.testing.assert_array_equal(contour[0], contour[-1])
    # The ring joins the centres of the boundary pixels: half a pixel inside the edges.
    assert signed_area(contour) == pytest.approx(1.95 * 0.95, abs=1e-9)
    assert signed_area(contour) > 0                        # counter-clockwise
    np.testing.assert_allclose(contour.min(axis=0), [-2.975, -0.475], atol=1e-9)
    np.testing.assert_allclose(contour.max(axis=0), [-1.025, 0.475], atol=1e-9)
    assert len(contour) == 2 * (40 + 20) - 4 + 1           # every boundary pixel, closed
    # The thesis's back conversion x = min(x) + p j, y = max(y) - p i (1-based): the corner.
    thesis = trace_contours(raster, pixel_to_world="thesis").outer_m
    np.testing.assert_allclose(thesis.min(axis=0), [-2.95, -0.5], atol=1e-9)
    np.testing.assert_allclose(thesis.max(axis=0), [-1.0, 0.45], atol=1e-9)
    subpixel = subpixel_contour(_rectangle_triangles(-3.0, -0.5, 2.0, 1.0), raster)
    assert signed_area(subpixel) == pytest.approx(2.0, rel=0.01)
    geometry = floor_geometry(raster)
    assert geometry.area == pytest.approx(2.0, abs=1e-9)
    assert geometry.equals(Polygon([(-3, -0.5), (-1, -0.5), (-1, 0.5), (-3, 0.5)]))


def test_row_zero_is_at_max_y():
    # An L: full bottom row band, and a block only on the left at the top.
    triangles = np.concatenate([_rectangle_triangles(0, 0, 1.0, 0.5),
                                _rectangle_triangles(0, 0.5, 0.5, 0.5)])
    raster = rasterise(triangles, 0.1)
    assert raster.shape == (10, 10)
    assert raster.mask[0, :5].all() and not raster.mask[0, 5:].any()
    assert raster.mask[-1].all()
    assert floor_geometry(raster).area == pytest.approx(0.75, abs=1e-9)
    # Centres of the boundary pixels: a 0.9 x 0.4 band and a 0.4 x 0.5 block, plus the half
    # pixel the 8-connected step from (0.55, 0.45) to (0.45, 0.55) cuts across the inner corner.
    assert signed_area(trace_contours(raster).outer_m) == pytest.approx(
        0.9 * 0.4 + 0.4 * 0.5 + 0.1 * 0.1 / 2, abs=1e-9)


def test_hole_survives_in_the_floor_geometry():
    outer = _rectangle_triangles(0, 0, 2.0, 2.0)
    raster = rasterise(outer, 0.1)
    raster.mask[8:12, 8:12] = False                       # a 0.4 x 0.4 m obstacle
    geometry = floor_geometry(raster)
    assert len(geometry.interiors) == 1
    assert geometry.area == pytest.approx(4.0 - 0.16, abs=1e-9)
    contours = trace_contours(raster)
    assert signed_area(contours.outer_m) == pytest.approx(1.9 ** 2, abs=1e-9)
    assert len(contours.holes_m) == 1
    hole = contours.holes_m[0]
    assert signed_area(hole) == pytest.approx(-0.3 ** 2, abs=1e-9)        # clockwise
    np.testing.assert_allclose(hole.min(axis=0), [0.85, 0.85], atol=1e-9)
    np.testing.assert_allclose(hole.max(axis=0), [1.15, 1.15], atol=1e-9)
    polygon = contour_polygon(contours.outer_m, contours.holes_m)
    assert polygon.area == pytest.approx(1.9 ** 2 - 0.3 ** 2, abs=1e-9)
    assert not polygon.contains(shapely.Point(1.0, 1.0))
    assert len(trace_contours(raster, min_hole_pixels=17).holes_m) == 0


def test_points_are_binned_into_their_pixels():
    points = np.array([[0.0, 0.0], [1.0, 1.0], [0.52, 0.47]])
    raster = rasterise(points, 0.1)
    assert raster.shape == (10, 10)
    assert raster.mask.sum() == 3
    assert raster.mask[0, 9] and raster.mask[9, 0] and raster.mask[5, 5]


def test_rasterise_rejects_bad_input():
    with pytest.raises(ValueError, match="geometry_xy must have shape"):
        rasterise(np.zeros((3, 3)), 0.05)
    with pytest.raises(ValueError, match="pixel_size_m"):
        rasterise(np.zeros((3, 2)), 0.0)


# ------------------------------------------------------------- bwtraceboundary, by hand

def _image(rows):
    return np.array([[c == "1" for c in row] for row in rows], dtype=bool)


SQUARE = _image(["00000", "01110", "01110", "01110", "00000"])
SPUR = _image(["0000000",
               "0110000",
               "0111110",          # (2, 3)..(2, 5): a one-pixel-wide spur
               "0110000",
               "0000000"])
STAIRS = _image(["00000", "01000", "01100", "00110", "00000"])


def test_square_counterclockwise_and_clockwise():
    ccw = trace_boundary(SQUARE, (1, 1), "W", 8, direction="counterclockwise")
    assert ccw.tolist() == [[1, 1], [2, 1], [3, 1], [3, 2], [3, 3], [2, 3], [1, 3], [1, 2],
                            [1, 1]]
    cw = trace_boundary(SQUARE, (1, 1), "W", 8, direction="clockwise")
    assert cw.tolist() == [[1, 1], [1, 2], [1, 3], [2, 3], [3, 3], [3, 2], [3, 1], [2, 1],
                           [1, 1]]
    assert trace_boundary(SQUARE, (1, 1), "W", 8, 4).tolist() == cw[:4].tolist()   # N


def test_one_pixel_spur_is_walked_out_and_back():
    trace = trace_boundary(SPUR, (1, 1), "W", 8, direction="counterclockwise")
    assert trace.tolist() == [[1, 1], [2, 1], [3, 1], [3, 2], [2, 3], [2, 4], [2, 5], [2, 4],
                              [2, 3], [1, 2], [1, 1]]


def test_a_start_on_the_spur_is_passed_through_until_the_first_move_repeats():
    trace = trace_boundary(SPUR, (2, 4), "N", 8, direction="counterclockwise")
    assert trace.tolist() == [[2, 4], [2, 3], [1, 2], [1, 1], [2, 1], [3, 1], [3, 2], [2, 3],
                              [2, 4], [2, 5], [2, 4]]


def test_diagonal_step_with_8_and_4_connectivity():
    diagonal = _image(["0000", "0100", "0010", "0000"])
    assert trace_boundary(diagonal, (1, 1), "W", 8, direction="counterclockwise").tolist() == \
        [[1, 1], [2, 2], [1, 1]]
    assert trace_boundary(STAIRS, (1, 1), "W", 8, direction="counterclockwise").tolist() == \
        [[1, 1], [2, 1], [3, 2], [3, 3], [2, 2], [1, 1]]
    assert trace_boundary(STAIRS, (1, 1), "W", 4, direction="counterclockwise").tolist() == \
        [[1, 1], [2, 1], [2, 2], [3, 2], [3, 3], [3, 2], [2, 2], [2, 1], [1, 1]]


def test_isolated_pixel_and_bad_starts():
    single = _image(["000", "010", "000"])
    assert trace_boundary(single, (1, 1)).tolist() == [[1, 1]]
    with pytest.raises(ValueError, match="start must be a region pixel"):
        trace_boundary(SQUARE, (0, 0))
    with pytest.raises(ValueError, match="not on the boundary"):
        trace_boundary(SQUARE, (2, 2))
    with pytest.raises(ValueError, match="first_step must be one of"):
        trace_boundary(SQUARE, (1, 1), "NE", 4)
    with pytest.raises(ValueError, match="connectivity must be 4 or 8"):
        trace_boundary(SQUARE, (1, 1), "W", 6)


def test_trace_contours_starts_where_matlab_find_does_and_keeps_the_largest_region():
    mask = np.zeros((6, 8), dtype=bool)
    mask[0, 0] = True                                   # a lone pixel, smaller region
    mask[2:5, 3:7] = True
    raster = rasterise(np.zeros((1, 2)), 1.0)
    raster = type(raster)(mask=mask, origin=(0.0, 6.0), pixel_size_m=1.0)
    contours = trace_contours(raster)
    assert contours.outer_px[0].tolist() == [2, 3]      # column-major first pixel of it
    assert contours.outer_px[1].tolist() == [3, 3]      # counterclockwise: down first
    np.testing.assert_allclose(contours.outer_m[0], [3.5, 3.5])


def test_edges_contour_is_the_outline_of_the_floor_pixels():
    from mapping.contour import Raster, signed_area, trace_contours

    mask = np.zeros((6, 8), dtype=bool)
    mask[1:5, 1:7] = True          # 4 x 6 pixels
    mask[2, 3] = False             # a one-pixel hole
    raster = Raster(mask, (10.0, 20.0), 0.5)
    contours = trace_contours(raster, pixel_to_world="edges")
    outer = contours.outer_m
    assert signed_area(outer[:-1]) == pytest.approx(4 * 6 * 0.25)      # counter-clockwise
    assert outer[:, 0].min() == pytest.approx(10.5) and outer[:, 0].max() == pytest.approx(13.5)
    assert outer[:, 1].max() == pytest.approx(19.5) and outer[:, 1].min() == pytest.approx(17.5)
    assert len(contours.holes_m) == 1
    assert signed_area(contours.holes_m[0][:-1]) == pytest.approx(-0.25)   # clockwise
    # the centre conversion of the same region lies half a pixel inside
    centre = trace_contours(raster, pixel_to_world="centre").outer_m
    assert centre[:, 0].min() == pytest.approx(10.75)


def test_every_region_above_the_minimum_area_is_a_piece_with_its_holes():
    from mapping.contour import Raster

    mask = np.zeros((8, 12), dtype=bool)
    mask[1:6, 1:6] = True          # 25 pixels with a one-pixel hole (24 floor pixels)
    mask[3, 3] = False
    mask[1:4, 8:11] = True         # 9 pixels
    mask[7, 11] = True             # a lone pixel
    raster = Raster(mask, (0.0, 8.0), 1.0)
    for pixel_to_world in ("edges", "centre", "thesis"):
        contours = trace_contours(raster, pixel_to_world=pixel_to_world, min_piece_area_m2=2.0)
        assert len(contours.pieces_m) == 2, pixel_to_world
        first, second = contours.pieces_m
        np.testing.assert_array_equal(first[0], contours.outer_m)   # the largest first
        assert len(first[1]) == 1 and second[1] == []
    edges = trace_contours(raster, pixel_to_world="edges", min_piece_area_m2=2.0).pieces_m
    assert [signed_area(outer[:-1]) for outer, _ in edges] == pytest.approx([25.0, 9.0])
    assert signed_area(edges[0][1][0][:-1]) == pytest.approx(-1.0)
    # the lone pixel is a piece too when the minimum allows it
    assert len(trace_contours(raster, pixel_to_world="edges").pieces_m) == 3
    with pytest.raises(ValueError, match="min_piece_area_m2"):
        trace_contours(raster, min_piece_area_m2=-1.0)


def test_parts_joined_at_a_corner_are_two_pieces_of_their_pixel_squares():
    from mapping.contour import Raster

    # one 8-connected region, two 2 x 2 blocks touching at a corner: their squares' union is
    # two polygons, and both are kept
    mask = np.zeros((4, 4), dtype=bool)
    mask[0:2, 0:2] = mask[2:4, 2:4] = True
    contours = trace_contours(Raster(mask, (0.0, 4.0), 1.0), pixel_to_world="edges")
    assert sorted(signed_area(outer[:-1]) for outer, _ in contours.pieces_m) == [4.0, 4.0]


def test_the_subpixel_contour_of_floor_points_is_the_binary_image_outline():
    # points cover no area: the binary image is the coverage, and marching squares at 0.5
    # between the floor pixels' centres and the empty border's is the pixels' outer edge
    points = np.random.default_rng(0).uniform([-3.0, -0.5], [-1.0, 0.5], size=(20000, 2))
    raster = rasterise(points, 0.05)
    assert raster.mask.all() and raster.shape == (20, 40)
    ring = subpixel_contour(points, raster)
    # the 2 x 1 m outline less the four corners marching squares cuts (1/8 pixel each)
    assert signed_area(ring) == pytest.approx(800 * 0.05 ** 2 - 4 * 0.05 ** 2 / 8, abs=1e-9)


def test_coverage_rule_keeps_a_pixel_the_floor_covers_by_less_than_the_minimum_out():
    # Floor x in [0, 1.064], y in [0, 0.5], 0.1 m pixels: the last column is covered 64 % and
    # its centre (1.05) is on the floor, so the centre rule keeps it; at 5 x 5 sub-pixels the
    # floor covers 3 of 5 sub-columns (1.01, 1.03, 1.05): 60 %.
    triangles = _rectangle_triangles(0.0, 0.0, 1.064, 0.5)
    assert rasterise(triangles, 0.1).mask.sum() == 11 * 5
    assert rasterise(triangles, 0.1, min_coverage=0.75).mask.sum() == 10 * 5
    assert rasterise(triangles, 0.1, min_coverage=0.6).mask.sum() == 11 * 5
    assert rasterise(triangles, 0.1, min_coverage=0.61).mask.sum() == 10 * 5
    with pytest.raises(ValueError, match="min_coverage must be a number in"):
        rasterise(triangles, 0.1, min_coverage=1.5)
