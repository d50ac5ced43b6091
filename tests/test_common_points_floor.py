"""Issue 19: the removal of common points by the floor kept before (``test = "floor"``).

A triangle is dropped only when the union of the floor triangles kept before covers it, so the
kept floor's union, and with it the map, equals the map with the removal off."""

import dataclasses
import json

import numpy as np
import pytest
import shapely

from kinect_model.ply import write_ply
from mapping.common_points import covered_by, kept_floor_cover, triangle_polygons
from mapping.params import CommonPointsParams, PipelineParams, RasterParams
from mapping.pipeline import map_capture, merged_floor_triangles, remove_common_points
from mapping.synthetic import camera_axes_in_levelled, grid_mesh, weld_meshes

HEIGHT = 0.64
WALL_X = -3.5
# (translation [tx, ty] in the map frame, tilt in degrees, nearest floor seen in metres)
FRAMES = [((0.0, 0.0), -10.0, 1.0), ((-0.5, 0.1), -5.0, 1.0), ((-0.9, -0.15), -8.0, 0.9)]


def _frame_mesh(translation, tilt_deg, near_m, rng, cell=0.05):
    """Floor strip and far wall in the sensor's levelled frame, then its Kinect camera frame."""
    wall_x = WALL_X - translation[0]
    y0 = -1.0                                   # map y from -1 + ty to 1 + ty
    depth = -near_m - wall_x
    floor = grid_mesh([wall_x, y0, -HEIGHT], [depth, 0, 0], [0, 2.0, 0],
                      round(depth / cell), round(2.0 / cell))
    wall = grid_mesh([wall_x, y0, -HEIGHT], [0, 2.0, 0], [0, 0, 1.2],
                     round(2.0 / cell), round(1.2 / cell))
    vertices, faces = weld_meshes(floor, wall)
    vertices = vertices + rng.normal(0.0, 0.002, size=vertices.shape)
    return vertices @ camera_axes_in_levelled(tilt_deg), faces


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    folder = tmp_path_factory.mktemp("common_floor")
    rng = np.random.default_rng(3)
    (folder / "frames").mkdir()
    entries = []
    for k, (translation, tilt, near) in enumerate(FRAMES):
        vertices, faces = _frame_mesh(translation, tilt, near, rng)
        name = f"frames/frame_{k:03d}.ply"
        write_ply(folder / name, vertices, faces)
        entries.append({"file": name, "odometry": {"translation_m": list(translation),
                                                   "rotation_deg": 0.0}})
    (folder / "capture.json").write_text(json.dumps(
        {"schema_version": 1, "kind": "synthetic", "frames": entries}))
    return folder


def _with(test=None, enabled=True, **raster):
    params = PipelineParams(raster=RasterParams(pixel_size_m=0.05, **raster))
    common = CommonPointsParams(enabled=enabled) if test is None else \
        CommonPointsParams(enabled=enabled, test=test)
    return dataclasses.replace(params, common_points=common)


def test_floor_test_is_floorbench_default_and_thesis_rules_keep_all_vertices():
    from eval.experiments import params_for_rules as with_rules

    assert PipelineParams().common_points.test == "floor"
    assert with_rules(PipelineParams(), "thesis").common_points.test == "all_vertices"
    assert with_rules(PipelineParams(), "floorbench").common_points.test == "floor"
    with pytest.raises(ValueError, match="test"):
        CommonPointsParams(test="union")


def test_map_with_the_floor_test_is_the_map_without_removal(capture):
    off = map_capture(capture, _with(enabled=False))
    floor = map_capture(capture, _with("floor"))
    thesis = map_capture(capture, _with("all_vertices"))
    # duplicate floor is still removed: frames 1 and 2 see mostly floor frame 0 saw
    for k in (1, 2):
        assert floor.frames[k].n_floor_faces_kept < 0.5 * floor.frames[k].n_floor_faces
    assert floor.frames[0].n_floor_faces_kept == floor.frames[0].n_floor_faces
    # ... and the map is the map without removal, raster, contour and polygon alike
    assert floor.raster.origin == off.raster.origin
    np.testing.assert_array_equal(floor.raster.mask, off.raster.mask)
    np.testing.assert_array_equal(floor.contour_m, off.contour_m)
    np.testing.assert_array_equal(floor.contour_subpixel_m, off.contour_subpixel_m)
    assert floor.floor_geometry.equals(off.floor_geometry)
    # the union of the kept triangles is the union of all of them
    kept_union = shapely.union_all(triangle_polygons(merged_floor_triangles(floor)))
    all_union = shapely.union_all(triangle_polygons(merged_floor_triangles(off)))
    assert kept_union.symmetric_difference(all_union).area < 1e-9
    # the floor seen: x from the wall (-3.5) to frame 0's nearest (-1.0), y from frame 2's
    # -1.15 to frame 1's 1.1
    assert all_union.bounds == pytest.approx((-3.5, -1.15, -1.0, 1.1), abs=0.02)
    # the thesis's test removes more than the floor test (it drops triangles over holes)
    assert sum(f.n_floor_faces_kept for f in thesis.frames) <= \
        sum(f.n_floor_faces_kept for f in floor.frames)


def test_with_a_points_raster_the_floor_test_removes_as_the_thesis_does(capture):
    # a points raster holds the triangles' vertices: dropping covered triangles would take
    # them out of it, so "floor" falls back to the thesis's all_vertices there
    floor = map_capture(capture, _with("floor", fill="points"))
    thesis = map_capture(capture, _with("all_vertices", fill="points"))
    assert [f.n_floor_faces_kept for f in floor.frames] == \
        [f.n_floor_faces_kept for f in thesis.frames]
    np.testing.assert_array_equal(floor.raster.mask, thesis.raster.mask)


def _cells(n=40, size=0.05, hole=range(18, 21)):
    cells = []
    for i in range(n):
        for j in range(n):
            if i in hole and j in hole:
                continue                                   # the hole, 0.90-1.05 m square
            # corners shared exactly, as in a mesh (x + size would leave 1e-17 m gaps)
            x, y, x1, y1 = size * i, size * j, size * (i + 1), size * (j + 1)
            a, b, c, d = (x, y, 0), (x1, y, 0), (x1, y1, 0), (x, y1, 0)
            cells += [(a, b, c), (a, c, d)]
    return np.asarray(cells, dtype=float)


def test_floor_test_keeps_triangles_over_a_hole_or_across_the_edge_and_drops_covered_ones():
    before = _cells()                                     # 2 m x 2 m without a 15 cm square
    new = np.asarray([[(0.80, 0.80, 0), (1.20, 0.80, 0), (1.00, 1.25, 0)],   # over the hole
                      [(0.20, 0.20, 0), (0.40, 0.20, 0), (0.30, 0.40, 0)],   # inside
                      [(1.90, 0.50, 0), (2.10, 0.50, 0), (2.00, 0.70, 0)],   # across the edge
                      [(0.0, 0.0, 0), (2.0, 0.0, 0), (2.0, 2.0, 0)],         # half the hole
                      [(0.0, 0.0, 0), (0.5, 0.0, 0), (0.0, 0.5, 0)],         # edges on edges
                      [(0.93, 0.93, 0), (1.02, 0.93, 0), (1.0, 1.02, 0)]],   # in the hole
                     dtype=float)
    params = _with()
    assert remove_common_points(new, before, _with("all_vertices")).tolist() == \
        [False, False, True, False, False, True]          # corners on floor before: dropped
    assert remove_common_points(new, before, _with("floor")).tolist() == \
        [True, False, True, True, False, True]
    assert params.common_points.test == "floor"
    # nothing before: everything kept
    assert remove_common_points(new, np.zeros((0, 3, 3)), params).all()


def test_kept_floor_cover_is_the_fold_whether_memoised_or_rebuilt():
    rng = np.random.default_rng(5)
    frames = []
    for k in range(4):
        shift = np.array([0.3 * k, 0.1 * k, 0.0]) + rng.normal(0, 0.01, 3)
        frames.append(_cells(n=12, hole=range(5, 7)) + shift)
    folded = kept_floor_cover(frames[:1])
    for n in range(2, 5):
        folded = kept_floor_cover(frames[:n])             # extends the memo's last fold
    rebuilt = kept_floor_cover([f.copy() for f in frames])  # other arrays: no memo hit
    assert shapely.to_wkb(folded) == shapely.to_wkb(rebuilt)
    # area: four 0.6 m squares shifted 0.3 m / 0.1 m each, less what their holes leave
    reference = shapely.union_all([shapely.union_all(triangle_polygons(f)) for f in frames])
    assert folded.symmetric_difference(reference).area < 1e-9
    assert covered_by(folded, frames[2][:5]).all()
    assert not covered_by(shapely.Polygon(), frames[2][:5]).any()
