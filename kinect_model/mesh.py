"""Depth image -> camera-frame points -> organized triangle mesh (what a Kinect frame's PLY holds).

Camera frame (see :mod:`kinect_model.spec`): x right, y up, points in front of the sensor have
negative z, depth ``d = -z``, metres.
"""

from __future__ import annotations

import numpy as np

from kinect_model.spec import KinectSpec

__all__ = ["depth_to_points", "organized_mesh", "write_grid_ply", "face_normals"]


def _check_depth(depth: np.ndarray, spec: KinectSpec) -> np.ndarray:
    depth = np.asarray(depth)
    if depth.shape != (spec.height, spec.width):
        raise ValueError(f"depth must have shape (spec.height, spec.width) = "
                         f"({spec.height}, {spec.width}), got {depth.shape}")
    depth = depth.astype(np.float64)                    # a copy: NaN is replaced below
    low, high = float(depth.min()), float(depth.max())
    if low >= 0 and np.isfinite(high):                  # the usual case: no NaN, no inf
        return depth
    finite = np.isfinite(depth)
    if np.any(np.isinf(depth)) or np.any(depth[finite] < 0):
        raise ValueError("depth must be >= 0 (0 or NaN = no reading), got negative or infinite "
                         "values")
    depth[~finite] = 0.0
    return depth


def depth_to_points(depth: np.ndarray, spec: KinectSpec) -> np.ndarray:
    """Back-project a depth image through the pinhole model.

    Parameters
    ----------
    depth : (H, W) float, metres along the optical axis, 0 (or NaN) = no reading
        ``H, W = spec.height, spec.width``.
    spec : KinectSpec

    Returns
    -------
    points : (H, W, 3) float64, metres, camera frame
        ``points[v, u] = depth[v, u] * spec.pixel_rays()[v, u]``; pixels without a reading are
        NaN.
    """
    depth = _check_depth(depth, spec)
    points = depth[..., None] * spec.pixel_rays()
    points[depth == 0] = np.nan
    return points


def organized_mesh(depth: np.ndarray, spec: KinectSpec, *,
                   max_jump_ratio: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate a depth image on its pixel grid.

    Every 2x2 block of pixels ``a b / c d`` gives the triangles ``(a, c, b)`` and ``(b, c, d)``.
    A triangle is dropped when one of its pixels has no reading, or when its depths spread by
    more than ``max_jump_ratio`` times its smallest depth (a depth discontinuity such as an
    obstacle's silhouette against the wall behind it, which no surface spans).

    Parameters
    ----------
    depth : (H, W) float, metres, 0 (or NaN) = no reading
    spec : KinectSpec
    max_jump_ratio : float, > 0
        Largest allowed ``(max - min) / min`` of a triangle's three depths.

    Returns
    -------
    vertices : (n, 3) float64, metres, camera frame
        Only pixels used by a kept triangle, in row-major pixel order.
    faces : (m, 3) int64
        Indices into ``vertices``, wound counter-clockwise as seen from the sensor, so that the
        normals ``(v1 - v0) x (v2 - v0)`` point towards it.

    See Also
    --------
    write_grid_ply : the same mesh straight into a PLY file.
    """
    grid = _GridMesh(depth, spec, max_jump_ratio)
    vertices = np.empty((grid.n_vertices, 3), dtype=np.float64)
    faces = np.empty((grid.n_faces, 3), dtype=np.int64)
    grid.fill(vertices, faces)
    return vertices, faces


def write_grid_ply(path, depth: np.ndarray, spec: KinectSpec, *, max_jump_ratio: float = 0.05,
                   encoding: str = "binary_little_endian",
                   comments: tuple[str, ...] | list[str] = (),
                   writer=None) -> tuple[int, int]:
    """Write the :func:`organized_mesh` of a depth image as a PLY file (what a capture frame is).

    The file's bytes are those of ``write_ply(path, *organized_mesh(depth, spec,
    max_jump_ratio=...), encoding=..., comments=...)``; in a binary encoding the vertex and face
    records go straight into the file's buffer (no float64 vertex or int64 face arrays).

    Parameters
    ----------
    path : str or os.PathLike
        Destination file (written atomically, as :func:`kinect_model.ply.write_ply` does).
    depth : (H, W) float, metres, 0 (or NaN) = no reading
    spec : KinectSpec
    max_jump_ratio : float, > 0
    encoding : {"binary_little_endian", "binary_big_endian", "ascii"}
    comments : sequence of str
    writer : kinect_model.atomic.FolderWriter, optional
        Hand a binary file to this writer of the folder being built (``path`` inside it; mode
        0o644, as :func:`~kinect_model.ply.write_ply_payload`) instead of writing it atomically
        here: the same bytes, written and synced while the caller goes on (``write_capture``).

    Returns
    -------
    n_vertices, n_faces : int
    """
    from kinect_model.ply import PLY_FILE_MODE, binary_ply_buffer, write_ply, write_ply_payload

    grid = _GridMesh(depth, spec, max_jump_ratio)
    if encoding == "ascii":
        vertices = np.empty((grid.n_vertices, 3), dtype=np.float64)
        faces = np.empty((grid.n_faces, 3), dtype=np.int64)
        grid.fill(vertices, faces)
        write_ply(path, vertices, faces, encoding=encoding, comments=comments)
        return grid.n_vertices, grid.n_faces
    payload, vertices, faces = binary_ply_buffer(grid.n_vertices, grid.n_faces,
                                                 encoding=encoding, comments=comments)
    grid.fill(vertices, faces)
    if not grid.finite_float32:
        raise ValueError("vertices must be finite (and fit a 32-bit float)")
    if writer is not None:
        writer.write(path, payload, mode=PLY_FILE_MODE)
    else:
        write_ply_payload(path, payload)
    return grid.n_vertices, grid.n_faces


#: Rows of pixel blocks per band: the grid mesh is built band by band so that a band's
#: temporaries stay in the CPU cache (64 rows of a 640-pixel image: 330 KB per float64 array).
#: On the 2-core EPYC of issue 18 the jump test runs 4x faster so than on whole images.
_BAND_ROWS = 64


class _GridMesh:
    """Which triangles and pixels of a depth image's grid mesh are kept (see
    :func:`organized_mesh`), and :meth:`fill` to write its vertices and faces, band by band.

    Attributes
    ----------
    n_vertices, n_faces : int
    finite_float32 : bool
        After :meth:`fill` into float32: whether every vertex coordinate was finite there.
    """

    def __init__(self, depth: np.ndarray, spec: KinectSpec, max_jump_ratio: float) -> None:
        if not np.isfinite(max_jump_ratio) or max_jump_ratio <= 0:
            raise ValueError(f"max_jump_ratio must be a positive number, got "
                             f"{max_jump_ratio!r}")
        self.depth = _check_depth_any_float(depth, spec)
        self.spec = spec
        height, width = self.depth.shape
        self.keep = _kept_triangles(self.depth, float(max_jump_ratio))
        keep = self.keep
        # a pixel is used when one of the (up to six) kept triangles around it has it as a
        # corner
        first, other = keep[..., 0], keep[..., 1]          # (a, c, b) and (b, c, d) per block
        either = first | other
        used = np.zeros((height, width), dtype=bool)
        used[:-1, :-1] = first                             # a
        used[1:, :-1] |= either                            # c
        used[:-1, 1:] |= either                            # b
        used[1:, 1:] |= other                              # d
        self.used = used
        # vertex index of every used pixel (int32 while it fits: half the memory to move)
        small = height * width < np.iinfo(np.int32).max
        index = np.cumsum(used.ravel(), dtype=np.int32 if small else np.int64)
        index -= 1
        self.grid = index.reshape(height, width)
        self.n_vertices = int(index[-1]) + 1 if index.size else 0
        self.face_counts = np.count_nonzero(keep.reshape(keep.shape[0], -1), axis=1)
        self.n_faces = int(self.face_counts.sum())
        self.finite_float32 = True

    def fill(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        """Write the vertices ``(n_vertices, 3)`` and faces ``(n_faces, 3)`` into the given
        arrays (any float and integer dtypes and byte orders, e.g. views of a PLY buffer)."""
        self._fill_faces(faces)
        self._fill_vertices(vertices)

    def _fill_faces(self, faces: np.ndarray) -> None:
        # the kept triangles in row-major block order, (a, c, b) before (b, c, d) in each
        # block, with the vertex indices of their corners
        grid, keep = self.grid, self.keep
        rows, width = keep.shape[0], keep.shape[1]
        band_rows = min(_BAND_ROWS, rows)
        # compress straight into ``faces`` when it is a plain array of wide enough integers
        # (not a PLY buffer's strided records, where a compressed band then copied is faster)
        direct = (faces.dtype.kind == "i" and faces.dtype.isnative
                  and faces.dtype.itemsize >= grid.dtype.itemsize
                  and faces.flags.c_contiguous and faces.flags.aligned)
        dtype = faces.dtype if direct else grid.dtype
        corners = np.empty((band_rows, width, 2, 3), dtype=dtype)
        kept = None if direct else np.empty((band_rows * width * 2, 3), dtype=dtype)
        starts = np.concatenate([[0], np.cumsum(self.face_counts)])
        for r0 in range(0, rows, band_rows):
            r1 = min(r0 + band_rows, rows)
            n = r1 - r0
            c = corners[:n]
            top, bottom = grid[r0:r1], grid[r0 + 1:r1 + 1]
            c[:, :, 0, 0] = top[:, :-1]                    # a
            c[:, :, 0, 1] = bottom[:, :-1]                 # c
            c[:, :, 0, 2] = top[:, 1:]                     # b
            c[:, :, 1, 0] = top[:, 1:]                     # b
            c[:, :, 1, 1] = bottom[:, :-1]                 # c
            c[:, :, 1, 2] = bottom[:, 1:]                  # d
            lo, hi = starts[r0], starts[r1]
            out = faces[lo:hi] if direct else kept[:hi - lo]
            np.compress(keep[r0:r1].ravel(), c.reshape(-1, 3), axis=0, out=out)
            if not direct:
                faces[lo:hi] = out

    def _fill_vertices(self, vertices: np.ndarray) -> None:
        depth, used = self.depth, self.used
        height, width = depth.shape
        rays = self.spec.pixel_rays()
        band_rows = min(_BAND_ROWS, height)
        product = np.empty((band_rows * width, 3), dtype=np.float64)
        to_float32 = vertices.dtype.kind == "f" and vertices.dtype.itemsize == 4
        start = 0
        for r0 in range(0, height, band_rows):
            r1 = min(r0 + band_rows, height)
            pixels = np.flatnonzero(used[r0:r1])
            n = pixels.size
            band = product[:n]
            # float64 depth times float64 ray, then (for a PLY) rounded to float32
            np.multiply(depth[r0:r1].ravel().take(pixels).astype(np.float64)[:, None],
                        rays[r0:r1].reshape(-1, 3).take(pixels, axis=0), out=band)
            if to_float32:
                with np.errstate(over="ignore"):      # beyond float32: refused below
                    band32 = band.astype(np.float32)
                if not np.isfinite(band32).all():
                    self.finite_float32 = False
                vertices[start:start + n] = band32
            else:
                vertices[start:start + n] = band
            start += n


def _check_depth_any_float(depth: np.ndarray, spec: KinectSpec) -> np.ndarray:
    """:func:`_check_depth` without the float64 copy when the depth is already clean: a float32
    or float64 image with no NaN, inf or negative value is returned as it is (float32 values
    are exact in float64, so every later float64 operation gives the same bits)."""
    array = np.asarray(depth)
    if array.shape == (spec.height, spec.width) and array.dtype in (np.float32, np.float64):
        low, high = float(array.min()), float(array.max())
        if low >= 0 and np.isfinite(high):
            return array
    return _check_depth(array, spec)


def _kept_triangles(depth: np.ndarray, max_jump_ratio: float) -> np.ndarray:
    """(H-1, W-1, 2) bool: per block ``a b / c d`` whether ``(a, c, b)`` and ``(b, c, d)``
    are kept (three readings spread by at most ``max_jump_ratio`` times the nearest), in
    float64, band by band."""
    height, width = depth.shape
    rows = height - 1
    keep = np.empty((rows, width - 1, 2), dtype=bool)
    band_rows = max(1, min(_BAND_ROWS, rows))
    shape = (band_rows, width - 1)
    bc_low, bc_high, low, high = (np.empty(shape, dtype=np.float64) for _ in range(4))
    within = np.empty(shape, dtype=bool)
    for r0 in range(0, rows, band_rows):
        r1 = min(r0 + band_rows, rows)
        n = r1 - r0
        a, b = depth[r0:r1, :-1], depth[r0:r1, 1:]
        c, d = depth[r0 + 1:r1 + 1, :-1], depth[r0 + 1:r1 + 1, 1:]
        lo2, hi2 = bc_low[:n], bc_high[:n]
        np.minimum(b, c, out=lo2)
        np.maximum(b, c, out=hi2)
        for k, third in ((0, a), (1, d)):
            _spans_surface_into(lo2, hi2, third, max_jump_ratio, keep[r0:r1, :, k],
                                low[:n], high[:n], within[:n])
    return keep


def _spans_surface_into(low2: np.ndarray, high2: np.ndarray, third: np.ndarray,
                        max_jump_ratio: float, out: np.ndarray, low: np.ndarray,
                        high: np.ndarray, within: np.ndarray) -> None:
    """Into ``out``: triangles whose three depths (a pair, given by its min and max, and
    ``third``) are all readings and spread by at most ``max_jump_ratio`` times the nearest
    (float64 scratch ``low``, ``high`` and bool ``within`` of the same shape)."""
    np.minimum(low2, third, out=low)
    np.maximum(high2, third, out=high)
    high -= low
    np.greater(low, 0, out=out)
    low *= max_jump_ratio
    np.less_equal(high, low, out=within)
    out &= within


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals ``(v1 - v0) x (v2 - v0)`` of triangles (thesis 2.1).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int

    Returns
    -------
    normals : (m, 3) float64
        Unit length; a degenerate triangle gives a zero vector.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must have shape (n, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must have shape (m, 3), got {faces.shape}")
    v0, v1, v2 = (vertices[faces[:, i]] for i in range(3))
    normals = np.cross(v1 - v0, v2 - v0)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
