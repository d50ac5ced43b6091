"""The fusion mesh mode: one frame through a TSDF volume and marching cubes."""

from __future__ import annotations


import numpy as np
import pytest

from kinect_model.fusion import FusionParams, fusion_mesh
from kinect_model.mesh import face_normals
from kinect_model.spec import KINECT_V1

SMALL = FusionParams(voxels_per_metre=64, volume_voxels=(128, 96, 128), slab_voxels=16)


def test_wall_facing_the_sensor_is_recovered_exactly():
    vertices, faces = fusion_mesh(np.full((480, 640), 1.5), KINECT_V1, SMALL)
    np.testing.assert_allclose(vertices[:, 2], -1.5, atol=1e-6)
    np.testing.assert_allclose(face_normals(vertices, faces), [[0, 0, 1]] * len(faces),
                               atol=1e-6)
    # the wall is cut by the frustum and the volume, no further (no walls at the edges)
    half_width = min(1.5 * np.tan(np.radians(28.5)), 1.0)
    assert np.abs(vertices[:, 0]).max() == pytest.approx(half_width, abs=2 / 64)


def test_slanted_floor_across_slabs_is_one_surface():
    import trimesh

    rows = np.arange(480)[:, None] - KINECT_V1.cy
    depth = np.where(rows > 60, 0.64 * KINECT_V1.fy / np.maximum(rows, 1), 0.0) * np.ones(640)
    depth[depth > 2.2] = 0.0
    vertices, faces = fusion_mesh(depth, KINECT_V1, SMALL)
    assert np.abs(vertices[:, 1] + 0.64).max() < 0.5 / 64 + 1e-3   # the floor plane y = -0.64
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    assert len(mesh.split(only_watertight=False)) == 1              # slab seams are merged
    assert np.all(face_normals(vertices, faces)[:, 1] > 0.99)       # facing up, to the sensor
    assert -vertices[:, 2].min() == pytest.approx(2.2, abs=3 / 64)   # ends within 3 voxels


def test_empty_frame_and_bad_input():
    vertices, faces = fusion_mesh(np.zeros((480, 640)), KINECT_V1, SMALL)
    assert vertices.shape == (0, 3) and faces.shape == (0, 3)
    with pytest.raises(ValueError, match=r"depth must have shape \(spec.height, spec.width\)"):
        fusion_mesh(np.zeros((4, 4)), KINECT_V1, SMALL)
    with pytest.raises(ValueError, match="voxels_per_metre must be a number > 0"):
        FusionParams(voxels_per_metre=0)
    with pytest.raises(ValueError, match="volume_voxels must be 3 integers >= 2"):
        FusionParams(volume_voxels=(512, 384))
    assert FusionParams.from_dict(SMALL.to_dict()) == FusionParams(
        voxels_per_metre=64, volume_voxels=(128, 96, 128))


def test_defaults_are_kinect_fusion_explorers():
    params = FusionParams()
    assert params.voxels_per_metre == 256 and params.volume_voxels == (512, 384, 512)


def test_far_readings_outside_the_volume_leave_slabs_unobserved_not_an_error():
    # a wall at 1.2 m and a few far readings in the corner: the slabs between them see only
    # readings in front of them (classroom pose 6 did this and raised a zero-size minimum)
    depth = np.full((KINECT_V1.height, KINECT_V1.width), 1.2, dtype=np.float32)
    depth[:5, :5] = 3.0
    vertices, faces = fusion_mesh(depth, KINECT_V1)
    assert len(faces) > 1000
    np.testing.assert_allclose(np.median(vertices[:, 2]), -1.2, atol=0.005)  # the wall, -z fwd
