"""Small synthetic meshes with known answers, for tests and examples (no simulator needed).

Everything here is plain numpy: grid meshes of rectangles, welding meshes together along shared
edges, and the camera axes of a sensor tilted about its right axis.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["grid_mesh", "weld_meshes", "camera_axes_in_levelled"]


def grid_mesh(origin: np.ndarray, u: np.ndarray, v: np.ndarray, nu: int, nv: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """A planar rectangle ``origin + s u + t v`` (s, t in [0, 1]) as a triangle grid.

    Parameters
    ----------
    origin, u, v : (3,) float, metres
    nu, nv : int
        Cells along ``u`` and ``v``; two triangles per cell.

    Returns
    -------
    vertices : ((nu + 1) (nv + 1), 3) float64, metres
    faces : (2 nu nv, 3) int64
        Wound so that every normal is along ``u x v``.
    """
    origin, u, v = (np.asarray(a, dtype=np.float64) for a in (origin, u, v))
    s = np.linspace(0.0, 1.0, nu + 1)
    t = np.linspace(0.0, 1.0, nv + 1)
    ss, tt = np.meshgrid(s, t, indexing="ij")                       # (nu+1, nv+1)
    vertices = origin + ss[..., None] * u + tt[..., None] * v
    index = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    a, b = index[:-1, :-1].ravel(), index[1:, :-1].ravel()          # (i, j), (i+1, j)
    c, d = index[:-1, 1:].ravel(), index[1:, 1:].ravel()            # (i, j+1), (i+1, j+1)
    faces = np.concatenate([np.column_stack([a, b, d]), np.column_stack([a, d, c])])
    return vertices.reshape(-1, 3), faces.astype(np.int64)


def weld_meshes(*meshes: tuple[np.ndarray, np.ndarray], decimals: int = 6
                ) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate meshes, merging vertices equal to ``decimals`` places (shared edges join).

    Parameters
    ----------
    *meshes : (vertices (n_i, 3), faces (m_i, 3))
    decimals : int

    Returns
    -------
    vertices : (n, 3) float64
    faces : (sum m_i, 3) int64
    """
    all_vertices, all_faces, offset = [], [], 0
    for vertices, faces in meshes:
        all_vertices.append(np.asarray(vertices, dtype=np.float64))
        all_faces.append(np.asarray(faces, dtype=np.int64) + offset)
        offset += len(vertices)
    vertices = np.concatenate(all_vertices)
    faces = np.concatenate(all_faces)
    _, first, inverse = np.unique(np.round(vertices, decimals), axis=0, return_index=True,
                                  return_inverse=True)
    return vertices[first], inverse.ravel()[faces]


def camera_axes_in_levelled(tilt_deg: float) -> np.ndarray:
    """Axes of a Kinect camera frame, tilted about its right axis, in the levelled frame.

    The levelled frame is the contract's (x back, y right, z up, sensor at the origin). An
    untilted camera has ``x_cam = y_lev``, ``y_cam = z_lev``, ``z_cam = x_lev``.

    Parameters
    ----------
    tilt_deg : float, degrees
        Positive looks up, negative down (the Kinect motor's convention).

    Returns
    -------
    (3, 3) float64
        ``M`` whose columns are ``x_cam, y_cam, z_cam``: ``p_lev = M @ p_cam`` and
        ``p_cam = M.T @ p_lev``.
    """
    t = math.radians(tilt_deg)
    x_cam = [0.0, 1.0, 0.0]
    y_cam = [math.sin(t), 0.0, math.cos(t)]
    z_cam = [math.cos(t), 0.0, -math.sin(t)]
    return np.column_stack([x_cam, y_cam, z_cam])
