"""Region growing over triangles (thesis 2.4)."""

import numpy as np
import pytest

from mapping.params import RegionGrowingParams
from mapping.ransac import Plane, normalise_plane
from mapping.region_growing import face_adjacency, grow_region
from mapping.synthetic import grid_mesh, weld_meshes

FLOOR = normalise_plane([0.0, 1.0, 0.0, 0.6])     # camera frame: floor 0.6 m below the sensor


def _floor_and_wall():
    floor = grid_mesh([-1, -0.6, -1], [2, 0, 0], [0, 0, -2], 10, 10)        # y = -0.6
    wall = grid_mesh([-1, -0.6, -3], [2, 0, 0], [0, 1.5, 0], 10, 6)         # z = -3, joined
    return weld_meshes(floor, wall), 2 * 10 * 10


def test_face_adjacency_of_a_square():
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    neighbours = face_adjacency(faces)
    assert neighbours[0].tolist() == [1] and neighbours[1].tolist() == [0]


def test_grid_faces_share_edges_across_the_crease():
    (vertices, faces), n_floor = _floor_and_wall()
    neighbours = face_adjacency(faces)
    crossing = sum(int(np.any(nb >= n_floor)) for nb in neighbours[:n_floor])
    assert crossing == 10          # one floor face per cell along the crease touches the wall


def test_growing_from_the_floor_covers_the_floor_and_stops_at_the_crease():
    (vertices, faces), n_floor = _floor_and_wall()
    region = grow_region(vertices, faces, seed_face=55, params=RegionGrowingParams(),
                         floor_plane=FLOOR)
    np.testing.assert_array_equal(region, np.arange(n_floor))


def test_without_the_plane_test_a_gentle_slope_is_grown_into():
    floor = grid_mesh([-1, -0.6, -1], [2, 0, 0], [0, 0, -1], 10, 5)
    slope = grid_mesh([-1, -0.6, -2], [2, 0, 0], [0, 0.35, -1], 10, 5)   # ~19 deg ramp
    vertices, faces = weld_meshes(floor, slope)
    normal_only = grow_region(vertices, faces, 5, RegionGrowingParams())
    assert len(normal_only) == len(faces)
    on_floor = grow_region(vertices, faces, 5, RegionGrowingParams(), floor_plane=FLOOR)
    centroids = vertices[faces[on_floor]].mean(axis=1)
    assert np.all(np.abs(centroids[:, 1] + 0.6) <= 0.05)
    assert 100 <= len(on_floor) < len(faces)


def test_region_is_connected_to_the_seed_only_under_the_thesis_rule():
    a = grid_mesh([-1, -0.6, -1], [1, 0, 0], [0, 0, -1], 4, 4)
    b = grid_mesh([0.5, -0.6, -1], [1, 0, 0], [0, 0, -1], 4, 4)       # separate patch
    vertices, faces = weld_meshes(a, b)
    plane = Plane(abcd=FLOOR, inliers=np.arange(len(vertices)), centroid=np.zeros(3))
    thesis = RegionGrowingParams(noise_band=False)
    np.testing.assert_array_equal(grow_region(vertices, faces, 0, thesis, plane),
                                  np.arange(32))
    # Issue 19's noise band: the other 1 m^2 patch on the floor plane is floor too, but not
    # when islands must be larger than it.
    np.testing.assert_array_equal(grow_region(vertices, faces, 0, floor_plane=plane),
                                  np.arange(64))
    np.testing.assert_array_equal(
        grow_region(vertices, faces, 0, RegionGrowingParams(min_island_area_m2=1.5), plane),
        np.arange(32))


def _rough_far_floor(rng):
    """Floor 0.6 m below the sensor, 2-2.5 m ahead, 4 mm cells with +-4 mm of height jitter:
    the normals of many faces are more than 45 deg off while every vertex is within 4 mm."""
    vertices, faces = grid_mesh([-0.1, -0.6, -2.0], [0.2, 0, 0], [0, 0, -0.5], 50, 125)
    vertices = vertices.copy()
    vertices[:, 1] += rng.uniform(-0.004, 0.004, len(vertices))
    return vertices, faces


def test_the_noise_band_grows_over_floor_whose_normals_the_noise_turned():
    vertices, faces = _rough_far_floor(np.random.default_rng(3))
    normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                       vertices[faces[:, 2]] - vertices[faces[:, 0]])
    off = 1 - np.abs(normals[:, 1]) / np.linalg.norm(normals, axis=1)
    assert np.mean(off >= 0.3) > 0.2                     # the thesis's test fails on many
    thesis = grow_region(vertices, faces, 0, RegionGrowingParams(noise_band=False), FLOOR)
    banded = grow_region(vertices, faces, 0, RegionGrowingParams(), FLOOR)
    assert len(thesis) < 0.9 * len(faces)
    # 2-2.5 m deep the band is 3 mm + 4 mm/m^2 * z^2 >= 19 mm: every face is in it.
    np.testing.assert_array_equal(banded, np.arange(len(faces)))


def test_the_noise_band_is_tight_near_the_sensor():
    # A patch 2 cm above the floor, 1 m ahead, separate from the floor the seed is on: the
    # band there is 7 mm, so it is no floor island; 3.5 m ahead (52 mm) it would be.
    floor = grid_mesh([-1, -0.6, -0.5], [2, 0, 0], [0, 0, -0.3], 10, 3)
    near = grid_mesh([-0.2, -0.58, -0.9], [0.4, 0, 0], [0, 0, -0.2], 4, 2)
    far = grid_mesh([-0.2, -0.58, -3.4], [0.4, 0, 0], [0, 0, -0.2], 4, 2)
    vertices, faces = weld_meshes(floor, near, far)
    region = grow_region(vertices, faces, 0, RegionGrowingParams(), FLOOR)
    np.testing.assert_array_equal(region, np.r_[np.arange(60), np.arange(76, 92)])


def _floor_and_ramp(angle_deg):
    """A floor (camera y = -0.6) and, past z = -1, a ramp rising at angle_deg, welded."""
    floor = grid_mesh([-1, -0.6, 0], [2, 0, 0], [0, 0, -1], 10, 5)
    t = np.radians(angle_deg)
    ramp = grid_mesh([-1, -0.6, -1], [2, 0, 0], [0, np.sin(t), -np.cos(t)], 10, 5)
    return weld_meshes(floor, ramp)


def test_growing_stops_at_a_30_deg_crease_and_crosses_a_5_deg_one():
    # 1 - cos(30 deg) = 0.134 and 1 - cos(5 deg) = 0.0038: a threshold of 0.05 (18.2 deg)
    # separates them, with the normal test alone (no plane distance).
    params = RegionGrowingParams(normal_threshold=0.05)
    vertices, faces = _floor_and_ramp(30.0)
    np.testing.assert_array_equal(grow_region(vertices, faces, 5, params), np.arange(100))
    vertices, faces = _floor_and_ramp(5.0)
    np.testing.assert_array_equal(grow_region(vertices, faces, 5, params), np.arange(200))
    # The thesis's 0.3 (45.6 deg) crosses 30 deg too.
    vertices, faces = _floor_and_ramp(30.0)
    assert len(grow_region(vertices, faces, 5, RegionGrowingParams())) == 200


def test_face_adjacency_matches_brute_force_including_a_non_manifold_edge():
    rng = np.random.default_rng(0)
    faces = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4], [2, 1, 5], [6, 7, 8]])  # edge 0-1 x3
    faces = np.concatenate([faces, rng.integers(0, 30, size=(40, 3))])
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
                  & (faces[:, 0] != faces[:, 2])]
    adjacency = face_adjacency(faces)
    edge_sets = [{frozenset(e) for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}
                 for f in faces.tolist()]
    for f in range(len(faces)):
        expected = [g for g in range(len(faces)) if g != f and edge_sets[f] & edge_sets[g]]
        assert adjacency[f].tolist() == expected
    assert adjacency[0].tolist()[:3] == [1, 2, 3]
    assert adjacency[4].tolist() == [] or 4 not in adjacency[4].tolist()
    assert len(face_adjacency(np.zeros((0, 3), dtype=int))) == 0


def _gentle_arc(n_strips=40, step_deg=2.0, radius=2.0, n_across=5, width=0.1):
    """A surface curving gently up, 2 deg per strip of faces, 80 deg in all: strip ``i``'s two
    faces per cell are flat, their normal tilted ``(i + 1/2) * step_deg`` from +z."""
    phi = np.radians(step_deg) * np.arange(n_strips + 1)
    y = width * np.arange(n_across + 1)
    pp, yy = np.meshgrid(phi, y, indexing="ij")
    vertices = np.stack([radius * np.sin(pp), yy, radius * (1 - np.cos(pp))], axis=-1)
    index = np.arange(vertices.shape[0] * vertices.shape[1]).reshape(vertices.shape[:2])
    a, b = index[:-1, :-1].ravel(), index[1:, :-1].ravel()
    c, d = index[:-1, 1:].ravel(), index[1:, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, d]), np.column_stack([a, d, c])])
    return vertices.reshape(-1, 3), faces


def test_region_growing_follows_the_running_mean_normal_along_a_gentle_curve():
    """Thesis 2.4, step 4.c: the mean normal is recomputed as faces join, so on a gently
    curving surface the region goes on past the 45.6 deg a normal threshold of 0.3 allows from
    the seed's own normal (a mean frozen at the seed's would stop there, 23 strips of 40)."""
    vertices, faces = _gentle_arc()
    seed = 0                                                   # the first strip, tilt 1 deg
    assert RegionGrowingParams().normal_threshold == 0.3          # the thesis (3.1.1, 3.2.1)
    region = grow_region(vertices, faces, seed, RegionGrowingParams())
    # independent of the module: each face's tilt from the seed face's normal
    e1 = vertices[faces[:, 1]] - vertices[faces[:, 0]]
    e2 = vertices[faces[:, 2]] - vertices[faces[:, 0]]
    normals = np.cross(e1, e2)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    tilt = np.degrees(np.arccos(np.clip(np.abs(normals @ normals[seed]), 0, 1)))
    within_seed_threshold = np.flatnonzero(1 - np.cos(np.radians(tilt)) < 0.3)
    assert len(within_seed_threshold) == 2 * 23 * 5            # strips 0..22 (tilt <= 44 deg)
    assert len(region) == 2 * 40 * 5                           # the running mean takes all 80 deg
    assert np.isin(within_seed_threshold, region).all()
    assert tilt[region].max() == pytest.approx(78.0, abs=1e-6)
    # a threshold of 0.15 (31.8 deg from the mean) stops earlier, and still past the seed's cone
    tighter = grow_region(vertices, faces, seed, RegionGrowingParams(normal_threshold=0.15))
    assert 2 * 16 * 5 < len(tighter) < len(region)


def test_a_2_cm_step_welded_to_the_floor_is_floor_only_under_the_thesis_rule():
    # Floor 0.8-1.4 m ahead, then a 2 cm rise over 5 cm (22 deg, as decimation leaves a
    # sill's edge) and a 0.3 m deep top, all one mesh. Their normals pass the thesis's test and
    # their centroids are within 5 cm of the plane; with the noise band the centroids are above
    # half the band there (about 6 mm): no floor.
    floor = grid_mesh([-0.5, -0.6, -0.8], [1, 0, 0], [0, 0, -0.6], 10, 6)
    riser = grid_mesh([-0.5, -0.6, -1.4], [1, 0, 0], [0, 0.02, -0.05], 10, 1)
    top = grid_mesh([-0.5, -0.58, -1.45], [1, 0, 0], [0, 0, -0.3], 10, 3)
    vertices, faces = weld_meshes(floor, riser, top)
    thesis = grow_region(vertices, faces, 0, RegionGrowingParams(noise_band=False), FLOOR)
    np.testing.assert_array_equal(thesis, np.arange(200))
    banded = grow_region(vertices, faces, 0, RegionGrowingParams(), FLOOR)
    np.testing.assert_array_equal(banded, np.arange(120))
