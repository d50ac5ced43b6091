"""Depth image -> camera-frame points -> organized triangle mesh (what a Kinect frame's PLY holds).

Camera frame (see :mod:`kinect_model.spec`): x right, y up, points in front of the sensor have
negative z, depth ``d = -z``, metres.
"""

from __future__ import annotations

import numpy as np

from kinect_model.spec import KinectSpec

__all__ = ["depth_to_points", "organized_mesh", "face_normals"]


def _check_depth(depth: np.ndarray, spec: KinectSpec) -> np.ndarray:
    depth = np.asarray(depth, dtype=np.float64)
    if depth.shape != (spec.height, spec.width):
        raise ValueError(f"depth must have shape (spec.height, spec.width) = "
                         f"({spec.height}, {spec.width}), got {depth.shape}")
    finite = np.isfinite(depth)
    if np.any(np.isinf(depth)) or np.any(depth[finite] < 0):
        raise ValueError("depth must be >= 0 (0 or NaN = no reading), got negative or infinite "
                         "values")
    return np.where(finite, depth, 0.0)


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
    keep = np.stack([_spans_surface((a, c, b), max_jump_ratio),
                     _spans_surface((b, c, d), max_jump_ratio)], axis=-1)  # (H-1, W-1, 2)

    # the kept triangles in row-major block order, (a, c, b) before (b, c, d) in each block
    kept = np.flatnonzero(keep.ravel())
    block, second = np.divmod(kept, 2)
    row, col = np.divmod(block, width - 1)
    corner_a = row * width + col
    # pixel offsets of (a, c, b) and (b, c, d) from corner a
    offsets = np.array([[0, width, 1], [1, width, width + 1]], dtype=np.int64)
    faces = corner_a[:, None] + offsets[second]            # (m, 3)

    # a pixel is used when one of the (up to six) kept triangles around it has it as a corner
    first, other = keep[..., 0], keep[..., 1]              # (a, c, b) and (b, c, d) per block
    used = np.zeros((height, width), dtype=bool)
    used[:-1, :-1] |= first                                # a
    used[1:, :-1] |= first | other                         # c
    used[:-1, 1:] |= first | other                         # b
    used[1:, 1:] |= other                                  # d
    used = used.ravel()
    new_index = np.cumsum(used) - 1
    vertices = depth.ravel()[used][:, None] * spec.pixel_rays().reshape(-1, 3)[used]
    return vertices, new_index[faces]


def _spans_surface(depths: tuple[np.ndarray, ...], max_jump_ratio: float) -> np.ndarray:
    """Triangles whose three depths are all readings and spread no more than allowed."""
    low = np.minimum(np.minimum(depths[0], depths[1]), depths[2])
    high = np.maximum(np.maximum(depths[0], depths[1]), depths[2])
    return (low > 0) & (high - low <= max_jump_ratio * low)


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
