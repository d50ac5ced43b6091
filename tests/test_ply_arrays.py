"""read_ply_arrays: the zero-copy reader of the fast mode agrees with read_ply and refuses the
same bad files."""

import numpy as np
import pytest

from kinect_model.errors import PlyFormatError
from kinect_model.ply import read_ply, read_ply_arrays, write_ply

VERTICES = np.array([[0, 0, -1], [1, 0, -1], [0, 1, -1.5], [1, 1, -2]], dtype=float)
FACES = np.array([[0, 1, 2], [1, 3, 2]])


@pytest.mark.parametrize("encoding", ["binary_little_endian", "binary_big_endian", "ascii"])
def test_same_mesh_as_read_ply(tmp_path, encoding):
    path = tmp_path / "m.ply"
    write_ply(path, VERTICES, FACES, encoding=encoding)
    vertices, faces = read_ply_arrays(path)
    mesh = read_ply(path)
    assert vertices.dtype == np.float32 and vertices.shape == (4, 3)
    np.testing.assert_array_equal(vertices, mesh.vertices.astype(np.float32))
    np.testing.assert_array_equal(faces, mesh.faces)


def test_binary_little_endian_is_a_view_of_the_file(tmp_path):
    path = tmp_path / "m.ply"
    write_ply(path, VERTICES, FACES)
    vertices, faces = read_ply_arrays(path)
    assert not vertices.flags.writeable and not faces.flags.writeable  # frombuffer views
    assert faces.dtype == np.int32


def test_bad_index_and_nan_are_refused(tmp_path):
    path = tmp_path / "bad.ply"
    write_ply(path, VERTICES, FACES)
    data = bytearray(path.read_bytes())
    start = data.index(b"end_header\n") + len(b"end_header\n")
    index_at = start + 12 * 4 + 13 + 1          # second face, first corner
    data[index_at:index_at + 4] = (7).to_bytes(4, "little")
    path.write_bytes(bytes(data))
    with pytest.raises(PlyFormatError, match=r"bad\.ply: face index out of range: face 1"):
        read_ply_arrays(path)
    data[index_at:index_at + 4] = (1).to_bytes(4, "little")
    data[start:start + 4] = np.float32(np.nan).tobytes()
    path.write_bytes(bytes(data))
    with pytest.raises(PlyFormatError, match=r"bad\.ply: vertex 0 has a NaN"):
        read_ply_arrays(path)


def test_truncated_file_is_refused_by_the_general_reader(tmp_path):
    path = tmp_path / "cut.ply"
    write_ply(path, VERTICES, FACES)
    path.write_bytes(path.read_bytes()[:-5])
    with pytest.raises(PlyFormatError, match=r"cut\.ply: truncated"):
        read_ply_arrays(path)
