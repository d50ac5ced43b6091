"""RANSAC plane extraction (thesis 2.3) and decimation (2.2) against known planes."""

import numpy as np
import pytest

from mapping.decimate import DITHER_M, decimate
from mapping.params import RansacParams
from mapping.ransac import find_planes, fit_plane_lstsq, fit_plane_ransac, normalise_plane
from mapping.synthetic import grid_mesh


def _points_on_plane(normal, offset, n, rng, extent=2.0, sigma=0.003):
    """n noisy points on n . p + offset = 0 around the foot of the origin."""
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    helper = np.eye(3)[np.argmin(np.abs(normal))]
    e1 = np.cross(normal, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    st = rng.uniform(-extent / 2, extent / 2, size=(n, 2))
    foot = -offset * normal
    return foot + st[:, :1] * e1 + st[:, 1:] * e2 + rng.normal(0, sigma, size=(n, 1)) * normal


def test_normalise_plane_makes_d_non_negative():
    abcd = normalise_plane([0.0, -2.0, 0.0, -1.3])
    np.testing.assert_allclose(abcd, [0.0, 1.0, 0.0, 0.65])


def test_lstsq_fit_is_exact_on_exact_points():
    rng = np.random.default_rng(1)
    points = _points_on_plane([0.2, 1.0, 0.1], 0.8, 50, rng, sigma=0.0)
    expected = normalise_plane([0.2, 1.0, 0.1, 0.8 * np.linalg.norm([0.2, 1.0, 0.1])])
    np.testing.assert_allclose(fit_plane_lstsq(points), expected, atol=1e-12)


def test_ransac_recovers_floor_under_30_percent_clutter():
    rng = np.random.default_rng(0)
    tilt = np.radians(12.0)
    normal = np.array([0.0, np.cos(tilt), np.sin(tilt)])    # floor seen by a tilted camera
    height = 0.64
    floor = _points_on_plane(normal, height, 1400, rng)
    clutter = rng.uniform([-2, -1, -4], [2, 1.5, -0.8], size=(600, 3))
    points = rng.permutation(np.concatenate([floor, clutter]))

    plane = fit_plane_ransac(points, RansacParams(), rng=np.random.default_rng(5))

    assert plane is not None
    assert np.degrees(np.arccos(plane.normal @ normal)) < 0.5
    assert plane.offset == pytest.approx(height, abs=0.003)
    assert 1350 <= len(plane.inliers) <= 1400 + 0.05 * 600
    # Same seed, same plane, bit for bit.
    again = fit_plane_ransac(points, RansacParams(), rng=np.random.default_rng(5))
    np.testing.assert_array_equal(plane.abcd, again.abcd)


def test_ransac_returns_none_without_enough_consensus():
    rng = np.random.default_rng(2)
    clutter = rng.uniform(-1, 1, size=(500, 3))
    assert fit_plane_ransac(clutter, RansacParams(min_consensus_fraction=0.5), rng=0) is None


def test_find_planes_separates_floor_and_two_walls_of_a_corner():
    rng = np.random.default_rng(3)
    truth = {  # camera frame: floor 0.7 m below, back wall 3 m ahead, right wall 1.5 m right
        "floor": (np.array([0.0, 1.0, 0.0]), 0.7, 800),
        "back": (np.array([0.0, 0.0, 1.0]), 3.0, 600),
        "right": (np.array([-1.0, 0.0, 0.0]), 1.5, 600),
    }
    points = np.concatenate([_points_on_plane(n, d, k, rng) for n, d, k in truth.values()])

    planes = find_planes(points, RansacParams(), rng=np.random.default_rng(0))

    assert len(planes) == 3
    for normal, offset, _ in truth.values():
        best = max(planes, key=lambda p: p.normal @ normal)
        assert np.degrees(np.arccos(min(1.0, best.normal @ normal))) < 1.0
        assert best.offset == pytest.approx(offset, abs=0.005)
    all_inliers = np.concatenate([p.inliers for p in planes])
    assert len(np.unique(all_inliers)) == len(all_inliers)  # disjoint consensus sets


def test_find_planes_rejects_bad_input():
    with pytest.raises(ValueError, match="points must have shape"):
        find_planes(np.zeros((5, 2)))


def test_decimate_reduces_and_keeps_a_plane_flat_and_facing_up():
    vertices, faces = grid_mesh([0, 0, 0], [2, 0, 0], [0, 2, 0], 40, 40)   # 3200 faces, z = 0
    new_vertices, new_faces = decimate(vertices, faces, 500)
    assert len(new_faces) <= 500
    # flat to the tie-breaking dither (DITHER_M = 0.1 mm, a few sigma at most)
    np.testing.assert_allclose(new_vertices[:, 2], 0.0, atol=6 * DITHER_M)
    tri = new_vertices[new_faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(normals[:, 2] > 0)
    # Already small enough: unchanged.
    same_vertices, same_faces = decimate(vertices, faces, 6000)
    assert same_vertices is vertices or np.array_equal(same_vertices, vertices)
    np.testing.assert_array_equal(same_faces, faces)


def test_find_planes_recovers_a_corner_under_30_percent_outliers_deterministically():
    rng = np.random.default_rng(11)
    truth = [(np.array([0.0, 1.0, 0.0]), 0.64, 700),       # floor
             (np.array([0.0, 0.0, 1.0]), 2.5, 500),        # wall ahead
             (np.array([1.0, 0.0, 0.0]), 1.2, 500)]        # wall to the left
    inliers = np.concatenate([_points_on_plane(n, d, k, rng) for n, d, k in truth])
    outliers = rng.uniform([-1.2, -0.64, -2.5], [1.5, 1.5, -0.5], size=(730, 3))  # 30 %
    points = rng.permutation(np.concatenate([inliers, outliers]))

    planes = find_planes(points, RansacParams(distance_threshold_m=0.008,
                                              min_consensus_fraction=0.12), rng=4)

    assert len(planes) >= 3
    for normal, offset, _ in truth:
        best = max(planes, key=lambda p: p.normal @ normal)
        assert np.degrees(np.arccos(min(1.0, best.normal @ normal))) < 0.5
        assert best.offset == pytest.approx(offset, abs=0.005)
    again = find_planes(points, RansacParams(distance_threshold_m=0.008,
                                             min_consensus_fraction=0.12), rng=4)
    assert [p.abcd.tolist() for p in again] == [p.abcd.tolist() for p in planes]
