"""Read and write triangle meshes as PLY files (thesis 1.3.4).

A frame of the capture folder is one PLY mesh in the Kinect camera frame (metres). The writer
produces exactly the header the thesis shows (``float x, y, z`` vertices and
``list uchar int vertex_indices`` faces). The reader accepts what other tools write as well:
ASCII and both binary byte orders, vertex properties in any order and of any PLY type, extra
properties and extra elements (skipped), and polygon faces (fan-triangulated).

Every way a file can be malformed raises :class:`~kinect_model.errors.PlyFormatError` with a
message ``"<path>: <what is wrong>"``; a header whose counts need more bytes than the file holds
is refused before any array is allocated. A file that cannot be opened at all raises the usual
``OSError``.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from kinect_model.atomic import write_bytes_atomic
from kinect_model.errors import PlyFormatError

__all__ = ["PlyMesh", "PlyEncoding", "binary_ply_buffer", "read_ply", "read_ply_arrays",
           "write_ply", "write_ply_payload", "PLY_FILE_MODE"]

#: Permission bits of every PLY file floorbench writes (a capture is meant to be shared).
PLY_FILE_MODE = 0o644

PlyEncoding = Literal["binary_little_endian", "binary_big_endian", "ascii"]
_ENCODINGS = ("binary_little_endian", "binary_big_endian", "ascii")
_BYTE_ORDER = {"binary_little_endian": "<", "binary_big_endian": ">"}

#: PLY scalar type names (the classic ones and the sized aliases) -> numpy type codes.
_SCALAR_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
#: Names under which writers store a face's vertex list.
_FACE_LIST_NAMES = ("vertex_indices", "vertex_index")
#: The header is text; anything longer than this is not a PLY header.
_MAX_HEADER_BYTES = 1 << 20


@dataclass(frozen=True, eq=False)
class PlyMesh:
    """A triangle mesh read from a PLY file.

    Parameters
    ----------
    vertices : (n, 3) float64
        Vertex coordinates, in the file's units (metres, Kinect camera frame for a frame).
    faces : (m, 3) int64
        Vertex indices of each triangle, in ``[0, n)``.
    """

    vertices: np.ndarray
    faces: np.ndarray = field(default_factory=lambda: np.empty((0, 3), dtype=np.int64))

    def __post_init__(self) -> None:
        vertices = np.asarray(self.vertices, dtype=np.float64)
        faces = np.asarray(self.faces, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise ValueError(f"vertices must have shape (n, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"faces must have shape (m, 3), got {faces.shape}")
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "faces", faces)

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])


# --------------------------------------------------------------------------------------------
# Writing


def write_ply(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, *,
              encoding: PlyEncoding = "binary_little_endian",
              comments: tuple[str, ...] | list[str] = (), writer=None) -> None:
    """Write a triangle mesh as a PLY file, atomically.

    The data go to a temporary file in the same directory, which then replaces ``path``, so a
    reader never sees a half-written file; or, with ``writer``, to the folder being built that
    the writer fills (the same bytes).

    Parameters
    ----------
    path : str or os.PathLike
        Destination file; its directory must exist.
    vertices : (n, 3) float
        Vertex coordinates, stored as 32-bit floats (``property float x``, ``y``, ``z``).
    faces : (m, 3) int
        Triangles as vertex indices in ``[0, n)``, stored as ``property list uchar int
        vertex_indices``. An empty array writes a point cloud with ``element face 0``.
    encoding : {"binary_little_endian", "binary_big_endian", "ascii"}
    comments : sequence of str
        Extra ``comment`` lines for the header (single-line text).
    writer : kinect_model.atomic.FolderWriter, optional
        Hand the file to this background writer of a folder being built (``path`` inside it;
        :func:`kinect_model.atomic.building_dir` swaps the folder in whole, so the file needs no
        temporary of its own); the writer syncs it before the swap.
    """
    if encoding not in _ENCODINGS:
        raise ValueError(f"encoding must be one of {_ENCODINGS}, got {encoding!r}")
    vertices = np.asarray(vertices, dtype=np.float64)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must have shape (n, 3), got {vertices.shape}")
    vertices32 = vertices.astype(np.float32)
    if not np.all(np.isfinite(vertices32)):
        raise ValueError("vertices must be finite (and fit a 32-bit float)")
    faces = np.asarray(faces)
    if faces.size == 0:
        faces = np.empty((0, 3), dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must have shape (m, 3), got {faces.shape}")
    if faces.dtype.kind not in "iu":
        raise ValueError(f"faces must be an integer array, got dtype {faces.dtype}")
    n = vertices.shape[0]
    if faces.size and (faces.min() < 0 or faces.max() >= n):
        raise ValueError(f"faces must index vertices in [0, {n}), got indices in "
                         f"[{faces.min()}, {faces.max()}]")
    if n > np.iinfo(np.int32).max:
        raise ValueError(f"vertices: at most 2**31 - 1 vertices fit the 'int' index, got {n}")
    _check_comments(comments)

    if encoding == "ascii":
        header = _header_bytes(encoding, n, faces.shape[0], comments)
        # %.9g keeps every bit of a float32, so ASCII and binary files read back identically.
        body = (("%.9g %.9g %.9g\n" * n) % tuple(vertices32.astype(np.float64).ravel().tolist())
                + ("3 %d %d %d\n" * faces.shape[0]) % tuple(faces.ravel().tolist()))
        payload = header + body.encode("ascii")
    else:
        payload, vertex_view, face_view = binary_ply_buffer(n, faces.shape[0], encoding=encoding,
                                                            comments=comments)
        vertex_view[...] = vertices32
        face_view[...] = faces
    if writer is not None:
        writer.write(path, payload, mode=PLY_FILE_MODE)
    else:
        write_ply_payload(path, payload)


def binary_ply_buffer(n_vertices: int, n_faces: int, *,
                      encoding: PlyEncoding = "binary_little_endian",
                      comments: tuple[str, ...] | list[str] = ()
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A binary PLY file in memory, header written, for a writer that fills its records in place.

    The layout is :func:`write_ply`'s: the header, ``n_vertices`` records of 3 x float32, then
    ``n_faces`` records of (uchar 3, 3 x int32), in the encoding's byte order. Filling the two
    views and passing ``payload`` to :func:`write_ply_payload` writes the bytes
    :func:`write_ply` writes for the same mesh, without its intermediate copies
    (:func:`kinect_model.mesh.write_grid_ply` uses this).

    Parameters
    ----------
    n_vertices, n_faces : int, >= 0
    encoding : {"binary_little_endian", "binary_big_endian"}
    comments : sequence of str
        Extra single-line ``comment`` lines for the header.

    Returns
    -------
    payload : (bytes,) uint8
        The whole file; the records are uninitialised until filled.
    vertices : (n_vertices, 3) float32 view of ``payload`` (the encoding's byte order)
        Assigning float64 values rounds them to float32, as :func:`write_ply` does.
    faces : (n_faces, 3) int32 view of ``payload`` (the encoding's byte order)
        The vertex indices; each record's count byte is already 3.
    """
    if encoding not in _BYTE_ORDER:
        raise ValueError(f"encoding must be one of {tuple(_BYTE_ORDER)}, got {encoding!r}")
    n_vertices, n_faces = int(n_vertices), int(n_faces)
    if n_vertices < 0 or n_faces < 0:
        raise ValueError(f"counts must be >= 0, got {n_vertices} vertices, {n_faces} faces")
    if n_vertices > np.iinfo(np.int32).max:
        raise ValueError(f"vertices: at most 2**31 - 1 vertices fit the 'int' index, got "
                         f"{n_vertices}")
    _check_comments(comments)
    header = _header_bytes(encoding, n_vertices, n_faces, comments)
    # one buffer: header, vertex records (3 x float32), face records (uchar 3, 3 x int32)
    order = _BYTE_ORDER[encoding]
    start = len(header)
    end = start + 12 * n_vertices
    payload = np.empty(end + 13 * n_faces, dtype=np.uint8)
    payload[:start] = np.frombuffer(header, dtype=np.uint8)
    vertices = payload[start:end].view(order + "f4").reshape(n_vertices, 3)
    records = payload[end:].view([("n", "u1"), ("v", order + "i4", (3,))])
    records["n"] = 3
    return payload, vertices, records["v"]


def write_ply_payload(path: str | os.PathLike, payload) -> None:
    """Write a whole PLY file's bytes (from :func:`binary_ply_buffer`) atomically, as
    :func:`write_ply` does: through a temporary file in the same directory, flushed to disk,
    then renamed over ``path``; mode 0o644 (a capture is meant to be shared)."""
    write_bytes_atomic(path, payload, mode=PLY_FILE_MODE)


def _check_comments(comments) -> None:
    for comment in comments:
        if "\n" in comment or "\r" in comment:
            raise ValueError(f"comments must be single lines, got {comment!r}")


def _header_bytes(encoding: str, n_vertices: int, n_faces: int, comments) -> bytes:
    """The header :func:`write_ply` writes (the thesis's properties), ASCII bytes."""
    lines = ["ply", f"format {encoding} 1.0"]
    lines += [f"comment {c}" for c in comments]
    lines += [f"element vertex {n_vertices}", "property float x", "property float y",
              "property float z", f"element face {n_faces}",
              "property list uchar int vertex_indices", "end_header"]
    return ("\n".join(lines) + "\n").encode("ascii")


# --------------------------------------------------------------------------------------------
# Header


@dataclass(frozen=True)
class _Property:
    name: str
    type_code: str                 # numpy code of the value ("f4"), of the items for a list
    count_code: str | None = None  # numpy code of a list's length, None for a scalar

    @property
    def is_list(self) -> bool:
        return self.count_code is not None


@dataclass
class _Element:
    name: str
    count: int
    properties: list[_Property]


@dataclass(frozen=True)
class _Header:
    encoding: str
    elements: tuple[_Element, ...]
    data_offset: int  # bytes from the start of the file to the first data byte


def _fail(path: str, message: str) -> PlyFormatError:
    return PlyFormatError(f"{path}: {message}")


def _type_code(path: str, line_no: int, name: str) -> str:
    try:
        return _SCALAR_TYPES[name]
    except KeyError:
        raise _fail(path, f"header line {line_no}: unknown property type {name!r} (known: "
                          f"{', '.join(_SCALAR_TYPES)})") from None


def _read_header(handle, path: str) -> _Header:
    magic = handle.readline(16)
    if magic.strip() != b"ply":
        raise _fail(path, f"bad magic: a PLY file starts with the line 'ply', got {magic!r}")
    consumed = len(magic)
    encoding: str | None = None
    elements: list[_Element] = []
    line_no = 1
    while True:
        raw = handle.readline(_MAX_HEADER_BYTES)
        consumed += len(raw)
        line_no += 1
        if not raw:
            raise _fail(path, "truncated header: the file ends before 'end_header'")
        if consumed > _MAX_HEADER_BYTES:
            raise _fail(path, f"no 'end_header' within the first {_MAX_HEADER_BYTES} bytes")
        try:
            words = raw.decode("ascii").split()
        except UnicodeDecodeError:
            raise _fail(path, f"header line {line_no} is not ASCII text") from None
        if not words or words[0] in ("comment", "obj_info"):
            continue
        keyword = words[0]
        if keyword == "end_header":
            break
        if keyword == "format":
            if encoding is not None:
                raise _fail(path, f"header line {line_no}: a second 'format' line")
            if len(words) != 3 or words[1] not in _ENCODINGS:
                raise _fail(path, f"unknown format {' '.join(words[1:])!r} on header line "
                                  f"{line_no} (known: {', '.join(_ENCODINGS)})")
            if words[2] not in ("1.0", "1"):
                raise _fail(path, f"unsupported PLY version {words[2]!r} (only 1.0 is known)")
            encoding = words[1]
        elif keyword == "element":
            if len(words) != 3:
                raise _fail(path, f"header line {line_no}: expected 'element <name> <count>'")
            try:
                count = int(words[2])
            except ValueError:
                count = -1
            if count < 0:
                raise _fail(path, f"header line {line_no}: element count must be a "
                                  f"non-negative integer, got {words[2]!r}")
            if any(e.name == words[1] for e in elements):
                raise _fail(path, f"header line {line_no}: element {words[1]!r} is declared "
                                  "twice")
            elements.append(_Element(words[1], count, []))
        elif keyword == "property":
            if not elements:
                raise _fail(path, f"header line {line_no}: 'property' before any 'element'")
            element = elements[-1]
            if len(words) == 5 and words[1] == "list":
                prop = _Property(words[4], _type_code(path, line_no, words[3]),
                                 _type_code(path, line_no, words[2]))
                if prop.count_code[0] == "f":
                    raise _fail(path, f"header line {line_no}: a list length must have an "
                                      f"integer type, got {words[2]!r}")
            elif len(words) == 3 and words[1] != "list":
                prop = _Property(words[2], _type_code(path, line_no, words[1]))
            else:
                raise _fail(path, f"header line {line_no}: expected 'property <type> <name>' "
                                  "or 'property list <count type> <item type> <name>'")
            if any(p.name == prop.name for p in element.properties):
                raise _fail(path, f"header line {line_no}: property {prop.name!r} of element "
                                  f"{element.name!r} is declared twice")
            element.properties.append(prop)
        else:
            raise _fail(path, f"header line {line_no}: unknown keyword {keyword!r}")
    if encoding is None:
        raise _fail(path, "unknown format: the header has no 'format' line")
    return _Header(encoding, tuple(elements), consumed)


def _check_layout(header: _Header, path: str) -> None:
    """The vertex element has scalar x, y, z; the face element has an integer vertex list."""
    by_name = {e.name: e for e in header.elements}
    vertex = by_name.get("vertex")
    if vertex is None:
        raise _fail(path, "the header has no 'vertex' element")
    props = {p.name: p for p in vertex.properties}
    missing = [axis for axis in "xyz" if axis not in props]
    if missing:
        raise _fail(path, f"the vertex element is missing property {'/'.join(missing)} "
                          "(need x, y and z)")
    for axis in "xyz":
        if props[axis].is_list:
            raise _fail(path, f"vertex property {axis!r} is a list, expected a scalar")
    face = by_name.get("face")
    if face is not None:
        lst = _face_list(face)
        if lst is None:
            raise _fail(path, "the face element has no 'vertex_indices' list property")
        if lst.type_code[0] == "f":
            raise _fail(path, "face vertex indices must have an integer type")


def _face_list(face: _Element) -> _Property | None:
    for prop in face.properties:
        if prop.is_list and prop.name in _FACE_LIST_NAMES:
            return prop
    return None


def _min_data_bytes(header: _Header) -> int:
    """The fewest data bytes that can hold every element the header declares."""
    total = 0
    for element in header.elements:
        if header.encoding == "ascii":
            # each value is at least one character plus one separator; a face list may be
            # short (the parser then names the face), so only its count is assumed
            tokens = len(element.properties)
            total += 2 * tokens * element.count
        else:
            record = 0
            for p in element.properties:
                if p.is_list:  # its items may be fewer than 3: the parser names such a face
                    record += np.dtype(p.count_code).itemsize
                else:
                    record += np.dtype(p.type_code).itemsize
            total += record * element.count
    if header.encoding == "ascii" and total:
        total -= 1  # the last value needs no separator
    return total


# --------------------------------------------------------------------------------------------
# Data
#
# Each element parser returns its scalar columns {name: (count,) array} and its lists
# {name: (lengths (count,) int64, items (sum of lengths,) array)}.


def _parse_binary_element(buf: bytes, pos: int, element: _Element, order: str,
                          path: str) -> tuple[int, tuple[dict, dict]]:
    lists = [p for p in element.properties if p.is_list]
    if element.count == 0 or not element.properties:
        return pos, _empty_columns(element)
    if not lists:
        dtype = np.dtype([(f"f{i}", order + p.type_code) for i, p in enumerate(element.properties)])
        end = pos + dtype.itemsize * element.count
        if end > len(buf):
            raise _truncated(path, element)
        records = np.frombuffer(buf, dtype, element.count, pos)
        scalars = {p.name: records[f"f{i}"] for i, p in enumerate(element.properties)}
        return end, (scalars, {})
    if len(lists) == 1:
        fast = _parse_binary_constant_list(buf, pos, element, order)
        if fast is not None:
            return fast
    return _parse_binary_element_slow(buf, pos, element, order, path)


def _parse_binary_constant_list(buf: bytes, pos: int, element: _Element, order: str):
    """Fast path: one list whose length is the same in every record (e.g. all triangles).

    The length is read from the first record and the whole element viewed with one structured
    dtype; the guess is right exactly when every record's length field then equals it, because
    records are laid out back to back.
    """
    fields, offset = [], 0
    for i, p in enumerate(element.properties):
        if p.is_list:
            count_dtype = np.dtype(order + p.count_code)
            if pos + offset + count_dtype.itemsize > len(buf):
                return None
            length = int(np.frombuffer(buf, count_dtype, 1, pos + offset)[0])
            if length < 0:
                return None
            fields.append(("n", count_dtype))
            if length:
                fields.append(("items", order + p.type_code, (length,)))
            offset += count_dtype.itemsize + length * np.dtype(p.type_code).itemsize
        else:
            fields.append((f"f{i}", order + p.type_code))
            offset += np.dtype(p.type_code).itemsize
    dtype = np.dtype(fields)
    end = pos + dtype.itemsize * element.count
    if end > len(buf):
        return None
    records = np.frombuffer(buf, dtype, element.count, pos)
    if not np.all(records["n"] == length):
        return None
    scalars, lists = {}, {}
    for i, p in enumerate(element.properties):
        if p.is_list:
            items = records["items"].reshape(-1) if length else np.empty(0, p.type_code)
            lists[p.name] = (np.full(element.count, length, dtype=np.int64), items)
        else:
            scalars[p.name] = records[f"f{i}"]
    return end, (scalars, lists)


def _parse_binary_element_slow(buf: bytes, pos: int, element: _Element, order: str,
                               path: str) -> tuple[int, tuple[dict, dict]]:
    """Any layout: walk the records to find where each value is, then gather vectorised."""
    size = len(buf)
    n = element.count
    scalar_at = {p.name: np.empty(n, dtype=np.int64) for p in element.properties if not p.is_list}
    list_at = {p.name: (np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64))
               for p in element.properties if p.is_list}
    layout = []
    for p in element.properties:
        if p.is_list:
            count_struct = struct.Struct(order + np.dtype(p.count_code).char)
            layout.append((p.name, count_struct, np.dtype(p.type_code).itemsize))
        else:
            layout.append((p.name, None, np.dtype(p.type_code).itemsize))
    for r in range(n):
        for name, count_struct, itemsize in layout:
            if count_struct is None:
                scalar_at[name][r] = pos
                pos += itemsize
                continue
            if pos + count_struct.size > size:
                raise _truncated(path, element)
            (length,) = count_struct.unpack_from(buf, pos)
            if length < 0:
                raise _fail(path, f"element {element.name!r} record {r}: negative list length "
                                  f"{length}")
            starts, lengths = list_at[name]
            starts[r] = pos + count_struct.size
            lengths[r] = length
            pos += count_struct.size + length * itemsize
        if pos > size:
            raise _truncated(path, element)
    raw = np.frombuffer(buf, dtype=np.uint8)
    props = {p.name: p for p in element.properties}
    scalars = {name: _gather(raw, at, order + props[name].type_code)
               for name, at in scalar_at.items()}
    lists = {}
    for name, (starts, lengths) in list_at.items():
        dtype = np.dtype(order + props[name].type_code)
        first = np.cumsum(lengths) - lengths
        k = np.arange(int(lengths.sum()), dtype=np.int64) - np.repeat(first, lengths)
        lists[name] = (lengths, _gather(raw, np.repeat(starts, lengths) + k * dtype.itemsize,
                                        dtype))
    return pos, (scalars, lists)


def _gather(raw: np.ndarray, offsets: np.ndarray, dtype) -> np.ndarray:
    """Values of ``dtype`` starting at the byte ``offsets`` of ``raw`` (any alignment)."""
    dtype = np.dtype(dtype)
    index = offsets[:, None] + np.arange(dtype.itemsize, dtype=np.int64)
    return np.ascontiguousarray(raw[index]).view(dtype).reshape(-1)


def _parse_ascii_element(tokens: np.ndarray, pos: int, element: _Element,
                         path: str) -> tuple[int, tuple[dict, dict]]:
    n = element.count
    if n == 0 or not element.properties:
        return pos, _empty_columns(element)
    lists = [p for p in element.properties if p.is_list]
    if not lists:
        width = len(element.properties)
        if pos + width * n > len(tokens):
            raise _truncated(path, element)
        table = tokens[pos:pos + width * n].reshape(n, width)
        scalars = {p.name: _ascii_values(table[:, i], p.type_code, path, element)
                   for i, p in enumerate(element.properties)}
        return pos + width * n, (scalars, {})
    if len(lists) == 1:
        fast = _parse_ascii_constant_list(tokens, pos, element, path)
        if fast is not None:
            return fast
    return _parse_ascii_element_slow(tokens, pos, element, path)


def _parse_ascii_constant_list(tokens: np.ndarray, pos: int, element: _Element, path: str):
    """Fast path for one list of the same length in every record (see the binary one)."""
    n = element.count
    k = next(i for i, p in enumerate(element.properties) if p.is_list)
    length = _ascii_ints_or_none(tokens[pos + k:pos + k + 1])
    if length is None or length[0] < 0:
        return None
    length = int(length[0])
    width = len(element.properties) + length
    if pos + width * n > len(tokens):
        return None
    table = tokens[pos:pos + width * n].reshape(n, width)
    lengths = _ascii_ints_or_none(table[:, k])
    if lengths is None or not np.all(lengths == length):
        return None
    # every record's length equals the guess, so the columns are aligned: parse for real
    scalars, lists = {}, {}
    for i, p in enumerate(element.properties):
        if p.is_list:
            items = table[:, k + 1:k + 1 + length].reshape(-1)
            lists[p.name] = (lengths, _ascii_values(items, p.type_code, path, element))
        else:
            column = i if i < k else i + length
            scalars[p.name] = _ascii_values(table[:, column], p.type_code, path, element)
    return pos + width * n, (scalars, lists)


def _ascii_ints_or_none(tokens: np.ndarray) -> np.ndarray | None:
    if tokens.size == 0:
        return None
    try:
        return tokens.astype(np.int64)
    except (ValueError, OverflowError):
        return None


def _parse_ascii_element_slow(tokens: np.ndarray, pos: int, element: _Element,
                              path: str) -> tuple[int, tuple[dict, dict]]:
    n = element.count
    scalar_at = {p.name: np.empty(n, dtype=np.int64) for p in element.properties if not p.is_list}
    list_at = {p.name: (np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64))
               for p in element.properties if p.is_list}
    total = len(tokens)
    for r in range(n):
        for p in element.properties:
            if pos >= total:
                raise _truncated(path, element)
            if not p.is_list:
                scalar_at[p.name][r] = pos
                pos += 1
                continue
            try:
                length = int(tokens[pos])
            except ValueError:
                raise _fail(path, f"element {element.name!r} record {r}: list length "
                                  f"{tokens[pos].decode(errors='replace')!r} is not an "
                                  "integer") from None
            if length < 0:
                raise _fail(path, f"element {element.name!r} record {r}: negative list length "
                                  f"{length}")
            starts, lengths = list_at[p.name]
            starts[r], lengths[r] = pos + 1, length
            pos += 1 + length
    if pos > total:
        raise _truncated(path, element)
    props = {p.name: p for p in element.properties}
    scalars = {name: _ascii_values(tokens[at], props[name].type_code, path, element)
               for name, at in scalar_at.items()}
    lists = {}
    for name, (starts, lengths) in list_at.items():
        first = np.cumsum(lengths) - lengths
        k = np.arange(int(lengths.sum()), dtype=np.int64) - np.repeat(first, lengths)
        lists[name] = (lengths, _ascii_values(tokens[np.repeat(starts, lengths) + k],
                                              props[name].type_code, path, element))
    return pos, (scalars, lists)


def _ascii_values(tokens: np.ndarray, type_code: str, path: str, element: _Element) -> np.ndarray:
    """Parse ASCII tokens as numbers of the declared type (float -> float32, like binary)."""
    dtype = np.dtype(type_code)
    try:
        if dtype.kind == "f":
            with np.errstate(over="ignore", invalid="ignore"):  # 1e99 -> inf, caught later
                return tokens.astype(np.float64).astype(dtype)
        values = tokens.astype(np.int64)
    except (ValueError, OverflowError):
        bad = next((t for t in tokens.tolist() if not _is_number(t, dtype.kind)), b"?")
        raise _fail(path, f"element {element.name!r}: {bad.decode(errors='replace')!r} is not "
                          f"a valid {dtype.name} value") from None
    info = np.iinfo(dtype)
    if values.size and (values.min() < info.min or values.max() > info.max):
        raise _fail(path, f"element {element.name!r}: a value is out of range for {dtype.name}")
    return values.astype(dtype)


def _is_number(token: bytes, kind: str) -> bool:
    try:
        (float if kind == "f" else int)(token)
    except (ValueError, OverflowError):
        return False
    return True


def _empty_columns(element: _Element) -> tuple[dict, dict]:
    scalars = {p.name: np.empty(0, p.type_code) for p in element.properties if not p.is_list}
    lists = {p.name: (np.empty(0, np.int64), np.empty(0, p.type_code))
             for p in element.properties if p.is_list}
    return scalars, lists


def _truncated(path: str, element: _Element) -> PlyFormatError:
    return _fail(path, f"truncated data: the file ends inside element {element.name!r} "
                       f"({element.count} records declared)")


def _triangulate(lengths: np.ndarray, items: np.ndarray, n_vertices: int, path: str) -> np.ndarray:
    """Fan-triangulate polygons ``(v0, v1, ..., vk-1) -> (v0, vi, vi+1)``, keeping file order."""
    short = np.flatnonzero(lengths < 3)
    if short.size:
        raise _fail(path, f"face {short[0]} has {lengths[short[0]]} vertex indices; a face "
                          "needs at least 3")
    items = items.astype(np.int64)
    bad = np.flatnonzero((items < 0) | (items >= n_vertices))
    if bad.size:
        face = int(np.searchsorted(np.cumsum(lengths), bad[0], side="right"))
        raise _fail(path, f"face index out of range: face {face} refers to vertex "
                          f"{items[bad[0]]} but there are {n_vertices} vertices")
    if np.all(lengths == 3):
        return items.reshape(-1, 3)
    first = np.cumsum(lengths) - lengths
    n_triangles = lengths - 2
    fan_start = np.repeat(first, n_triangles)
    j = np.arange(int(n_triangles.sum()), dtype=np.int64) - np.repeat(
        np.cumsum(n_triangles) - n_triangles, n_triangles)
    return np.column_stack([items[fan_start], items[fan_start + j + 1], items[fan_start + j + 2]])


# --------------------------------------------------------------------------------------------
# Reading


def read_ply(path: str | os.PathLike) -> PlyMesh:
    """Read a PLY mesh (ASCII, binary little- or big-endian).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    PlyMesh
        ``vertices`` (n, 3) float64 from the vertex element's ``x``, ``y``, ``z`` (other vertex
        properties and other elements are skipped); ``faces`` (m, 3) int64, polygons
        fan-triangulated in file order; no face element gives ``m = 0``.

    Raises
    ------
    PlyFormatError
        The file is not a valid PLY mesh; the message starts with ``path``.
    OSError
        The file cannot be opened.
    """
    name = os.fspath(path)
    with open(path, "rb") as handle:
        file_size = os.fstat(handle.fileno()).st_size
        header = _read_header(handle, name)
        _check_layout(header, name)
        available = file_size - header.data_offset
        needed = _min_data_bytes(header)
        if needed > available:
            counts = ", ".join(f"{e.count} {e.name}" for e in header.elements)
            raise _fail(name, f"truncated data: the header declares {counts}, which needs at "
                              f"least {needed} bytes of data, but the file holds {available}")
        buf = handle.read()

    parsed = {}
    if header.encoding == "ascii":
        tokens = np.array(buf.split(), dtype=bytes)
        pos = 0
        for element in header.elements:
            pos, parsed[element.name] = _parse_ascii_element(tokens, pos, element, name)
        if pos != len(tokens):
            raise _fail(name, f"{len(tokens) - pos} values after the last element: the "
                              "header's counts do not match the data")
    else:
        order = _BYTE_ORDER[header.encoding]
        pos = 0
        for element in header.elements:
            pos, parsed[element.name] = _parse_binary_element(buf, pos, element, order, name)
        if pos != len(buf):
            raise _fail(name, f"{len(buf) - pos} bytes after the last element: the header's "
                              "counts do not match the data")

    scalars, _ = parsed["vertex"]
    with np.errstate(invalid="ignore"):  # a signalling NaN; reported just below
        vertices = np.column_stack([scalars[a].astype(np.float64) for a in "xyz"])
    vertices = vertices.reshape(-1, 3)
    bad = np.flatnonzero(~np.all(np.isfinite(vertices), axis=1))
    if bad.size:
        raise _fail(name, f"vertex {bad[0]} has a NaN or infinite coordinate "
                          f"{vertices[bad[0]].tolist()}")
    faces = np.empty((0, 3), dtype=np.int64)
    if "face" in parsed:
        face = next(e for e in header.elements if e.name == "face")
        lengths, items = parsed["face"][1][_face_list(face).name]
        faces = _triangulate(lengths, items, vertices.shape[0], name)
    return PlyMesh(vertices, faces)


def _is_grid_layout(header: _Header) -> bool:
    """Binary little-endian, float x y z vertices and uchar/int triangle lists, nothing else:
    the layout floorbench writes, readable as zero-copy views."""
    if header.encoding != "binary_little_endian" or len(header.elements) != 2:
        return False
    vertex, face = header.elements
    return (vertex.name == "vertex" and face.name == "face"
            and [(q.name, q.type_code, q.count_code) for q in vertex.properties]
            == [("x", "f4", None), ("y", "f4", None), ("z", "f4", None)]
            and len(face.properties) == 1 and face.properties[0].count_code == "u1"
            and face.properties[0].type_code in ("i4", "u4"))


def read_ply_arrays(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a PLY mesh as compact arrays, fast for the layout floorbench writes.

    For a binary little-endian file of float ``x y z`` vertices and ``uchar``-counted integer
    triangle lists (what :func:`write_ply` and Kinect Fusion Explorer write) the arrays are
    read-only views of the file's bytes through ``numpy.frombuffer`` with a structured dtype,
    checked (every face a triangle, every index in range, every coordinate finite) but not
    copied; any other file goes through :func:`read_ply`. Same errors as :func:`read_ply`.

    Returns
    -------
    vertices : (n, 3) float32, metres
    faces : (m, 3) int32 (or int64 from the general reader)
    """
    name = os.fspath(path)
    with open(path, "rb") as handle:
        file_size = os.fstat(handle.fileno()).st_size
        header = _read_header(handle, name)
        if not _is_grid_layout(header):
            mesh = None
        else:
            vertex, face = header.elements
            needed = 12 * vertex.count + 13 * face.count
            available = file_size - header.data_offset
            if needed != available:
                mesh = None  # truncated or padded: let the general reader say what is wrong
            else:
                # one read into a buffer of the known size (faster than read() of the rest)
                data = bytearray(needed)
                handle.seek(header.data_offset)
                mesh = True if handle.readinto(data) == needed else None
                buf = memoryview(data).toreadonly()
    if mesh is None:
        return read_ply_arrays_general(path)
    vertices = np.frombuffer(buf, dtype="<f4", count=3 * vertex.count).reshape(-1, 3)
    records = np.frombuffer(buf, dtype=np.dtype([("n", "u1"), ("i", "<i4", (3,))]),
                            count=face.count, offset=12 * vertex.count)
    faces = records["i"]
    if face.count:
        if not np.all(records["n"] == 3):
            return read_ply_arrays_general(path)
        # one pass: a negative index reads as a huge unsigned one
        if int(faces.view(np.uint32).max()) >= vertex.count:
            bad = int(np.flatnonzero(((faces < 0) | (faces >= vertex.count)).any(axis=1))[0])
            raise _fail(name, f"face index out of range: face {bad} refers to vertex "
                              f"{faces[bad].tolist()} but there are {vertex.count} vertices")
    if not np.isfinite(vertices).all():
        bad = int(np.flatnonzero(~np.isfinite(vertices).all(axis=1))[0])
        raise _fail(name, f"vertex {bad} has a NaN or infinite coordinate "
                          f"{vertices[bad].tolist()}")
    return vertices, faces


def read_ply_arrays_general(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """:func:`read_ply_arrays` through the general reader (polygon faces, other layouts)."""
    mesh = read_ply(path)
    return mesh.vertices.astype(np.float32), mesh.faces
