"""Region growing over triangles, from a seed face on the floor (thesis 2.4)."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from mapping.contour import rasterise
from mapping.decimate import check_mesh
from mapping.floor import face_normals
from mapping.params import RegionGrowingParams
from mapping.ransac import Plane

__all__ = ["FaceAdjacency", "centroid_fraction", "face_adjacency", "grow_region",
           "noise_band_m", "refine_to_full_resolution"]


class FaceAdjacency:
    """Edge neighbours of every triangle in compressed rows (CSR), built once per mesh.

    ``adjacency[f]`` is the (k,) int64 array of faces sharing an edge with face ``f``
    (ascending); ``len(adjacency)`` is the number of faces.

    Attributes
    ----------
    indptr : (m + 1,) int64
    indices : (nnz,) int64
        Face ``f``'s neighbours are ``indices[indptr[f]:indptr[f + 1]]``.
    """

    __slots__ = ("indices", "indptr")

    def __init__(self, indptr: np.ndarray, indices: np.ndarray) -> None:
        self.indptr = indptr
        self.indices = indices

    def __len__(self) -> int:
        return len(self.indptr) - 1

    def __getitem__(self, face: int | slice) -> np.ndarray | list[np.ndarray]:
        if isinstance(face, slice):
            return [self[f] for f in range(*face.indices(len(self)))]
        return self.indices[self.indptr[face]:self.indptr[face + 1]]

    def __iter__(self):
        return (self[f] for f in range(len(self)))


def face_adjacency(faces: np.ndarray) -> FaceAdjacency:
    """Edge neighbours of every triangle (thesis 2.4, step 3), computed once for the mesh.

    Pure numpy (no loop over faces or edges): the three edges of every face are sorted into
    groups of equal vertex pairs, and every two faces of a group become neighbours (at a
    non-manifold edge, every other face on it).

    Parameters
    ----------
    faces : (m, 3) int

    Returns
    -------
    FaceAdjacency
        ``neighbours[f]``: the faces sharing an edge with face ``f``, ascending.
    """
    faces = np.asarray(faces, dtype=np.int64)
    m = len(faces)
    if m == 0:
        return FaceAdjacency(np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64))
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    key = edges[:, 0] * (int(edges.max()) + 1) + edges[:, 1]
    owner = np.repeat(np.arange(m, dtype=np.int64), 3)
    order = np.argsort(key, kind="stable")
    key_sorted, owner_sorted = key[order], owner[order]
    starts = np.flatnonzero(np.r_[True, key_sorted[1:] != key_sorted[:-1]])
    sizes = np.diff(np.r_[starts, len(key_sorted)])
    # Every (occurrence, other occurrence) pair of a group: occurrence i of a group of size s
    # pairs with the s occurrences of its group, itself dropped below.
    group_of = np.repeat(np.arange(len(starts)), sizes)
    reps = sizes[group_of]
    first = np.repeat(np.arange(len(key_sorted)), reps)
    offset = np.arange(len(first)) - np.repeat(np.cumsum(reps) - reps, reps)
    second = starts[group_of][first] + offset
    a, b = owner_sorted[first], owner_sorted[second]
    keep = a != b
    # distinct (a, b) pairs sorted by (a, b): one int64 key a m + b (b < m), sorted and
    # deduplicated (several times faster than np.unique(..., axis=0) on the rows, or than
    # np.unique's hashing of the keys)
    pairs = np.sort(a[keep] * m + b[keep])
    pairs = pairs[np.r_[True, pairs[1:] != pairs[:-1]]] if len(pairs) else pairs
    indptr = np.searchsorted(pairs // m, np.arange(m + 1)).astype(np.int64)
    return FaceAdjacency(indptr, pairs % m)


def noise_band_m(vertices: np.ndarray, params: RegionGrowingParams) -> np.ndarray:
    """The Kinect's noise band around the floor plane at each vertex (issue 19).

    Parameters
    ----------
    vertices : (n, 3) float, metres, Kinect camera frame (points in front have ``z < 0``)
    params : RegionGrowingParams
        ``band_base_m + band_per_m2 * depth^2`` with ``depth = -z``.

    Returns
    -------
    (n,) float64, metres
    """
    depth = np.maximum(-np.asarray(vertices, dtype=np.float64)[:, 2], 0.0)
    return params.band_base_m + params.band_per_m2 * depth ** 2


def centroid_fraction(vertices: np.ndarray, faces: np.ndarray,
                      params: RegionGrowingParams) -> np.ndarray | float:
    """The share of the noise band a face's centroid may lie from the floor plane (issue 19).

    ``params.centroid_band_fraction``, and with ``params.centroid_reference_size_m > 0``, for a
    face whose size ``sqrt(2 area)`` is larger than that, the fraction times ``size /
    reference``, up to the whole band: a coarse mesh's large floor face spans the noise of its
    whole area and its centroid legitimately sits further from the plane, while the small
    faces of a finer mesh, and those on a sill, keep the tight test.

    Parameters
    ----------
    vertices : (n, 3) float, metres
    faces : (m, 3) int
    params : RegionGrowingParams

    Returns
    -------
    float or (m,) float64
    """
    if params.centroid_reference_size_m <= 0:
        return params.centroid_band_fraction
    corners = vertices[faces]
    # sqrt(2 area): the legs of the right isosceles triangle of the face's area (a sliver
    # along a sill is long but small; decimation's floor faces are mostly slivers)
    size = np.sqrt(np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0],
                                           corners[:, 2] - corners[:, 0]), axis=1))
    scale = np.maximum(1.0, size / params.centroid_reference_size_m)
    return np.minimum(1.0, params.centroid_band_fraction * scale)


def _in_band_islands(faces: np.ndarray, neighbours: FaceAdjacency, in_band: np.ndarray,
                     areas: np.ndarray, min_area_m2: float) -> np.ndarray:
    """The faces of every edge-connected patch of in-band faces of at least ``min_area_m2``."""
    rows = np.repeat(np.arange(len(faces)), np.diff(neighbours.indptr))
    cols = neighbours.indices
    both = in_band[rows] & in_band[cols]
    graph = coo_matrix((np.ones(int(both.sum())), (rows[both], cols[both])),
                       shape=(len(faces), len(faces)))
    n_patches, patch = connected_components(graph, directed=False)
    patch_area = np.bincount(patch[in_band], weights=areas[in_band], minlength=n_patches)
    return in_band & (patch_area[patch] >= min_area_m2)


def grow_region(vertices: np.ndarray, faces: np.ndarray, seed_face: int,
                params: RegionGrowingParams = RegionGrowingParams(),
                floor_plane: Plane | np.ndarray | None = None) -> np.ndarray:
    """The faces connected to ``seed_face`` that lie on the floor (thesis 2.4).

    The thesis's queue algorithm. Step 1: the seed's normal is the mean normal and the seed goes
    into queue Q. Step 2: the head of Q is taken out (it is in the region, *area*). Step 3: its
    edge neighbours (:func:`face_adjacency`, built once). Step 4: each neighbour not seen yet
    whose normal is parallel enough to the mean normal, ``1 - |cos| < params.normal_threshold``
    (0 = parallel; 0.3 allows about 45.6 deg), joins *area* and Q (4.b) and the mean normal is
    recomputed over every face in *area* (4.c; kept as a running sum of the normals, each
    flipped to the mean's side so that opposite windings do not cancel). A rejected neighbour
    may still join later through another face, against the mean of that time. Step 5: repeat
    until Q is empty. With ``floor_plane`` given, a face must also have its centroid within
    ``params.max_plane_distance_m`` of that plane (not in the thesis; it keeps the region off
    raised surfaces reached by gentle slopes).

    With ``floor_plane`` and ``params.noise_band`` (issue 19, not in the thesis), a neighbour
    whose three vertices lie within the Kinect's noise band of the plane
    (:func:`noise_band_m`) joins in step 4 even when its noise-dominated normal fails the test,
    and every other edge-connected patch of such faces of at least
    ``params.min_island_area_m2`` (floor cut off from the seed's by dropout holes) is added to
    the region at the end. A face beside one with a corner above the band (at the foot of a
    wall or a step) keeps the thesis's normal test, and every face must have its centroid
    within ``params.centroid_band_fraction`` of the band (a low step is not floor).

    Parameters
    ----------
    vertices : (n, 3) float, metres, Kinect camera frame (for the noise band's depth)
    faces : (m, 3) int
    seed_face : int
        Index into ``faces`` (see :func:`mapping.floor.select_seed`).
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
    in_band = np.zeros(len(faces), dtype=bool)
    if floor_plane is not None:
        abcd = floor_plane.abcd if isinstance(floor_plane, Plane) else np.asarray(floor_plane)
        centroids = vertices[faces].mean(axis=1)
        centroid_distance = np.abs(centroids @ abcd[:3] + abcd[3])
        near_plane = centroid_distance <= params.max_plane_distance_m
        if params.noise_band:
            height = vertices @ abcd[:3] + abcd[3]
            band = noise_band_m(vertices, params)
            # A face's centroid averages its corners' noise: held to a fraction of the band,
            # it keeps a 2 cm door sill off the floor out to about 3 m.
            near_plane &= centroid_distance <= \
                centroid_fraction(vertices, faces, params) * noise_band_m(centroids, params)
            in_band = (np.abs(height) <= band)[faces].all(axis=1) & near_plane
    neighbours = face_adjacency(faces)
    if in_band.any():
        # Not at the foot of something raised: a face beside one with a corner above the band
        # (a wall's, a step's) keeps the thesis's normal test, so the floor stops short of
        # walls as it does without noise instead of climbing the crease.
        raised = (height > band)[faces].any(axis=1)
        rows = np.repeat(np.arange(len(faces)), np.diff(neighbours.indptr))
        beside_raised = np.bincount(rows, weights=raised[neighbours.indices],
                                    minlength=len(faces)) > 0
        in_band &= ~beside_raised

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
            if 1.0 - abs(cos) < params.normal_threshold or in_band[other]:
                seen[other] = True
                queue.append(int(other))
                # Flip to the mean's side so opposite windings do not cancel out.
                normal_sum += normals[other] if cos >= 0 else -normals[other]
    region = np.zeros(len(faces), dtype=bool)
    region[area] = True
    if in_band.any() and params.min_island_area_m2 > 0:
        corners = vertices[faces]
        areas = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0],
                                              corners[:, 2] - corners[:, 0]), axis=1)
        region |= _in_band_islands(faces, neighbours, in_band & ~region, areas,
                                   params.min_island_area_m2)
    return np.flatnonzero(region).astype(np.int64)


def _plane_basis(normal: np.ndarray) -> np.ndarray:
    """(3, 2) float64: two orthonormal directions in the plane of unit ``normal``."""
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    return np.column_stack([u, np.cross(normal, u)])


def refine_to_full_resolution(full_vertices: np.ndarray, full_faces: np.ndarray,
                              vertices: np.ndarray, faces: np.ndarray, region: np.ndarray,
                              floor_plane: Plane | np.ndarray,
                              params: RegionGrowingParams = RegionGrowingParams()
                              ) -> np.ndarray:
    """The frame's full-resolution floor faces the decimated floor stops short of (issue 19,
    not in the thesis; ``params.refine_full_resolution``).

    The thesis finds the floor on the decimated mesh (2.2, 2.4); decimation merges the floor's
    edge into large triangles that lean up the walls and obstacles and fail the region's tests,
    so the grown floor stops a decimated triangle short of every edge. Here the grown floor is
    extended on the frame's full-resolution mesh, keeping the thesis's decision of what and
    where the floor is (the grown decimated faces stay floor, bridging the full mesh's dropout
    holes as they do):

    1. *covered*: the full-resolution faces whose centroid, projected on the floor plane, lies
       in a grown decimated face (a raster of ``params.refine_cell_m`` cells on the plane);
    2. *candidates*: the other full-resolution faces within ``params.refine_reach_m`` (on the
       plane) of the grown floor that pass :func:`grow_region`'s noise-band tests (three
       vertices in the band, :func:`noise_band_m`; the centroid within
       ``params.centroid_band_fraction`` of it, which keeps a 2 cm sill out) and its crease
       guard (no edge neighbour with a corner above the band: the floor stops where a wall or
       step rises);
    3. the result: the candidates edge-connected to a covered face through candidates, and
       (with ``params.refine_min_island_area_m2 > 0``) the other edge-connected patches of
       candidates of at least that area.

    Only the faces near the grown floor's edge are looked at (the covered faces more than two
    cells inside it cannot touch a candidate).

    Parameters
    ----------
    full_vertices : (N, 3) float, metres, Kinect camera frame
    full_faces : (M, 3) int
        The frame's mesh before decimation.
    vertices : (n, 3) float, metres, same frame
    faces : (m, 3) int
        The decimated mesh region growing ran on.
    region : (k,) int
        :func:`grow_region`'s faces (indices into ``faces``).
    floor_plane : Plane or (4,) float
        The floor plane (normalised, as :func:`grow_region` takes it).
    params : RegionGrowingParams

    Returns
    -------
    (K,) int64
        Indices into ``full_faces`` of the faces to add to the grown floor, sorted.
    """
    full_vertices, full_faces = check_mesh(full_vertices, full_faces)
    vertices, faces = check_mesh(vertices, faces)
    region = np.asarray(region, dtype=np.int64)
    if len(region) == 0 or len(full_faces) == 0:
        return np.zeros(0, dtype=np.int64)
    abcd = floor_plane.abcd if isinstance(floor_plane, Plane) else np.asarray(floor_plane,
                                                                            dtype=np.float64)
    basis = _plane_basis(abcd[:3])
    cell = params.refine_cell_m
    grown = rasterise(vertices[faces[region]] @ basis, cell)
    pad = int(math.ceil(params.refine_reach_m / cell)) + 2
    mask = np.pad(grown.mask, pad)
    origin = (grown.origin[0] - pad * cell, grown.origin[1] + pad * cell)
    outside_distance = ndimage.distance_transform_edt(~mask) * cell
    # cells to look at: the reach beyond the grown floor (and a cell more, for the crease
    # guard's neighbours), and the grown floor's own two outer cells
    looked_at = (outside_distance <= params.refine_reach_m + cell) & \
        ~ndimage.binary_erosion(mask, iterations=2)

    centroids = full_vertices[full_faces].mean(axis=1)
    rows = np.floor((origin[1] - centroids @ basis[:, 1]) / cell).astype(np.int64)
    cols = np.floor((centroids @ basis[:, 0] - origin[0]) / cell).astype(np.int64)
    inside = (rows >= 0) & (rows < mask.shape[0]) & (cols >= 0) & (cols < mask.shape[1])
    rows, cols = np.where(inside, rows, 0), np.where(inside, cols, 0)
    near = np.flatnonzero(inside & looked_at[rows, cols])
    # only the faces low enough to matter: a candidate's edge neighbours share two of its
    # in-band corners, and the raised margin looks no higher than refine_raised_max_height_m,
    # so a wall's or an obstacle's faces above both change nothing (and were most of the work)
    corners = full_vertices[full_faces[near]]
    corner_height = corners @ abcd[:3] + abcd[3]
    in_band = np.abs(corner_height) <= noise_band_m(corners.reshape(-1, 3),
                                                    params).reshape(-1, 3)
    near = near[in_band.any(axis=1) |
                (corner_height.min(axis=1) <= params.refine_raised_max_height_m)]
    if len(near) == 0:
        return np.zeros(0, dtype=np.int64)
    rows, cols, centroids = rows[near], cols[near], centroids[near]
    covered = mask[rows, cols]
    within_reach = outside_distance[rows, cols] <= params.refine_reach_m

    # the faces near the edge as a mesh of their own
    used, sub_faces = np.unique(full_faces[near], return_inverse=True)
    sub_faces = sub_faces.reshape(-1, 3)
    sub_vertices = full_vertices[used]
    height = sub_vertices @ abcd[:3] + abcd[3]
    band = noise_band_m(sub_vertices, params)
    centroid_distance = np.abs(centroids @ abcd[:3] + abcd[3])
    candidate = within_reach & ~covered & (np.abs(height) <= band)[sub_faces].all(axis=1) & \
        (centroid_distance <= params.centroid_band_fraction * noise_band_m(centroids, params))
    neighbours = face_adjacency(sub_faces)
    face_rows = np.repeat(np.arange(len(sub_faces)), np.diff(neighbours.indptr))
    raised = (height > band)[sub_faces].any(axis=1)
    beside_raised = np.bincount(face_rows, weights=raised[neighbours.indices],
                                minlength=len(sub_faces)) > 0
    candidate &= ~beside_raised
    if params.refine_raised_margin_m > 0 and raised.any():
        # the foot of what stands on the floor (a wall, an obstacle, a sill: corners above the
        # band up to refine_raised_max_height_m), projected on the plane: no candidate corner
        # within the margin of it, so the refined floor stops short of the crease, as the
        # decimated floor does, instead of reaching a noise's width behind it
        standing = (height > band) & (height <= params.refine_raised_max_height_m)
        if standing.any():
            flat = sub_vertices @ basis
            tree = cKDTree(flat[standing])
            distance, _ = tree.query(flat, distance_upper_bound=params.refine_raised_margin_m)
            close = np.isfinite(distance)
            candidate &= ~close[sub_faces].any(axis=1)
    covered &= centroid_distance <= params.max_plane_distance_m

    # edges from a candidate to a candidate or a covered face
    others = neighbours.indices
    joined = (candidate[face_rows] | covered[face_rows]) & (candidate[others] | covered[others]) \
        & (candidate[face_rows] | candidate[others])
    graph = coo_matrix((np.ones(int(joined.sum())), (face_rows[joined], others[joined])),
                       shape=(len(sub_faces), len(sub_faces)))
    n_patches, patch = connected_components(graph, directed=False)
    has_covered = np.zeros(n_patches, dtype=bool)
    has_covered[patch[covered]] = True
    keep = candidate & has_covered[patch]
    if params.refine_min_island_area_m2 > 0:
        # as in grow_region: a patch of candidates cut off by dropout holes, if large enough
        corners = sub_vertices[sub_faces]
        areas = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0],
                                              corners[:, 2] - corners[:, 0]), axis=1)
        patch_area = np.bincount(patch[candidate], weights=areas[candidate],
                                 minlength=n_patches)
        keep |= candidate & (patch_area[patch] >= params.refine_min_island_area_m2)
    return np.sort(near[keep]).astype(np.int64)
