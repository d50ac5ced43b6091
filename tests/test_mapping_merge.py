"""Merging frames into the map frame (thesis 2.5)."""

import numpy as np
import pytest

from mapping.merge import estimate_rotation_deg, rotation_z, transform_to_map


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


def test_estimate_rotation_recovers_28_deg_from_two_wall_sets():
    assert estimate_rotation_deg(_walls(0.0), _walls(28.0)) == pytest.approx(28.0, abs=1e-9)
    assert estimate_rotation_deg(_walls(10.0), _walls(-18.0)) == pytest.approx(-28.0, abs=1e-9)
    # R(theta) applied to frame b's normals gives frame a's.
    theta = estimate_rotation_deg(_walls(0.0), _walls(28.0))
    np.testing.assert_allclose(_walls(28.0)[:, :3] @ rotation_z(theta).T, _walls(0.0)[:, :3],
                               atol=1e-12)


def test_estimate_rotation_without_walls_is_none():
    floor_only = np.array([[0.0, 0.0, 1.0, 0.6]])
    assert estimate_rotation_deg(floor_only, _walls(5.0)) is None
