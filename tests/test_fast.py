"""The fast mode of the pipeline (mapping.fast) against known answers."""

import math

import numpy as np
import pytest

from kinect_model.errors import NoFloorFound
from mapping.fast import (
    FastParams,
    IncrementalFloorMap,
    _cells_with_centre_inside,
    _floor_faces_over_centres,
    fit_floor_fast,
    map_frame_fast,
)
from mapping.synthetic import grid_mesh, weld_meshes

H = 0.62  # sensor height, metres


def tilt_about_x(points: np.ndarray, tilt_deg: float) -> np.ndarray:
    """Camera-frame coordinates of level-camera points when the camera pitches by tilt_deg."""
    t = math.radians(tilt_deg)
    # a camera pitched up by t sees a level point p at R_x(-t) p
    rot = np.array([[1, 0, 0], [0, math.cos(t), math.sin(t)], [0, -math.sin(t), math.cos(t)]])
    return points @ rot.T


def floor_and_wall(tilt_deg: float = 0.0, *, gap: bool = False):
    """Camera-frame mesh: floor at y = -H for x in [-0.98, 1.01], z in [-3.02, -1.03], a wall
    at z = -3.02; optionally a separate floor patch 1 m to the side of the main one."""
    floor = grid_mesh(np.array([-0.98, -H, -1.03]), np.array([1.99, 0, 0]),
                      np.array([0, 0, -1.99]), 80, 80)
    wall = grid_mesh(np.array([-0.98, -H, -3.02]), np.array([1.99, 0, 0]),
                     np.array([0, 1.6, 0]), 80, 60)
    parts = [floor, wall]
    if gap:
        parts.append(grid_mesh(np.array([2.0, -H, -1.5]), np.array([0.5, 0, 0]),
                               np.array([0, 0, -0.5]), 10, 10))
    vertices, faces = weld_meshes(*parts)
    return tilt_about_x(vertices, tilt_deg), faces


@pytest.mark.parametrize("tilt_deg", [0.0, -15.0, -27.0])
def test_floor_plane_recovered_with_clutter(tilt_deg):
    vertices, _ = floor_and_wall(tilt_deg)
    rng = np.random.default_rng(1)
    clutter = rng.uniform([-2, -1, -4], [2, 1, -0.5], size=(len(vertices) * 3 // 7, 3))
    noisy = vertices + rng.normal(0, 0.002, vertices.shape)
    plane, inliers = fit_floor_fast(np.vstack([noisy, clutter]), FastParams(), rng=0)
    true_normal = tilt_about_x(np.array([[0.0, 1.0, 0.0]]), tilt_deg)[0]
    angle = math.degrees(math.acos(min(1.0, float(plane[:3] @ true_normal))))
    assert angle < 0.5
    assert plane[3] == pytest.approx(H, abs=0.005)
    assert inliers[: len(vertices)].sum() > 0.4 * len(vertices)


def test_walls_only_has_no_floor():
    wall = grid_mesh(np.array([-1.0, -0.5, -2.0]), np.array([2.0, 0, 0]), np.array([0, 1.5, 0]),
                     40, 30)
    with pytest.raises(NoFloorFound, match="floor-like"):
        fit_floor_fast(wall[0], FastParams(), rng=0)


@pytest.mark.parametrize("tilt_deg", [0.0, -20.0])
@pytest.mark.parametrize("rule, cells", [
    # centres (i + 1/2) 0.05 inside x (back) in [-3.02, -1.03]: i = -60..-22 (39 cells);
    # inside y (right) in [-0.98, 1.01]: i = -20..19 (40)
    ("face_centres", 39 * 40),
    # the floor's points fall in cells -61..-21 along x and -20..20 along y
    ("points", 41 * 41),
])
def test_frame_floor_area_and_place_in_the_map(tilt_deg, rule, cells):
    vertices, faces = floor_and_wall(tilt_deg)
    result = map_frame_fast(vertices, faces, [0.0, 0.0], 0.0, FastParams(raster_rule=rule),
                            rng=0, keep_points=True)
    floor_map = IncrementalFloorMap(0.05)
    floor_map.add(result.cells)
    assert floor_map.area_m2 == pytest.approx(cells * 0.05 ** 2)
    # levelled map frame: x = back (camera +z), y = right (camera +x)
    xy = result.floor_xy
    assert xy[:, 0].min() == pytest.approx(-3.02, abs=0.02)
    assert xy[:, 0].max() == pytest.approx(-1.03, abs=0.02)
    assert xy[:, 1].min() == pytest.approx(-0.98, abs=0.02)
    assert result.floor_plane[3] == pytest.approx(H, abs=1e-3)


def test_odometry_moves_and_turns_the_frame():
    vertices, faces = floor_and_wall()
    result = map_frame_fast(vertices, faces, [-0.7, -1.4], 90.0, FastParams(), rng=0,
                            keep_points=True)
    # rotated by +90 deg about z: (x, y) -> (-y, x), then translated
    assert result.floor_xy[:, 0].min() == pytest.approx(-1.01 - 0.7, abs=0.02)
    assert result.floor_xy[:, 1].max() == pytest.approx(-1.03 - 1.4, abs=0.02)


def test_only_the_seed_region_is_kept():
    vertices, faces = floor_and_wall(gap=True)
    result = map_frame_fast(vertices, faces, [0.0, 0.0], 0.0, FastParams(), rng=0,
                            keep_points=True)
    assert result.floor_xy[:, 1].max() < 1.1  # the patch at camera x >= 2 m is left out


def test_islands_of_floor_are_kept_as_the_faithful_mode_keeps_them():
    from mapping.fast import fast_params_from
    from mapping.params import PipelineParams, RegionGrowingParams

    vertices, faces = floor_and_wall(gap=True)
    alone = map_frame_fast(vertices, faces, [0.0, 0.0], 0.0, FastParams(), rng=0)
    # the 0.5 x 0.5 m patch beside it: cells whose centre it holds, 10 x 10 of 5 cm
    both = map_frame_fast(vertices, faces, [0.0, 0.0], 0.0, FastParams(min_island_area_m2=0.01),
                          rng=0)
    assert len(both.cells) - len(alone.cells) == 100
    assert fast_params_from(PipelineParams()).min_island_area_m2 == 0.01
    thesis = PipelineParams(region_growing=RegionGrowingParams(noise_band=False))
    assert fast_params_from(thesis).min_island_area_m2 == 0.0
    big = map_frame_fast(vertices, faces, [0.0, 0.0], 0.0, FastParams(min_island_area_m2=0.3),
                         rng=0)
    assert len(big.cells) == len(alone.cells)


def test_same_seed_same_result():
    vertices, faces = floor_and_wall(-10.0)
    vertices = vertices + np.random.default_rng(3).normal(0, 0.003, vertices.shape)
    a = map_frame_fast(vertices, faces, [0, 0], 0, FastParams(), rng=7)
    b = map_frame_fast(vertices, faces, [0, 0], 0, FastParams(), rng=7)
    np.testing.assert_array_equal(a.floor_plane, b.floor_plane)
    np.testing.assert_array_equal(a.cells, b.cells)


def test_incremental_map_grows_and_keeps_earlier_frames():
    floor_map = IncrementalFloorMap(0.1)
    floor_map.add(np.array([[0, 0], [1, 0], [1, 1]]))
    floor_map.add(np.array([[-50, 30]]))
    floor_map.add(np.array([[200, -7]]))
    raster = floor_map.to_raster()
    assert floor_map.area_m2 == pytest.approx(5 * 0.01)
    assert raster.mask.sum() == 5
    assert raster.origin == pytest.approx((-5.0, 3.1))
    assert raster.mask.shape == (30 + 7 + 1, 250 + 1)
    # cell (1, 1): x in [0.1, 0.2), y in [0.1, 0.2): row from the top, column from the left
    row, col = int(round((3.1 - 0.2) / 0.1)), int(round((0.1 + 5.0) / 0.1))
    assert raster.mask[row, col]
    assert floor_map.n_frames == 3


def test_empty_map_and_bad_parameters():
    with pytest.raises(NoFloorFound, match="no floor"):
        IncrementalFloorMap(0.05).to_raster()
    with pytest.raises(ValueError, match="pixel_size_m"):
        IncrementalFloorMap(0.0)
    with pytest.raises(ValueError, match="connectivity"):
        FastParams(connectivity=6)


def test_refit_is_precise_far_from_the_sensor():
    # a noise-free floor 2-8 m away: the float32 refit must not lose the plane (a float32
    # running sum of the coordinates tilts it by ~1e-4)
    floor = grid_mesh(np.array([-2.0, -H, -8.0]), np.array([4.0, 0, 0]), np.array([0, 0, 6.0]),
                      300, 300)[0]
    vertices = tilt_about_x(floor, -20.0).astype(np.float32)
    plane, inliers = fit_floor_fast(vertices, FastParams(), rng=0)
    true_normal = tilt_about_x(np.array([[0.0, 1.0, 0.0]]), -20.0)[0]
    assert np.linalg.norm(plane[:3] - true_normal) < 1e-5
    assert plane[3] == pytest.approx(H, abs=2e-6)
    assert inliers.all()


def test_centre_prefilter_keeps_every_face_that_holds_a_centre():
    # a jittered grid of 1.3 cm faces whose coordinates within 2 mm of a pixel-centre line are
    # moved onto it (float32 then puts them on either side): testing only the prefilter's
    # candidates finds the same pixel centres as testing every floor face
    p = 0.05
    rng = np.random.default_rng(5)
    vertices, faces = grid_mesh(np.array([0.0, 0.0, 0.0]), np.array([1.0, 0, 0]),
                                np.array([0, 1.0, 0]), 77, 77)
    xy = vertices[:, :2] + rng.uniform(-0.004, 0.004, (len(vertices), 2))
    line = np.round(xy / p - 0.5)
    snap = np.abs(xy / p - 0.5 - line) < 0.04
    xy[snap] = (line[snap] + 0.5) * p
    assert snap.sum() > 500
    xy = xy.astype(np.float32)
    inliers = rng.random(len(xy)) > 0.02
    corners = [faces[:, 0], faces[:, 1], faces[:, 2]]
    lines = [xy[inliers, axis] / np.float32(p) - np.float32(0.5) for axis in (0, 1)]
    n_floor, candidates = _floor_faces_over_centres(inliers, corners, *lines)
    floor = np.flatnonzero(inliers[faces].all(axis=1))
    assert n_floor == len(floor)
    assert np.isin(candidates, floor).all()
    assert len(candidates) < 0.25 * len(floor)

    def centres(which):
        xs = [xy[faces[which, k], 0].astype(np.float64) for k in range(3)]
        ys = [xy[faces[which, k], 1].astype(np.float64) for k in range(3)]
        return set(zip(*(a.tolist() for a in _cells_with_centre_inside(xs, ys, p))))

    everything = centres(floor)
    assert len(everything) > 0.9 * 20 * 20  # nearly all of the 20 x 20 centres of the square
    assert centres(candidates) == everything


def test_far_from_the_map_origin_the_cells_only_move():
    # float32 coordinates 1000 km out would be 6 cm coarse: the frame's cells must still be
    # those near the origin, moved by whole pixels (p = 1/16 m: the shift is exact)
    vertices, faces = floor_and_wall(-10.0)
    vertices = vertices + np.random.default_rng(4).normal(0, 0.003, vertices.shape)
    params = FastParams(pixel_size_m=0.0625)
    near = map_frame_fast(vertices, faces, [0.0, 0.0], 30.0, params, rng=2)
    far = map_frame_fast(vertices, faces, [1.0e6, -2.5e5], 30.0, params, rng=2)
    np.testing.assert_array_equal(far.cells, near.cells + [16_000_000, -4_000_000])
    assert far.n_floor_faces == near.n_floor_faces


def test_a_floor_between_pixel_centres_is_no_floor():
    # a 4 cm floor patch that holds no pixel centre: no region, where a seed would otherwise
    # pick up the empty raster
    patch = grid_mesh(np.array([0.03, -H, -1.02]), np.array([0.04, 0, 0]),
                      np.array([0, 0, 0.04]), 20, 20)
    with pytest.raises(NoFloorFound, match="no pixel centre"):
        map_frame_fast(*patch, [0.0, 0.0], 0.0, FastParams(), rng=0)
    # the points rule marks the pixels the patch's points fall in
    result = map_frame_fast(*patch, [0.0, 0.0], 0.0, FastParams(raster_rule="points"), rng=0)
    assert len(result.cells) == 4
