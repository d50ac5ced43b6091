"""PLY reading and writing: round trips, hand-written files of other writers, every corruption."""

from __future__ import annotations

import os
import re
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kinect_model.errors import PlyFormatError
from kinect_model.ply import PlyMesh, read_ply, write_ply

VERTICES = np.array([[0.0, 0.0, -1.0], [1.5, 0.0, -1.0], [1.5, 2.25, -1.0], [0.0, 2.25, -1.1],
                     [0.1, 0.2, -3.3]])
FACES = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 2]])

HEADER_END = b"element face 1\nproperty list uchar int vertex_indices\nend_header\n"


def _ascii(body: str, *, vertex_props: str = "property float x\nproperty float y\n"
           "property float z\n", n_vertices: int = 3, n_faces: int = 1,
           format_line: str = "format ascii 1.0") -> bytes:
    return (f"ply\n{format_line}\nelement vertex {n_vertices}\n{vertex_props}"
            f"element face {n_faces}\nproperty list uchar int vertex_indices\nend_header\n"
            f"{body}").encode()


GOOD_ASCII = "0 0 -1\n1 0 -1\n1 1 -1\n3 0 1 2\n"


def _write(tmp_path, data: bytes, name: str = "frame.ply"):
    path = tmp_path / name
    path.write_bytes(data)
    return path


# ------------------------------------------------------------------------------ round trips

@pytest.mark.parametrize("encoding", ["binary_little_endian", "binary_big_endian", "ascii"])
def test_round_trip(tmp_path, encoding):
    path = tmp_path / "mesh.ply"
    write_ply(path, VERTICES, FACES, encoding=encoding)
    mesh = read_ply(path)
    assert isinstance(mesh, PlyMesh)
    assert mesh.vertices.dtype == np.float64 and mesh.faces.dtype == np.int64
    # stored as 32-bit floats: exactly the float32 values come back
    np.testing.assert_array_equal(mesh.vertices, VERTICES.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(mesh.faces, FACES)


@pytest.mark.parametrize("encoding", ["binary_little_endian", "binary_big_endian", "ascii"])
def test_trimesh_reads_what_we_write_and_we_read_what_trimesh_writes(tmp_path, encoding):
    import trimesh

    ours = tmp_path / "ours.ply"
    write_ply(ours, VERTICES, FACES, encoding=encoding)
    loaded = trimesh.load(ours, file_type="ply", process=False, force="mesh")
    np.testing.assert_array_equal(loaded.vertices, VERTICES.astype(np.float32))
    np.testing.assert_array_equal(loaded.faces, FACES)
    # and back: trimesh's writer (its own header, doubles or floats) through our reader
    theirs = tmp_path / "theirs.ply"
    theirs.write_bytes(trimesh.exchange.ply.export_ply(
        trimesh.Trimesh(VERTICES, FACES, process=False),
        encoding="ascii" if encoding == "ascii" else "binary"))
    mesh = read_ply(theirs)
    np.testing.assert_allclose(mesh.vertices, VERTICES, atol=1e-6)
    np.testing.assert_array_equal(mesh.faces, FACES)


@pytest.mark.parametrize("encoding", ["binary_little_endian", "binary_big_endian", "ascii"])
def test_thesis_header_in_every_encoding(tmp_path, encoding):
    path = tmp_path / "mesh.ply"
    write_ply(path, VERTICES, FACES, encoding=encoding)
    header = path.read_bytes().split(b"end_header\n")[0].decode().splitlines()
    assert header[:2] == ["ply", f"format {encoding} 1.0"]
    assert header[2:] == ["element vertex 5", "property float x", "property float y",
                          "property float z", "element face 3",
                          "property list uchar int vertex_indices"]


def test_ascii_and_binary_read_identically(tmp_path):
    rng = np.random.default_rng(3)
    vertices = rng.uniform(-3.5, 3.5, (200, 3))
    faces = rng.integers(0, 200, (300, 3))
    write_ply(tmp_path / "a.ply", vertices, faces, encoding="ascii")
    write_ply(tmp_path / "b.ply", vertices, faces)
    a, b = read_ply(tmp_path / "a.ply"), read_ply(tmp_path / "b.ply")
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)


def test_header_is_the_thesis_header(tmp_path):
    path = tmp_path / "mesh.ply"
    write_ply(path, VERTICES, FACES)
    header = path.read_bytes().split(b"end_header\n")[0].decode()
    assert header.splitlines() == [
        "ply", "format binary_little_endian 1.0", "element vertex 5", "property float x",
        "property float y", "property float z", "element face 3",
        "property list uchar int vertex_indices"]
    assert path.stat().st_size == len(header) + len("end_header\n") + 5 * 12 + 3 * 13


def test_point_cloud_without_faces(tmp_path):
    write_ply(tmp_path / "cloud.ply", VERTICES, np.empty((0, 3), dtype=int))
    mesh = read_ply(tmp_path / "cloud.ply")
    assert mesh.faces.shape == (0, 3) and mesh.n_vertices == 5
    header_only_vertices = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n" \
        b"property float y\nproperty float z\nend_header\n1 2 3\n"
    mesh = read_ply(_write(tmp_path, header_only_vertices))
    np.testing.assert_array_equal(mesh.vertices, [[1, 2, 3]])
    assert mesh.faces.shape == (0, 3)


def test_write_is_atomic_and_replaces(tmp_path):
    path = tmp_path / "mesh.ply"
    path.write_bytes(b"old")
    write_ply(path, VERTICES, FACES)
    assert read_ply(path).n_faces == 3
    assert os.listdir(tmp_path) == ["mesh.ply"]  # no temporary file left behind
    with pytest.raises(ValueError, match="faces must index vertices"):
        write_ply(path, VERTICES, [[0, 1, 5]])
    assert read_ply(path).n_faces == 3 and os.listdir(tmp_path) == ["mesh.ply"]


@pytest.mark.parametrize("kwargs, match", [
    ({"vertices": np.zeros((3, 2))}, "vertices must have shape"),
    ({"vertices": [[np.nan, 0, 0]] * 3}, "vertices must be finite"),
    ({"faces": [[0, 1]]}, "faces must have shape"),
    ({"faces": [[0.0, 1.0, 2.0]]}, "faces must be an integer array"),
    ({"faces": [[0, 1, -1]]}, "faces must index vertices"),
    ({"encoding": "binary"}, "encoding must be one of"),
])
def test_write_rejects_bad_input(tmp_path, kwargs, match):
    args = {"vertices": VERTICES[:3], "faces": [[0, 1, 2]], **kwargs}
    with pytest.raises(ValueError, match=match):
        write_ply(tmp_path / "x.ply", args.pop("vertices"), args.pop("faces"), **args)


# ------------------------------------------------------------------- files of other writers

def test_hand_written_big_endian_with_extra_properties_and_elements(tmp_path):
    header = (b"ply\nformat binary_big_endian 1.0\ncomment made by hand\n"
              b"obj_info another writer\n"
              b"element vertex 3\n"
              b"property double z\nproperty uchar red\nproperty float x\nproperty short y\n"
              b"element face 2\n"
              b"property uchar flags\nproperty list uchar uint vertex_indices\n"
              b"property float quality\n"
              b"element edge 1\nproperty int vertex1\nproperty int vertex2\n"
              b"end_header\n")
    body = b"".join(struct.pack(">dBfh", z, 255, x, y)
                    for x, y, z in [(0.5, 1, -2.0), (1.5, -2, -2.25), (2.5, 3, -2.5)])
    body += struct.pack(">BB3If", 7, 3, 0, 1, 2, 0.25)
    body += struct.pack(">BB3If", 7, 3, 2, 1, 0, 0.5)
    body += struct.pack(">ii", 0, 1)
    mesh = read_ply(_write(tmp_path, header + body))
    np.testing.assert_array_equal(mesh.vertices, [[0.5, 1, -2.0], [1.5, -2, -2.25],
                                                  [2.5, 3, -2.5]])
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [2, 1, 0]])


def test_quad_face_is_fan_triangulated(tmp_path):
    data = _ascii("0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n", n_vertices=4)
    mesh = read_ply(_write(tmp_path, data))
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 2, 3]])


@pytest.mark.parametrize("encoding", ["ascii", "binary_little_endian"])
def test_mixed_polygons_keep_file_order(tmp_path, encoding):
    polygons = [[0, 1, 2], [0, 1, 2, 3, 4], [4, 3, 2], [1, 2, 3, 4]]
    vertices = [[i, i * i, -1] for i in range(5)]
    header = (f"ply\nformat {encoding} 1.0\nelement vertex 5\nproperty float x\n"
              "property float y\nproperty float z\nelement face 4\n"
              "property list uchar int vertex_indices\nend_header\n").encode()
    if encoding == "ascii":
        body = "".join(f"{x} {y} {z}\n" for x, y, z in vertices)
        body += "".join(f"{len(p)} {' '.join(map(str, p))}\n" for p in polygons)
        body = body.encode()
    else:
        body = b"".join(struct.pack("<3f", *v) for v in vertices)
        body += b"".join(struct.pack(f"<B{len(p)}i", len(p), *p) for p in polygons)
    mesh = read_ply(_write(tmp_path, header + body))
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 1, 2], [0, 2, 3], [0, 3, 4],
                                               [4, 3, 2], [1, 2, 3], [1, 3, 4]])
    np.testing.assert_array_equal(mesh.vertices, vertices)


def test_sized_type_names_and_crlf_header(tmp_path):
    data = (b"ply\r\nformat ascii 1.0\r\nelement vertex 3\r\nproperty int8 flag\r\n"
            b"property float64 x\r\nproperty float32 y\r\nproperty uint16 z\r\n"
            b"element face 1\r\nproperty list uint8 int32 vertex_index\r\nend_header\r\n"
            b"-1 0.125 0 4\r\n1 1 0 5\r\n0 1 1 6\r\n3 2 1 0\r\n")
    mesh = read_ply(_write(tmp_path, data))
    np.testing.assert_array_equal(mesh.vertices, [[0.125, 0, 4], [1, 0, 5], [1, 1, 6]])
    np.testing.assert_array_equal(mesh.faces, [[2, 1, 0]])


# ------------------------------------------------------------------------------ corruption

def _binary_mesh(**patch) -> bytes:
    header = (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
              b"property float y\nproperty float z\n" + HEADER_END)
    vertices = patch.get("vertices", [[0, 0, -1], [1, 0, -1], [1, 1, -1]])
    face = patch.get("face", [0, 1, 2])
    body = b"".join(struct.pack("<3f", *v) for v in vertices)
    body += struct.pack(f"<{patch.get('count_code', 'B')}{len(face)}i",
                        patch.get("count", len(face)), *face)
    return header + body


def _with_signalling_nan() -> bytes:
    data = _binary_mesh()
    start = data.index(b"end_header\n") + len(b"end_header\n")
    return data[:start] + b"\x01\x00\xa0\x7f" + data[start + 4:]  # x of vertex 0


CORRUPT = {
    "empty file": (b"", "bad magic"),
    "bad magic": (b"plx\nformat ascii 1.0\n", "bad magic"),
    "unknown format": (_ascii(GOOD_ASCII, format_line="format binary_middle_endian 1.0"),
                       "unknown format"),
    "no format line": (_ascii(GOOD_ASCII).replace(b"format ascii 1.0\n", b""),
                       "unknown format"),
    "bad version": (_ascii(GOOD_ASCII, format_line="format ascii 2.0"), "unsupported PLY"),
    "missing z": (_ascii("0 0\n1 0\n1 1\n3 0 1 2\n", vertex_props="property float x\n"
                         "property float y\n"), "missing property z"),
    "unknown type": (_ascii(GOOD_ASCII, vertex_props="property float x\nproperty float y\n"
                            "property float128 z\n"), "unknown property type 'float128'"),
    "no end_header": (b"ply\nformat ascii 1.0\nelement vertex 3\n", "truncated header"),
    "non-ascii header": (b"ply\nformat ascii 1.0\ncomment \xff\xfe\nend_header\n",
                         "not ASCII"),
    "unknown keyword": (_ascii(GOOD_ASCII).replace(b"end_header", b"end_headr\nend_header"),
                        "unknown keyword 'end_headr'"),
    "property before element": (b"ply\nformat ascii 1.0\nproperty float x\nend_header\n",
                                "before any 'element'"),
    "negative count": (_ascii(GOOD_ASCII, n_vertices=-3), "non-negative integer"),
    "no vertex_indices": (_ascii(GOOD_ASCII).replace(b"vertex_indices", b"corners"),
                          "no 'vertex_indices'"),
    "float list count": (_ascii(GOOD_ASCII).replace(b"list uchar", b"list float"),
                         "integer type"),
    "truncated binary": (_binary_mesh()[:-3], "truncated data"),
    "truncated ascii": (_ascii("0 0 -1\n1 0 -1\n1 1\n"), "truncated data"),
    "binary data left over": (_binary_mesh() + b"\0" * 12, "counts do not match"),
    "ascii values left over": (_ascii(GOOD_ASCII + "3 0 1 2\n"), "counts do not match"),
    "face index out of range": (_binary_mesh(face=[0, 1, 3]), "face index out of range"),
    "negative face index": (_ascii("0 0 -1\n1 0 -1\n1 1 -1\n3 0 -1 2\n"),
                            "face index out of range"),
    "NaN coordinate": (_binary_mesh(vertices=[[0, 0, -1], [1, np.nan, -1], [1, 1, -1]]),
                       "vertex 1 has a NaN"),
    "signalling NaN coordinate": (_with_signalling_nan(), "vertex 0 has a NaN"),
    "inf coordinate ascii": (_ascii("0 0 -1\n1 0 inf\n1 1 -1\n3 0 1 2\n"), "NaN or infinite"),
    "float32 overflow": (_ascii("0 0 -1\n1 0 1e99\n1 1 -1\n3 0 1 2\n"), "NaN or infinite"),
    "not a number": (_ascii("0 0 -1\n1 zero -1\n1 1 -1\n3 0 1 2\n"), "'zero' is not a valid"),
    "index not an integer": (_ascii("0 0 -1\n1 0 -1\n1 1 -1\n3 0 1.5 2\n"),
                             "'1.5' is not a valid int32"),
    "index out of type range": (_ascii("0 0 -1\n1 0 -1\n1 1 -1\n3 0 1 9999999999\n"),
                                "out of range for int32"),
    "two-vertex face": (_ascii("0 0 -1\n1 0 -1\n1 1 -1\n2 0 1\n"), "needs at least 3"),
    "negative list length": (_binary_mesh(count_code="b", count=-3, face=[0, 1, 2])
                             .replace(b"list uchar", b"list char"), "negative list length"),
    "huge binary count": (_binary_mesh().replace(b"vertex 3", b"vertex 4000000000000"),
                          "truncated data: the header declares 4000000000000 vertex"),
    "huge ascii count": (_ascii(GOOD_ASCII, n_faces=10**15), "needs at least"),
}


@pytest.mark.parametrize("case", sorted(CORRUPT))
def test_corrupt_file_raises_ply_format_error(tmp_path, case):
    data, match = CORRUPT[case]
    path = _write(tmp_path, data)
    with pytest.raises(PlyFormatError, match=re.escape(match)) as info:
        read_ply(path)
    assert str(info.value).startswith(f"{path}: ")


def test_missing_file_is_an_os_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_ply(tmp_path / "missing.ply")


@pytest.fixture(scope="module")
def small_files(tmp_path_factory):
    directory = tmp_path_factory.mktemp("small")
    files = {}
    for encoding in ("ascii", "binary_little_endian", "binary_big_endian"):
        write_ply(directory / "m.ply", VERTICES, FACES, encoding=encoding)
        files[encoding] = (directory / "m.ply").read_bytes()
    return directory, files


def test_every_truncation_is_a_ply_format_error(small_files):
    directory, files = small_files
    path = directory / "cut.ply"
    for encoding, data in files.items():
        for end in range(len(data)):
            path.write_bytes(data[:end])
            if encoding == "ascii" and len(data[:end].split()) == len(data.split()):
                continue  # cut in the last number or its trailing newline: still valid ASCII
            with pytest.raises(PlyFormatError):
                read_ply(path)


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(encoding=st.sampled_from(["ascii", "binary_little_endian", "binary_big_endian"]),
       edits=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), min_size=1,
                      max_size=4))
def test_corrupted_bytes_read_or_raise_ply_format_error(small_files, encoding, edits):
    directory, files = small_files
    data = bytearray(files[encoding])
    for position, value in edits:
        data[position % len(data)] = value
    path = directory / "fuzz.ply"
    path.write_bytes(bytes(data))
    try:
        mesh = read_ply(path)
    except PlyFormatError as error:
        assert str(error).startswith(f"{path}: ")
    else:  # whatever was read is a valid mesh
        assert np.all(np.isfinite(mesh.vertices))
        assert mesh.faces.size == 0 or (0 <= mesh.faces.min()
                                        and mesh.faces.max() < mesh.n_vertices)
