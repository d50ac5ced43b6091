"""Property-based tests of the PLY reader (issue 10): 500 examples per property.

A valid mesh in any encoding round-trips; any corruption of a valid file gives a valid mesh or a
PlyFormatError, never another exception, a hang or a huge allocation.
"""

import resource
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kinect_model.errors import PlyFormatError
from kinect_model.ply import PlyMesh, read_ply, write_ply

ENCODINGS = ["ascii", "binary_little_endian", "binary_big_endian"]
EXAMPLES = settings(max_examples=500, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])

# float32 coordinates, as the files store them
coordinate = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, allow_infinity=False,
                       width=32)


@st.composite
def meshes(draw):
    n = draw(st.integers(min_value=1, max_value=30))
    vertices = np.array(draw(st.lists(st.tuples(coordinate, coordinate, coordinate),
                                      min_size=n, max_size=n)), dtype=np.float64)
    m = draw(st.integers(min_value=0, max_value=40))
    faces = np.array(draw(st.lists(st.tuples(*(st.integers(0, n - 1),) * 3),
                                   min_size=m, max_size=m)), dtype=np.int64).reshape(-1, 3)
    return vertices, faces


def check_mesh_is_valid(mesh: PlyMesh) -> None:
    assert mesh.vertices.ndim == 2 and mesh.vertices.shape[1] == 3
    assert np.all(np.isfinite(mesh.vertices))
    assert mesh.faces.ndim == 2 and mesh.faces.shape[1] == 3
    if mesh.faces.size:
        assert mesh.faces.min() >= 0 and mesh.faces.max() < len(mesh.vertices)


@EXAMPLES
@given(mesh=meshes(), encoding=st.sampled_from(ENCODINGS))
def test_valid_meshes_round_trip_in_every_encoding(tmp_path, mesh, encoding):
    vertices, faces = mesh
    path = tmp_path / f"mesh_{encoding}.ply"
    write_ply(path, vertices, faces, encoding=encoding)
    back = read_ply(path)
    np.testing.assert_array_equal(back.vertices, vertices.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(back.faces, faces)


@pytest.fixture(scope="module")
def valid_files(tmp_path_factory):
    """One small valid file per encoding, with duplicate vertices and a degenerate triangle."""
    folder = tmp_path_factory.mktemp("valid")
    vertices = np.array([[0, 0, -1], [1, 0, -1], [0, 1, -1], [1, 1, -1.5], [1, 1, -1.5]], float)
    faces = np.array([[0, 1, 2], [1, 3, 2], [3, 4, 4]])
    files = {}
    for encoding in ENCODINGS:
        path = folder / f"{encoding}.ply"
        write_ply(path, vertices, faces, encoding=encoding)
        files[encoding] = path.read_bytes()
    return files


def read_or_refuse(path) -> None:
    """The only two allowed outcomes: a valid mesh, or PlyFormatError naming the file."""
    try:
        mesh = read_ply(path)
    except PlyFormatError as exc:
        assert str(path) in str(exc)
        return
    check_mesh_is_valid(mesh)


@pytest.fixture(autouse=True, scope="module")
def bounded_memory():
    """A reader that allocates what a lying header asks for would hit this limit: 2 GiB more
    address space than the test process already has."""
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    with open("/proc/self/status") as status:
        vm_kib = next(int(line.split()[1]) for line in status if line.startswith("VmSize:"))
    limit = vm_kib * 1024 + (2 << 30)
    resource.setrlimit(resource.RLIMIT_AS, (min(limit, hard) if hard > 0 else limit, hard))
    yield
    resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


@EXAMPLES
@given(encoding=st.sampled_from(ENCODINGS), cut=st.floats(0.0, 1.0, exclude_max=True))
def test_truncation_at_any_byte(tmp_path, valid_files, encoding, cut):
    data = valid_files[encoding]
    path = tmp_path / "cut.ply"
    path.write_bytes(data[: int(cut * len(data))])
    read_or_refuse(path)


HEADER_WORDS = [b"ply", b"format", b"ascii", b"binary_little_endian", b"binary_big_endian",
                b"element", b"vertex", b"face", b"property", b"float", b"double", b"uchar",
                b"int", b"list", b"vertex_indices", b"end_header", b"x", b"y", b"z", b"1.0",
                b"comment", b"", b"-1", b"0", b"4294967295", b"99999999999"]


@EXAMPLES
@given(encoding=st.sampled_from(ENCODINGS), data=st.data())
def test_flipped_header_words(tmp_path, valid_files, encoding, data):
    raw = valid_files[encoding]
    end = raw.index(b"end_header") + len(b"end_header")
    words = raw[:end].split(b" ")
    index = data.draw(st.integers(0, len(words) - 1))
    replacement = data.draw(st.sampled_from(HEADER_WORDS))
    words[index] = replacement + (b"\n" if words[index].endswith(b"\n") else b"")
    path = tmp_path / "flipped.ply"
    path.write_bytes(b" ".join(words) + raw[end:])
    read_or_refuse(path)


@EXAMPLES
@given(encoding=st.sampled_from(ENCODINGS),
       element=st.sampled_from([b"vertex", b"face"]),
       count=st.one_of(st.integers(0, 20), st.integers(2**31 - 10, 2**31 + 10),
                       st.integers(10**12, 10**18)))
def test_huge_or_wrong_counts_are_refused_before_allocating(tmp_path, valid_files, encoding,
                                                            element, count):
    raw = valid_files[encoding]
    head, rest = raw.split(b"end_header", 1)
    lines = head.split(b"\n")
    lines = [b"element %s %d" % (element, count) if line.startswith(b"element " + element + b" ")
             else line for line in lines]
    path = tmp_path / "counts.ply"
    path.write_bytes(b"\n".join(lines) + b"end_header" + rest)
    read_or_refuse(path)


@EXAMPLES
@given(data=st.data())
def test_bad_values_in_binary_data(tmp_path, valid_files, data):
    """Overwrite one vertex coordinate or face index with NaN, inf or an out-of-range index."""
    raw = bytearray(valid_files["binary_little_endian"])
    start = raw.index(b"end_header\n") + len(b"end_header\n")
    n_vertices = 5
    if data.draw(st.booleans()):
        offset = start + 4 * data.draw(st.integers(0, 3 * n_vertices - 1))
        value = data.draw(st.sampled_from([float("nan"), float("inf"), -float("inf"), 1e39]))
        raw[offset:offset + 4] = struct.pack("<f", value) if abs(value) < 3.5e38 or value != value \
            else struct.pack("<I", 0x7F800000)
    else:
        face = data.draw(st.integers(0, 2))
        corner = data.draw(st.integers(0, 2))
        offset = start + 12 * n_vertices + face * 13 + 1 + 4 * corner
        raw[offset:offset + 4] = struct.pack("<i", data.draw(st.sampled_from(
            [-1, 5, 6, 2**31 - 1, -(2**31)])))
    path = tmp_path / "values.ply"
    path.write_bytes(bytes(raw))
    with pytest.raises(PlyFormatError, match=r"values\.ply"):
        read_ply(path)


@EXAMPLES
@given(encoding=st.sampled_from(ENCODINGS), data=st.data())
def test_random_byte_edits(tmp_path, valid_files, encoding, data):
    raw = bytearray(valid_files[encoding])
    for _ in range(data.draw(st.integers(1, 4))):
        position = data.draw(st.integers(0, len(raw) - 1))
        raw[position] = data.draw(st.integers(0, 255))
    path = tmp_path / "edited.ply"
    path.write_bytes(bytes(raw))
    read_or_refuse(path)


def test_zero_faces_is_a_point_cloud(tmp_path):
    path = tmp_path / "points.ply"
    write_ply(path, np.zeros((3, 3)), np.zeros((0, 3), dtype=int))
    mesh = read_ply(path)
    assert mesh.vertices.shape == (3, 3) and mesh.faces.shape == (0, 3)
