"""Merging frames into the map frame (thesis 2.5)."""

import numpy as np
import pytest

from mapping.merge import match_walls, rotation_z, transform_to_map


def test_rotation_by_90_deg_maps_x_to_y():
    np.testing.assert_allclose(transform_to_map([[1.0, 0.0, 0.0]], [0.0, 0.0], 90.0),
                               [[0.0, 1.0, 0.0]], atol=1e-15)


def test_translation_is_added_after_rotation_and_z_is_kept():
    out = transform_to_map(np.array([[1.0, 2.0, -0.6]]), [-0.5, 0.25], 180.0)
    np.testing.assert_allclose(out, [[-1.5, -1.75, -0.6]], atol=1e-12)


def test_transform_keeps_triangle_shapes():
    triangles = np.random.default_rng(0).normal(size=(5, 3, 3))
    assert transform_to_map(triangles, [1, 2], 33).shape == (5, 3, 3)
    with pytest.raises(ValueError, match="translation_m"):
        transform_to_map(triangles, [1, 2, 3], 0)


def _walls(heading_deg):
    """Levelled (x back, y right) normals of two walls and the floor for a sensor turned by
    heading_deg: the walls' normals turn the other way in the sensor's frame."""
    world = np.array([[1.0, 0.0, 0.0, 2.0], [0.0, -1.0, 0.0, 1.5], [0.0, 0.0, 1.0, 0.6]])
    normals = world[:, :3] @ rotation_z(-heading_deg).T
    return np.column_stack([normals, world[:, 3]])


def _rotation_deg(planes_a, planes_b, prior_deg):
    """The pipeline's rotation estimate (thesis 2.5): the angle of the largest wall matched."""
    matches = match_walls(planes_a, planes_b, prior_deg=prior_deg)
    return matches[0].angle_deg if matches else None


def test_matched_walls_recover_28_deg_from_two_wall_sets():
    # the odometry's prior 3 deg off: the walls still pair up, and give the true angle
    assert _rotation_deg(_walls(0.0), _walls(28.0), 25.0) == pytest.approx(28.0, abs=1e-9)
    assert _rotation_deg(_walls(10.0), _walls(-18.0), -31.0) == pytest.approx(-28.0, abs=1e-9)
    # R(theta) applied to frame b's normals gives frame a's.
    theta = _rotation_deg(_walls(0.0), _walls(28.0), 25.0)
    np.testing.assert_allclose(_walls(28.0)[:, :3] @ rotation_z(theta).T, _walls(0.0)[:, :3],
                               atol=1e-12)


def test_no_wall_no_match():
    floor_only = np.array([[0.0, 0.0, 1.0, 0.6]])
    assert match_walls(floor_only, _walls(5.0), prior_deg=5.0) == []


def test_walls_are_matched_given_the_odometry_prior_not_across_90_deg():
    # Frame a sees only the side wall, frame b only the wall ahead (the classroom's frames 0
    # and 1): the nearest normals are 90 deg apart, which the prior of 0 deg rules out.
    side = np.array([[0.0, -1.0, 0.0, 0.88], [0.0, 0.0, 1.0, 0.64]])
    ahead = np.array([[1.0, 0.0, 0.0, 3.2], [0.0, 0.0, 1.0, 0.64]])
    assert match_walls(side, ahead, prior_deg=0.0) == []
    # With a prior of -90 deg the same pair is one wall.
    matches = match_walls(side, ahead, prior_deg=-90.0)
    assert len(matches) == 1 and matches[0].angle_deg == pytest.approx(-90.0)


def test_parallel_walls_are_told_apart_by_their_offsets():
    # Frame a: two parallel faces 3.2 m and 2.55 m ahead; frame b, 0.7 m further forward
    # (-x in the map), sees them at 2.5 m and 1.85 m, listed the other way round.
    a = np.array([[1.0, 0.0, 0.0, 3.2], [1.0, 0.0, 0.0, 2.55]])
    b = np.array([[1.0, 0.0, 0.0, 1.85], [1.0, 0.0, 0.0, 2.5]])
    matches = match_walls(a, b, prior_deg=0.0, translation_a=[0.0, 0.0],
                          translation_b=[-0.7, 0.0], sizes_a=[900, 400], sizes_b=[300, 800])
    assert [(m.plane_a, m.plane_b) for m in matches] == [(0, 1), (1, 0)]   # largest first
    assert matches[0].offset_residual_m == pytest.approx(0.0, abs=1e-12)


def test_estimated_angle_and_sign_with_a_28_deg_prior():
    assert _rotation_deg(_walls(0.0), _walls(28.3), 28.0) == pytest.approx(28.3, abs=1e-9)
    matches = match_walls(_walls(0.0), _walls(28.3), prior_deg=28.0, gate_deg=1.0)
    assert {(m.plane_a, m.plane_b) for m in matches} == {(0, 0), (1, 1)}
    assert all(m.residual_deg == pytest.approx(0.3) for m in matches)
    assert match_walls(_walls(0.0), _walls(28.3), prior_deg=20.0, gate_deg=5.0) == []


def test_offset_misfit_is_measured_at_the_sensor_not_the_map_origin():
    # A wall x = 6 (map frame) seen from (4, 4) and, 0.5 m further along x, from (4.5, 4); the
    # true heading change is 0 but the odometry says 4 deg. Put into the map frame each with
    # its own normal, the two planes would differ by 4.5 cos 4 + 4 sin 4 - 4.5 = 0.268 m at the
    # map's origin, beyond a 0.25 m gate; at frame a's sensor they coincide.
    a = np.array([[-1.0, 0.0, 0.0, 2.0]])          # n . p + d = 0 in frame a: x = 2
    b = np.array([[-1.0, 0.0, 0.0, 1.5]])          # frame b: x = 1.5
    matches = match_walls(a, b, prior_deg=4.0, translation_a=[4.0, 4.0],
                          translation_b=[4.5, 4.0], max_offset_residual_m=0.25,
                          assignment="global")
    assert len(matches) == 1
    assert matches[0].offset_residual_m == pytest.approx(0.0, abs=1e-12)
    assert matches[0].angle_deg == pytest.approx(0.0, abs=1e-12)
    assert matches[0].residual_deg == pytest.approx(4.0)
    # a parallel plane 0.3 m behind is another surface
    far = np.array([[-1.0, 0.0, 0.0, 1.8]])
    assert match_walls(a, far, prior_deg=4.0, translation_a=[4.0, 4.0],
                       translation_b=[4.5, 4.0], max_offset_residual_m=0.25,
                       assignment="global") == []
