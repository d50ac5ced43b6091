"""Identifying the floor plane (2.3.2), choosing the seed face (2.4.1) and levelling (2.5)."""

import numpy as np
import pytest

from kinect_model.errors import NoFloorFound
from mapping.floor import (choose_seed_face, identify_floor, levelling_rotation,
                           rotation_between)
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
    seed = choose_seed_face(vertices, faces, floor)
    centroid = vertices[faces[seed]].mean(axis=0)
    assert np.all(np.abs(centroid[[0, 2]] - [0.0, -2.0]) < 0.1)   # inside the thesis's box
