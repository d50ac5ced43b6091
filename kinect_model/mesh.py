"""Depth image -> camera-frame points -> organized triangle mesh (what a Kinect frame's PLY holds).

Camera frame (see :mod:`kinect_model.spec`): x right, y up, points in front of the sensor have
negative z, depth ``d = -z``, metres.
"""

from __future__ import annotations

import numpy as np

from kinect_model.spec import KinectSpec

__all__ = ["depth_to_points", "organized_mesh", "face_normals"]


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
    """
    if not np.isfinite(max_jump_ratio) or max_jump_ratio <= 0:
        raise ValueError(f"max_jump_ratio must be a positive number, got {max_jump_ratio!r}")
    depth = _check_depth(depth, spec)
    height, width = depth.shape
    a, b = depth[:-1, :-1], depth[:-1, 1:]
    c, d = depth[1:, :-1], depth[1:, 1:]
    # (H-1, W-1, 2): (a, c, b) and (b, c, d) per block
    keep = np.empty((height - 1, width - 1, 2), dtype=bool)
    bc_low, bc_high = np.minimum(b, c), np.maximum(b, c)
    _spans_surface_into(bc_low, bc_high, a, max_jump_ratio, keep[..., 0])
    _spans_surface_into(bc_low, bc_high, d, max_jump_ratio, keep[..., 1])

    # a pixel is used when one of the (up to six) kept triangles around it has it as a corner
    first, other = keep[..., 0], keep[..., 1]              # (a, c, b) and (b, c, d) per block
    either = first | other
    used = np.zeros((height, width), dtype=bool)
    used[:-1, :-1] = first                                 # a
    used[1:, :-1] |= either                                # c
    used[:-1, 1:] |= either                                # b
    used[1:, 1:] |= other                                  # d
    used = used.ravel()
    # vertex index of every used pixel (int32 while it fits: half the memory to move)
    small = height * width < np.iinfo(np.int32).max
    index = np.cumsum(used, dtype=np.int32 if small else np.int64)
    index -= 1
    grid = index.reshape(height, width)

    # the kept triangles in row-major block order, (a, c, b) before (b, c, d) in each block,
    # with the vertex indices of their corners
    corners = np.empty((height - 1, width - 1, 2, 3), dtype=index.dtype)
    corners[:, :, 0, 0] = grid[:-1, :-1]                   # a
    corners[:, :, 0, 1] = grid[1:, :-1]                    # c
    corners[:, :, 0, 2] = grid[:-1, 1:]                    # b
    corners[:, :, 1, 0] = grid[:-1, 1:]                    # b
    corners[:, :, 1, 1] = grid[1:, :-1]                    # c
    corners[:, :, 1, 2] = grid[1:, 1:]                     # d
    faces = np.compress(keep.ravel(), corners.reshape(-1, 3), axis=0).astype(np.int64,
                                                                             copy=False)

    pixels = np.flatnonzero(used)
    vertices = depth.ravel().take(pixels)[:, None] * spec.pixel_rays().reshape(-1, 3).take(
        pixels, axis=0)
    return vertices, faces


def _spans_surface_into(low2: np.ndarray, high2: np.ndarray, third: np.ndarray,
                        max_jump_ratio: float, out: np.ndarray) -> None:
    """Into ``out``: triangles whose three depths (a pair, given by its min and max, and
    ``third``) are all readings and spread by at most ``max_jump_ratio`` times the nearest."""
    low = np.minimum(low2, third)
    high = np.maximum(high2, third)
    high -= low
    np.greater(low, 0, out=out)
    low *= max_jump_ratio
    out &= high <= low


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
