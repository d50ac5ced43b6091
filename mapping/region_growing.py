"""Region growing over triangles, from a seed face on the floor (thesis 2.4)."""

from __future__ import annotations

from collections import deque

import numpy as np

from mapping.decimate import check_mesh
from mapping.floor import face_normals
from mapping.params import RegionGrowingParams
from mapping.ransac import Plane

__all__ = ["face_adjacency", "grow_region"]


def face_adjacency(faces: np.ndarray) -> list[np.ndarray]:
    """Edge neighbours of every triangle (thesis 2.4, step 3), computed once for the mesh.

    Parameters
    ----------
    faces : (m, 3) int

    Returns
    -------
    list of m int64 arrays
        ``neighbours[f]``: the faces sharing an edge with face ``f`` (at a non-manifold edge,
        every other face on that edge).
    """
    faces = np.asarray(faces, dtype=np.int64)
    m = len(faces)
    if m == 0:
        return []
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    owner = np.repeat(np.arange(m), 3)
    _, edge_id = np.unique(edges, axis=0, return_inverse=True)
    edge_id = edge_id.ravel()
    order = np.argsort(edge_id, kind="stable")
    edge_sorted, owner_sorted = edge_id[order], owner[order]
    starts = np.flatnonzero(np.r_[True, edge_sorted[1:] != edge_sorted[:-1]])
    sizes = np.diff(np.r_[starts, len(edge_sorted)])
    pairs = []
    # Edges shared by exactly two faces (the usual case), vectorised.
    two = starts[sizes == 2]
    pairs.append(np.column_stack([owner_sorted[two], owner_sorted[two + 1]]))
    # Non-manifold edges: every pair of faces on the edge.
    for start, size in zip(starts[sizes > 2], sizes[sizes > 2]):
        group = owner_sorted[start:start + size]
        ii, jj = np.triu_indices(size, k=1)
        pairs.append(np.column_stack([group[ii], group[jj]]))
    pairs = np.concatenate(pairs)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    both = np.concatenate([pairs, pairs[:, ::-1]])
    both = both[np.lexsort((both[:, 1], both[:, 0]))]
    split = np.searchsorted(both[:, 0], np.arange(m + 1))
    return [both[split[f]:split[f + 1], 1] for f in range(m)]


def grow_region(vertices: np.ndarray, faces: np.ndarray, seed_face: int,
                params: RegionGrowingParams = RegionGrowingParams(),
                floor_plane: Plane | np.ndarray | None = None) -> np.ndarray:
    """The faces connected to ``seed_face`` that lie on the floor (thesis 2.4).

    The thesis's queue algorithm. Step 1: the seed's normal is the mean normal and the seed goes
    into queue Q. Step 2: the head of Q moves to the region (*area*). Steps 3-4: each of its edge
    neighbours not seen yet joins Q and the region when ``1 - |cos|`` between its normal and the
    region's mean normal is below ``params.normal_threshold`` (and, when ``floor_plane`` is
    given, its centroid is within ``params.max_plane_distance_m`` of it); the mean normal is
    recomputed as each face joins. Step 5: repeat until Q is empty.

    Parameters
    ----------
    vertices : (n, 3) float, metres
    faces : (m, 3) int
    seed_face : int
        Index into ``faces`` (see :func:`mapping.floor.choose_seed_face`).
    params : RegionGrowingParams
    floor_plane : Plane or (4,) float, optional
        Normalised plane the region must stay near.

    Returns
    -------
    (k,) int64
        Indices of the region's faces, sorted.
    """
    vertices, faces = check_mesh(vertices, faces)
    if not 0 <= int(seed_face) < len(faces):
        raise ValueError(f"seed_face must index faces (0..{len(faces) - 1}), got {seed_face!r}")
    seed_face = int(seed_face)
    normals = face_normals(vertices, faces)
    if not np.any(normals[seed_face]):
        raise ValueError(f"seed_face {seed_face} is degenerate (zero area)")
    near_plane = np.ones(len(faces), dtype=bool)
    if floor_plane is not None:
        abcd = floor_plane.abcd if isinstance(floor_plane, Plane) else np.asarray(floor_plane)
        centroids = vertices[faces].mean(axis=1)
        near_plane = np.abs(centroids @ abcd[:3] + abcd[3]) <= params.max_plane_distance_m
    neighbours = face_adjacency(faces)

    seen = np.zeros(len(faces), dtype=bool)
    seen[seed_face] = True
    normal_sum = normals[seed_face].copy()
    queue = deque([seed_face])
    area = []
    while queue:
        face = queue.popleft()
        area.append(face)
        for other in neighbours[face]:
            if seen[other] or not near_plane[other]:
                continue
            mean = normal_sum / np.linalg.norm(normal_sum)
            cos = float(normals[other] @ mean)
            if 1.0 - abs(cos) < params.normal_threshold:
                seen[other] = True
                queue.append(int(other))
                # Flip to the mean's side so opposite windings do not cancel out.
                normal_sum += normals[other] if cos >= 0 else -normals[other]
    return np.sort(np.asarray(area, dtype=np.int64))
