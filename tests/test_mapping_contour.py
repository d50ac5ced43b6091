"""Rasterising the floor and tracing its contour (thesis 2.6)."""

import numpy as np
import pytest
from shapely.geometry import Polygon

from mapping.contour import floor_geometry, rasterise, signed_area, trace_outer_contour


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


def test_contour_of_the_rectangle_has_its_area_and_place():
    raster = rasterise(_rectangle_triangles(-3.0, -0.5, 2.0, 1.0), 0.05)
    contour = trace_outer_contour(raster)
    np.testing.assert_array_equal(contour[0], contour[-1])
    assert signed_area(contour) == pytest.approx(2.0, rel=0.03)
    assert signed_area(contour) > 0                        # counter-clockwise
    np.testing.assert_allclose(contour.min(axis=0), [-3.0, -0.5], atol=1e-9)
    np.testing.assert_allclose(contour.max(axis=0), [-1.0, 0.5], atol=1e-9)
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
    assert signed_area(trace_outer_contour(raster)) == pytest.approx(0.75, rel=0.03)


def test_hole_survives_in_the_floor_geometry():
    outer = _rectangle_triangles(0, 0, 2.0, 2.0)
    raster = rasterise(outer, 0.1)
    raster.mask[8:12, 8:12] = False                       # a 0.4 x 0.4 m obstacle
    geometry = floor_geometry(raster)
    assert len(geometry.interiors) == 1
    assert geometry.area == pytest.approx(4.0 - 0.16, abs=1e-9)
    assert signed_area(trace_outer_contour(raster)) == pytest.approx(4.0, rel=0.03)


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
