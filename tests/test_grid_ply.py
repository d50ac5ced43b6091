"""The sensor's fast paths (issue 18) give the bytes the plain ones gave.

``write_grid_ply`` (what a capture writes per frame) against a PLY file built here pixel by
pixel, and the whole pose -> PLY path of one classroom frame against the hashes the code before
issue 18's speed work (commit f450494) gave on this machine (MuJoCo 4.1.0).
"""

from __future__ import annotations

import hashlib
import struct

import numpy as np
import pytest

from kinect_model.mesh import organized_mesh, write_grid_ply
from kinect_model.ply import binary_ply_buffer, read_ply, write_ply
from kinect_model.spec import KINECT_V1, KinectSpec


def _reference_ply(depth: np.ndarray, spec: KinectSpec, max_jump_ratio: float,
                   order: str) -> bytes:
    """The grid mesh's binary PLY, one block and one triangle at a time (Python floats)."""
    height, width = depth.shape
    rays = spec.pixel_rays()
    triangles = []
    for y in range(height - 1):
        for x in range(width - 1):
            a, b, c, d = (y, x), (y, x + 1), (y + 1, x), (y + 1, x + 1)
            for tri in ((a, c, b), (b, c, d)):
                z = [float(depth[p]) for p in tri]
                if min(z) > 0 and max(z) - min(z) <= max_jump_ratio * min(z):
                    triangles.append(tri)
    used = sorted({p for tri in triangles for p in tri})        # row-major pixel order
    index = {p: i for i, p in enumerate(used)}
    encoding = "binary_little_endian" if order == "<" else "binary_big_endian"
    header = (f"ply\nformat {encoding} 1.0\nelement vertex {len(used)}\nproperty float x\n"
              f"property float y\nproperty float z\nelement face {len(triangles)}\n"
              "property list uchar int vertex_indices\nend_header\n").encode("ascii")
    body = b"".join(struct.pack(order + "fff", *(float(depth[p]) * rays[p][k] for k in range(3)))
                    for p in used)
    body += b"".join(struct.pack(order + "Biii", 3, *(index[p] for p in tri))
                     for tri in triangles)
    return header + body


def _depth_with_holes_and_edges(spec: KinectSpec, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    depth = rng.uniform(2.0, 2.06, (spec.height, spec.width)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.05] = 0.0                     # dropouts
    depth[10:40, 20:45] = 1.2                                       # a box: depth edges
    depth[:, :3] = 0.0                                              # a border
    return depth


# 130 rows: more than one band of the banded builder, and not a multiple of it
@pytest.mark.parametrize("order", ["<", ">"])
def test_write_grid_ply_gives_the_pixel_by_pixel_file(tmp_path, order):
    spec = KinectSpec().with_resolution(70, 130)
    depth = _depth_with_holes_and_edges(spec, 1)
    encoding = "binary_little_endian" if order == "<" else "binary_big_endian"
    path = tmp_path / "frame.ply"
    counts = write_grid_ply(path, depth, spec, max_jump_ratio=0.05, encoding=encoding)
    expected = _reference_ply(depth, spec, 0.05, order)
    assert path.read_bytes() == expected
    mesh = read_ply(path)
    assert counts == (mesh.n_vertices, mesh.n_faces)
    # the holes and the box's silhouette drop faces: fewer than 2 per block
    assert 0 < mesh.n_faces < 2 * 69 * 129


def test_organized_mesh_is_the_pixel_by_pixel_mesh_across_bands(tmp_path):
    spec = KinectSpec().with_resolution(70, 130)
    depth = _depth_with_holes_and_edges(spec, 2).astype(np.float64)
    depth[50, 7] = np.nan                                           # NaN = no reading
    path = tmp_path / "mesh.ply"
    vertices, faces = organized_mesh(depth, spec)
    assert vertices.dtype == np.float64 and faces.dtype == np.int64
    write_ply(path, vertices, faces)
    clean = np.nan_to_num(depth, nan=0.0)
    assert path.read_bytes() == _reference_ply(clean, spec, 0.05, "<")


def test_write_grid_ply_ascii_and_an_empty_frame(tmp_path):
    spec = KinectSpec().with_resolution(6, 5)
    depth = np.full((5, 6), 1.5, dtype=np.float32)
    counts = write_grid_ply(tmp_path / "a.ply", depth, spec, encoding="ascii")
    text = (tmp_path / "a.ply").read_text()
    assert counts == (30, 40) and "format ascii 1.0" in text and text.count("\n3 ") == 40
    counts = write_grid_ply(tmp_path / "e.ply", np.zeros((5, 6)), spec)
    assert counts == (0, 0)
    assert read_ply(tmp_path / "e.ply").n_faces == 0


@pytest.mark.parametrize("depth, match", [
    (np.full((5, 6), 1e39), "vertices must be finite"),               # beyond float32
    (-np.ones((5, 6)), "depth must be >= 0"),
    (np.ones((6, 5)), r"depth must have shape"),
])
def test_write_grid_ply_refuses_what_write_ply_refuses(tmp_path, depth, match):
    spec = KinectSpec().with_resolution(6, 5)
    with pytest.raises(ValueError, match=match):
        write_grid_ply(tmp_path / "x.ply", depth, spec)
    assert not (tmp_path / "x.ply").exists()


def test_binary_ply_buffer_refuses_bad_counts_and_ascii():
    with pytest.raises(ValueError, match="counts must be >= 0"):
        binary_ply_buffer(-1, 0)
    with pytest.raises(ValueError, match="encoding must be one of"):
        binary_ply_buffer(1, 0, encoding="ascii")


# The classroom's first pose, 640x480, kinect noise with default_rng(5): these hashes are what
# f450494's DepthRenderer, KinectNoise, organized_mesh and write_ply gave.
CLASSROOM_DEPTH_SHA256 = "67ac4b0e2c2af5b65e47f48b3983e5122bef3f62d3db05289feff247a5fd1fb1"
CLASSROOM_NORMALS_SHA256 = "fb8c9a97b7e5cb32337d08134a07f6b285cdeb83467dde8a6e98f992c1afd40a"
CLASSROOM_VISIBLE_SHA256 = "ac62edc56c76051600b9bbcbb9278df984006ece40fb054ee4f1d26556c00108"
CLASSROOM_KINECT_PLY_SHA256 = "ce59e4b3adebf936108fe55b8acda5d962f1cd622527810e11c8f6fe72d7e57c"


def _sha(data) -> str:
    return hashlib.sha256(data).hexdigest()


def test_a_classroom_frame_gives_the_bytes_of_the_code_before_the_speed_work(tmp_path):
    from kinect_model.noise import noise_from_name
    from scenes.builtin import get_scene
    from sim.render import DepthRenderer

    scene = get_scene("classroom")
    pose = scene.trajectory(None).poses[0]
    renderer = DepthRenderer(scene, KINECT_V1)
    depth, normals = renderer.render_with_normals(pose)
    visible = renderer.projector_visibility(pose, depth)
    assert _sha(depth.tobytes()) == CLASSROOM_DEPTH_SHA256
    assert _sha(normals.tobytes()) == CLASSROOM_NORMALS_SHA256
    assert _sha(visible.tobytes()) == CLASSROOM_VISIBLE_SHA256
    noisy = noise_from_name("kinect").apply(depth, np.random.default_rng(5), spec=KINECT_V1,
                                            normals=normals, projector_visible=visible)
    counts = write_grid_ply(tmp_path / "f.ply", noisy, KINECT_V1)
    assert counts == (249111, 494604)
    assert _sha((tmp_path / "f.ply").read_bytes()) == CLASSROOM_KINECT_PLY_SHA256
