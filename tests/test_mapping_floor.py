"""Identifying the floor plane (2.3.2), choosing the seed face (2.4.1) and levelling (2.5)."""

import numpy as np
import pytest

from kinect_model.errors import NoFloorFound
from mapping.floor import (
    SEED_CASE_AXES,
    floor_from_tilt,
    identify_floor,
    levelling_rotation,
    rotation_between,
    seed_case,
    select_seed,
    sensor_tilt_deg,
)
from mapping.params import RegionGrowingParams
from mapping.ransac import Plane, normalise_plane
from mapping.synthetic import camera_axes_in_levelled, grid_mesh


def _plane(abcd, inliers=()):
    return Plane(abcd=normalise_plane(abcd), inliers=np.asarray(inliers, dtype=np.int64),
                 centroid=np.zeros(3))


def test_identify_floor_picks_the_floor_among_walls_and_ceiling():
    floor = _plane([0.0, np.cos(0.2), np.sin(0.2), 0.64])
    planes = [_plane([0, 0, 1, 3.0]), _plane([0, -1, 0, 1.9]), floor, _plane([1, 0, 0, 1.2])]
    assert identify_floor(planes) is floor


def test_identify_floor_prefers_the_floor_to_a_parallel_table_top():
    table = _plane([0, 1, 0, 0.24])
    floor = _plane([0, 0.9995, 0.0316, 0.64])
    assert identify_floor([table, floor]) is floor


def test_identify_floor_raises_for_walls_only():
    walls = [_plane([0, 0, 1, 3.0]), _plane([1, 0, 0, 1.2]), _plane([0, -1, 0, 1.9])]
    with pytest.raises(NoFloorFound, match="no plane of 3"):
        identify_floor(walls)
    with pytest.raises(NoFloorFound):
        identify_floor([])


def test_levelling_a_floor_seen_with_minus_15_deg_tilt_puts_it_at_minus_h():
    height = 0.64
    axes = camera_axes_in_levelled(-15.0)                    # p_lev = axes @ p_cam
    rng = np.random.default_rng(0)
    floor_lev = np.column_stack([rng.uniform(-3, -1, 100), rng.uniform(-1, 1, 100),
                                 np.full(100, -height)])
    floor_cam = floor_lev @ axes                             # rows: axes.T @ p
    normal_cam = axes.T @ np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(normal_cam, [0, np.cos(np.radians(15)), np.sin(np.radians(15))],
                               atol=1e-12)

    rotation = levelling_rotation(normal_cam)

    levelled = floor_cam @ rotation.T
    np.testing.assert_allclose(levelled[:, 2], -height, atol=1e-12)
    np.testing.assert_allclose(levelled, floor_lev, atol=1e-12)  # heading kept: pure pitch
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0)


def test_levelling_an_untilted_camera_is_the_axis_permutation():
    np.testing.assert_allclose(levelling_rotation([0, 1, 0]),
                               [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-15)


def test_rotation_between_handles_opposite_vectors():
    rotation = rotation_between([0, 0, 1], [0, 0, -1])
    np.testing.assert_allclose(rotation @ [0, 0, 1], [0, 0, -1], atol=1e-12)


def test_seed_face_is_on_the_floor_near_its_centre():
    vertices, faces = grid_mesh([-1, -0.6, -3], [2, 0, 0], [0, 0, 2], 20, 20)  # camera floor
    floor = Plane(abcd=normalise_plane([0, 1, 0, 0.6]), inliers=np.arange(len(vertices)),
                  centroid=vertices.mean(axis=0))
    seed = select_seed(vertices, faces, floor).face
    centroid = vertices[faces[seed]].mean(axis=0)
    assert np.all(np.abs(centroid[[0, 2]] - [0.0, -2.0]) < 0.1)   # inside the thesis's box


@pytest.mark.parametrize("normal, case, axes", [
    ([0.0, 0.2, 0.98], 1, (0, 1)), ([0.1, 0.97, 0.2], 2, (0, 2)), ([0.99, 0.1, 0.1], 3, (1, 2))])
def test_seed_cases_of_the_thesis(normal, case, axes):
    normal = np.asarray(normal) / np.linalg.norm(normal)
    assert seed_case(normal) == case and SEED_CASE_AXES[case] == axes
    assert seed_case(-normal) == case


def test_seed_point_lies_within_value_of_the_mean_on_the_case_axes():
    # A camera-frame floor (case 2: x and z) with a strip cut out around the mean's x, so
    # the point nearest the mean in 3-D is off the strip and the box picks another.
    vertices, faces = grid_mesh([-1, -0.6, -3], [2, 0, 0], [0, 0, 2], 20, 20)
    floor = Plane(abcd=normalise_plane([0, 1, 0, 0.6]), inliers=np.arange(len(vertices)),
                  centroid=vertices.mean(axis=0))
    seed = select_seed(vertices, faces, floor, RegionGrowingParams(seed_box_m=0.05))
    assert seed.case == 2 and seed.in_box
    mean = vertices.mean(axis=0)
    point = vertices[seed.vertex]
    assert abs(point[0] - mean[0]) < 0.05 and abs(point[2] - mean[2]) < 0.05
    assert seed.vertex in faces[seed.face]
    # Two strips, x < -0.75 and x > 0.75: their mean (x = 0) has no point within value.
    strips = np.flatnonzero(np.abs(vertices[:, 0]) > 0.75)
    split = Plane(abcd=floor.abcd, inliers=strips, centroid=np.zeros(3))
    moved = select_seed(vertices, faces, split, RegionGrowingParams(seed_box_m=0.05))
    assert moved.in_box is False
    assert abs(vertices[moved.vertex][0]) == pytest.approx(0.8)      # nearest strip column
    assert np.all(np.isin(faces[moved.face], strips))


@pytest.mark.parametrize("tilt_deg", [-45.0, -50.0, -40.0, 10.0])
def test_levelling_recovers_a_large_tilt_and_the_floor_is_told_from_walls(tilt_deg):
    axes = camera_axes_in_levelled(tilt_deg)
    floor = _plane(np.append(axes.T @ np.array([0.0, 0.0, 1.0]), 1.1))
    wall_ahead = _plane(np.append(axes.T @ np.array([1.0, 0.0, 0.0]), 2.0))  # faces the sensor
    side_wall = _plane(np.append(axes.T @ np.array([0.0, 1.0, 0.0]), 1.0))
    assert identify_floor([wall_ahead, side_wall, floor]) is floor
    assert sensor_tilt_deg(floor.normal) == pytest.approx(tilt_deg, abs=1e-9)
    rotation = levelling_rotation(floor.normal)
    np.testing.assert_allclose(rotation @ axes.T, np.eye(3), atol=1e-12)
    levelled_z = rotation @ floor.normal
    assert np.degrees(np.arccos(min(1.0, levelled_z[2]))) < 0.1


def test_levelling_error_stays_below_0_1_deg_for_a_45_deg_tilt_seen_with_noise():
    axes = camera_axes_in_levelled(-45.0)
    rng = np.random.default_rng(2)
    points_lev = np.column_stack([rng.uniform(-3, -1, 3000), rng.uniform(-1, 1, 3000),
                                  -1.1 + rng.normal(0, 0.003, 3000)])
    from mapping.ransac import fit_plane_lstsq
    plane = fit_plane_lstsq(points_lev @ axes)               # camera frame
    rotation = levelling_rotation(plane[:3])
    tilt_error = np.degrees(np.arccos(min(1.0, (rotation @ axes.T)[2, 2])))
    assert tilt_error < 0.1
    assert sensor_tilt_deg(plane[:3]) == pytest.approx(-45.0, abs=0.1)


@pytest.mark.parametrize("height", [0.8, None])
def test_floor_from_the_manifest_tilt(height):
    axes = camera_axes_in_levelled(-45.0)
    floor_lev = grid_mesh([-3, -1, -0.8], [2, 0, 0], [0, 2, 0], 20, 20)[0]
    wall_lev = grid_mesh([-3, -1, -0.8], [0, 2, 0], [0, 0, 1.5], 20, 15)[0]
    vertices = np.concatenate([floor_lev, wall_lev]) @ axes  # camera frame
    plane = floor_from_tilt(vertices, -45.0, height, 0.01)
    assert plane.offset == pytest.approx(0.8, abs=0.011)
    np.testing.assert_allclose(plane.normal, axes.T @ [0, 0, 1], atol=1e-12)
    assert len(plane.inliers) >= len(floor_lev)
