"""Decimation (thesis 2.2) reaches its face count on meshes full of one-pixel holes."""

from __future__ import annotations

import numpy as np

from kinect_model.mesh import organized_mesh
from kinect_model.spec import KINECT_V1
from mapping.decimate import decimate


def test_a_wall_with_scattered_dropout_is_decimated_to_the_target():
    # a frontal wall 2 m away, 2 mm noise, 5 % of the pixels dropped one by one: one call of
    # the fast-quadric decimation stalls near 5000 faces here (kinect-v1-real frames: 24 000
    # for 6000), because it marks border vertices once per call
    spec = KINECT_V1.with_resolution(320, 240)
    rng = np.random.default_rng(1)
    depth = np.full((240, 320), 2.0) + rng.normal(0.0, 0.002, (240, 320))
    depth[rng.random((240, 320)) < 0.05] = 0.0
    vertices, faces = organized_mesh(depth, spec)
    assert len(faces) > 100_000
    reduced_vertices, reduced_faces = decimate(vertices, faces, 1500)
    assert 1400 <= len(reduced_faces) <= 1515
    np.testing.assert_allclose(-reduced_vertices[:, 2], 2.0, atol=0.01)   # still the wall


def test_a_mesh_reached_in_one_call_is_what_one_call_gives():
    # no holes: the first call reaches the target and no second call runs (the same faces as
    # every map made before the passes were added)
    spec = KINECT_V1.with_resolution(160, 120)
    rng = np.random.default_rng(2)
    depth = np.full((120, 160), 1.5) + rng.normal(0.0, 0.002, (120, 160))
    vertices, faces = organized_mesh(depth, spec)
    reduced_vertices, reduced_faces = decimate(vertices, faces, 2000)
    assert abs(len(reduced_faces) - 2000) <= 20

    import trimesh

    dithered = vertices + np.random.default_rng(0).normal(0.0, 1e-4, vertices.shape)
    once = trimesh.Trimesh(dithered, faces, process=False).simplify_quadric_decimation(
        face_count=2000)
    np.testing.assert_array_equal(reduced_faces, np.asarray(once.faces))
