"""Triangle decimation of a frame's mesh (thesis 2.2)."""

from __future__ import annotations

import numpy as np

__all__ = ["decimate", "check_mesh"]


def check_mesh(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate a triangle mesh and return it as ``float64`` / ``int64`` arrays.

    Parameters
    ----------
    vertices : (n, 3) float, metres
    faces : (m, 3) int
        Indices into ``vertices``.

    Raises
    ------
    ValueError
        Naming ``vertices`` or ``faces`` when a shape, value or index is wrong.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must have shape (n, 3), got {vertices.shape}")
    if not np.all(np.isfinite(vertices)):
        raise ValueError("vertices must be finite (found NaN or inf)")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must have shape (m, 3), got {faces.shape}")
    if faces.size and not np.issubdtype(faces.dtype, np.integer):
        raise ValueError(f"faces must hold integers, got dtype {faces.dtype}")
    faces = faces.astype(np.int64, copy=False)
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(
            f"faces index vertices out of range [0, {len(vertices)}): "
            f"min {faces.min()}, max {faces.max()}"
        )
    return vertices, faces


def decimate(vertices: np.ndarray, faces: np.ndarray, target_faces: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """Reduce a mesh to about ``target_faces`` triangles, keeping its shape (thesis 2.2).

    The thesis used MatLab's ``reducepatch``; here quadric error decimation
    (``trimesh.Trimesh.simplify_quadric_decimation``, fast-simplification backend) plays its
    part. Face winding, hence the side the normals face, is kept.

    Parameters
    ----------
    vertices : (n, 3) float, metres
    faces : (m, 3) int
    target_faces : int
        Wanted face count (>= 4). When ``m <= target_faces`` the mesh is returned unchanged.

    Returns
    -------
    vertices : (n', 3) float64, metres
    faces : (m', 3) int64
        ``m'`` is close to, and usually not above, ``target_faces``.
    """
    vertices, faces = check_mesh(vertices, faces)
    if isinstance(target_faces, bool) or not isinstance(target_faces, (int, np.integer)) \
            or target_faces < 4:
        raise ValueError(f"target_faces must be an integer >= 4, got {target_faces!r}")
    if len(faces) <= target_faces:
        return vertices, faces
    # Exactly planar, noise-free meshes (simulated frames without noise) give every collapse a
    # zero quadric error, and the fast-quadric algorithm then stalls far above the target (seen:
    # 110 000 faces left of 611 000 for a target of 6000, after 3 s). A deterministic dither of
    # DITHER_M, far below the sensor's resolution (2.9 mm depth steps at 1 m), breaks the ties;
    # the quadric placement moves the kept vertices by no more than that. It is applied to
    # every mesh so that a noise-free frame costs what a noisy one does (one pass, ~0.5 s).
    rng = np.random.default_rng(0)
    dithered = vertices + rng.normal(0.0, DITHER_M, vertices.shape)
    return _quadric_decimation(dithered, faces, target_faces)


#: Standard deviation of the tie-breaking dither, metres.
DITHER_M = 1e-4


def _quadric_decimation(vertices: np.ndarray, faces: np.ndarray, target_faces: int
                        ) -> tuple[np.ndarray, np.ndarray]:
    # Imported here: trimesh (and networkx behind it) is 0.4 s of ``import mapping``, and only
    # the faithful pipeline's decimation needs it (fast mode and scoring do not).
    import trimesh

    # The fast-quadric algorithm marks a mesh's border vertices once per call and collapses no
    # edge between a border and an interior vertex; a mesh riddled with one-pixel holes
    # (scattered dropout: 180 border edges per 1000 faces in a kinect-v1-real frame, 9 in a
    # real TUM frame) stalls at ~24 000 faces for a target of 6000. A second call, with the
    # borders of the reduced mesh, reaches the target (in ~20 ms), so call again while a call
    # still gets closer.
    for _ in range(MAX_DECIMATION_PASSES):
        mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
        reduced = mesh.simplify_quadric_decimation(face_count=int(target_faces))
        progressed = len(reduced.faces) < len(faces)
        vertices = np.asarray(reduced.vertices, dtype=np.float64)
        faces = np.asarray(reduced.faces, dtype=np.int64)
        if len(faces) <= target_faces * (1 + PASS_TOLERANCE) or not progressed:
            break
    return vertices, faces


#: Calls of the fast-quadric decimation at most, and how far above the target a result may stay
#: before it is called again (see :func:`_quadric_decimation`).
MAX_DECIMATION_PASSES = 4
PASS_TOLERANCE = 0.01
