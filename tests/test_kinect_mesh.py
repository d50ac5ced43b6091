"""Depth -> points -> organized mesh, and the depth noise models, against known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kinect_model.mesh import depth_to_points, face_normals, organized_mesh
from kinect_model.noise import GaussianNoise, NoNoise, noise_from_name
from kinect_model.spec import KinectSpec

SPEC = KinectSpec()
TINY = SPEC.with_resolution(4, 3)  # width 4, height 3: 3 x 2 blocks of 2 x 2 pixels


# -------------------------------------------------------------------------- depth_to_points

def test_constant_depth_back_projects_onto_a_plane():
    d = 2.0
    points = depth_to_points(np.full((480, 640), d, dtype=np.float32), SPEC)
    assert points.shape == (480, 640, 3) and points.dtype == np.float64
    np.testing.assert_allclose(points[..., 2], -d)
    # pixel centres: the outermost column sits half a pixel inside the image edge
    half_width = d * math.tan(math.radians(SPEC.hfov_deg / 2))
    half_height = d * math.tan(math.radians(SPEC.vfov_deg / 2))
    np.testing.assert_allclose(points[:, -1, 0], half_width * (639 / 640))
    np.testing.assert_allclose(points[:, 0, 0], -half_width * (639 / 640))
    np.testing.assert_allclose(points[0, :, 1], half_height * (479 / 480))  # row 0 is the top
    assert points[240, -1, 0] == pytest.approx(half_width, rel=2e-3)


def test_missing_readings_become_nan():
    depth = np.full((3, 4), 1.5)
    depth[1, 2] = 0.0
    depth[0, 0] = np.nan
    points = depth_to_points(depth, TINY)
    assert np.isnan(points[1, 2]).all() and np.isnan(points[0, 0]).all()
    assert np.isfinite(points).sum() == 3 * 10


@pytest.mark.parametrize("depth, match", [
    (np.ones((4, 3)), r"depth must have shape \(spec.height, spec.width\) = \(3, 4\)"),
    (-np.ones((3, 4)), "depth must be >= 0"),
    (np.full((3, 4), np.inf), "depth must be >= 0"),
])
def test_depth_to_points_rejects_bad_depth(depth, match):
    with pytest.raises(ValueError, match=match):
        depth_to_points(depth, TINY)


# --------------------------------------------------------------------------- organized_mesh

def test_flat_image_gives_two_triangles_per_block():
    vertices, faces = organized_mesh(np.full((3, 4), 2.0), TINY)
    assert faces.shape == (2 * 3 * 2, 3) and faces.dtype == np.int64
    assert vertices.shape == (12, 3)
    # block (row 0, col 0) with pixels a=0 b=1 / c=4 d=5: triangles (a, c, b) and (b, c, d)
    np.testing.assert_array_equal(faces[:2], [[0, 4, 1], [1, 4, 5]])
    np.testing.assert_allclose(vertices, depth_to_points(np.full((3, 4), 2.0), TINY).reshape(-1, 3))


def test_normals_of_a_flat_image_face_the_sensor():
    vertices, faces = organized_mesh(np.full((3, 4), 2.0), TINY)
    np.testing.assert_allclose(face_normals(vertices, faces), np.tile([0.0, 0.0, 1.0], (12, 1)),
                               atol=1e-12)


def test_zero_pixel_drops_the_triangles_touching_it():
    depth = np.full((3, 4), 2.0)
    depth[1, 1] = 0.0   # an inner pixel belongs to 6 triangles
    vertices, faces = organized_mesh(depth, TINY)
    # pixel (2, 0) is only in triangle (a, c, b) of block (1, 0), which is dropped: unused
    assert len(faces) == 12 - 6 and len(vertices) == 10
    depth = np.full((3, 4), 2.0)
    depth[0, 0] = 0.0   # a corner pixel belongs to 1 triangle
    vertices, faces = organized_mesh(depth, TINY)
    assert len(faces) == 11 and len(vertices) == 11
    np.testing.assert_allclose(vertices[0], depth_to_points(depth, TINY)[0, 1])


def test_depth_jump_drops_the_triangles_across_it():
    depth = np.full((3, 4), 1.0)
    depth[:, 2:] = 2.0  # a silhouette between columns 1 and 2
    _, faces = organized_mesh(depth, TINY)
    assert len(faces) == 12 - 2 * 2
    _, faces = organized_mesh(depth, TINY, max_jump_ratio=1.5)
    assert len(faces) == 12
    depth[:, 2:] = 1.04  # a gentle slope is within 5 %
    _, faces = organized_mesh(depth, TINY)
    assert len(faces) == 12


def test_only_referenced_vertices_are_kept():
    depth = np.zeros((3, 4))
    depth[:2, :2] = 1.0  # one valid block in a corner, the rest has no reading
    vertices, faces = organized_mesh(depth, TINY)
    assert len(vertices) == 4 and sorted(np.unique(faces)) == [0, 1, 2, 3]


def test_normals_face_the_sensor_on_an_uneven_surface():
    rng = np.random.default_rng(7)
    spec = SPEC.with_resolution(64, 48)
    v, u = np.mgrid[0:48, 0:64]
    depth = 1.5 + 0.4 * np.sin(u / 7.0) * np.cos(v / 5.0) + rng.normal(0, 0.002, (48, 64))
    depth[rng.random((48, 64)) < 0.05] = 0.0
    depth[10:20, 30:40] += 0.8   # a box in front of a wall
    vertices, faces = organized_mesh(depth, spec)
    centroids = vertices[faces].mean(axis=1)
    assert len(faces) > 4000
    assert np.all(np.einsum("ij,ij->i", face_normals(vertices, faces), -centroids) > 0)


def test_full_frame_meshes_every_valid_block():
    # speed is measured by `floorbench bench`, never in a timed test
    depth = np.full((480, 640), 2.5, dtype=np.float32)
    depth[::7, ::5] = 0.0
    vertices, faces = organized_mesh(depth, SPEC)
    assert len(faces) > 500_000


def test_organized_mesh_rejects_bad_ratio():
    with pytest.raises(ValueError, match="max_jump_ratio must be a positive number"):
        organized_mesh(np.ones((3, 4)), TINY, max_jump_ratio=0)


# ----------------------------------------------------------------------------------- noise

def test_no_noise_copies_and_applies_the_range():
    depth = np.array([[0.0, 1.0, 5.0, 0.5]], dtype=np.float32)
    out = NoNoise().apply(depth, 0)
    assert out is not depth and out.dtype == np.float32
    np.testing.assert_array_equal(out, [[0.0, 1.0, 0.0, 0.0]])
    np.testing.assert_array_equal(depth, [[0.0, 1.0, 5.0, 0.5]])  # input untouched


def test_gaussian_noise_statistics_and_seeding():
    depth = np.full((200, 200), 2.0, dtype=np.float32)
    depth[:10] = 0.0
    noise = GaussianNoise(sigma_m=0.01)
    a, b, c = noise.apply(depth, 42), noise.apply(depth, 42), noise.apply(depth, 43)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.dtype == np.float32 and np.all(a[:10] == 0.0)
    error = a[10:] - 2.0
    assert abs(error.mean()) < 0.001 and error.std() == pytest.approx(0.01, rel=0.05)
    generator = np.random.default_rng(5)
    np.testing.assert_array_equal(noise.apply(depth, np.random.default_rng(5)),
                                  noise.apply(depth, generator))


def test_noise_pushing_a_reading_out_of_range_zeroes_it():
    depth = np.full((100, 100), 3.5)   # exactly at max_range_m: about half leave the range
    out = GaussianNoise(sigma_m=0.01).apply(depth, 0, spec=SPEC)
    assert 0.4 < np.mean(out == 0.0) < 0.6
    assert out.max() <= 3.5
    narrow = KinectSpec(min_range_m=0.5, max_range_m=4.0)
    assert np.all(GaussianNoise(sigma_m=0.01).apply(depth, 0, spec=narrow) > 0)


def test_noise_from_name_round_trips_to_dict():
    for model in (NoNoise(), GaussianNoise(sigma_m=0.004)):
        assert noise_from_name(**model.to_dict()) == model
    assert GaussianNoise().to_dict() == {"name": "gaussian", "sigma_m": 0.002}
    assert NoNoise().to_dict() == {"name": "none"}


@pytest.mark.parametrize("call, match", [
    (lambda: noise_from_name("perlin"), r"name must be one of \[.*'gaussian'.*'kinect'.*'none'"),
    (lambda: noise_from_name("none", sigma_m=0.1), "has no parameter 'sigma_m'"),
    (lambda: GaussianNoise(sigma_m=-0.1), "sigma_m must be a finite number >= 0"),
    (lambda: GaussianNoise(sigma_m=math.nan), "sigma_m must be"),
    (lambda: NoNoise().apply(np.ones(3), 0), "depth must be a 2-D image"),
])
def test_noise_rejects_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()
