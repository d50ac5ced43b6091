"""The mesh of one frame as Kinect Fusion Explorer's "Create Mesh" makes it: a TSDF volume.

The thesis's PLY files came out of Kinect Fusion Explorer (1.3.3-1.3.4), which integrates depth
into a truncated signed distance volume and extracts its zero surface. Here one frame is
integrated into such a volume, laid out as the Explorer lays it out at reset: axis-aligned with
the camera, centred on the optical axis, its near face at the minimum depth; and the surface is
extracted with ``skimage.measure.marching_cubes``.

The volume is processed in slabs of depth slices, so memory stays small at the Explorer's
default 512 x 384 x 512 voxels; slabs without a zero crossing are skipped. A voxel's signed
distance is projective (the pixel's depth minus the voxel's depth), truncated at
``truncation_m``; voxels with no reading, or farther than ``truncation_m`` behind the surface
(unseen), take no part in the extraction, so the surface ends where the readings end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kinect_model.spec import KinectSpec

__all__ = ["FusionParams", "fusion_mesh"]


@dataclass(frozen=True)
class FusionParams:
    """Settings of the reconstruction volume (Kinect Fusion Explorer's names and defaults).

    Parameters
    ----------
    voxels_per_metre : float, > 0
        "Voxels per meter" (the Explorer's default 256: 3.9 mm voxels).
    volume_voxels : (3,) tuple of int
        "Volume voxel resolution" X (right), Y (up), Z (depth); the Explorer's default
        ``(512, 384, 512)``, i.e. 2 m x 1.5 m x 2 m at 256 voxels per metre.
    near_m : float or None, metres
        Depth of the volume's near face; ``None`` puts it at the spec's ``min_range_m`` (the
        Explorer's "translate the reset pose by the minimum depth threshold").
    truncation_m : float, metres, > 0
        Truncation distance of the signed distance field. The distance is projective (along
        the optical axis), which stretches it by ``1 / tan(grazing angle)`` on a floor seen
        at a shallow angle; 6 cm keeps a band of whole voxel cubes under a floor seen at 10°
        (3.5 m away from 0.64 m high) so the floor comes out in one piece (3 cm does not).
    slab_voxels : int
        Depth slices processed at once (memory ~ 13 bytes x X x Y x slab).
    """

    voxels_per_metre: float = 256.0
    volume_voxels: tuple[int, int, int] = (512, 384, 512)
    near_m: float | None = None
    truncation_m: float = 0.06
    slab_voxels: int = 48

    def __post_init__(self) -> None:
        if not (_finite(self.voxels_per_metre) and self.voxels_per_metre > 0):
            raise ValueError(f"voxels_per_metre must be a number > 0, got "
                             f"{self.voxels_per_metre!r}")
        voxels = tuple(self.volume_voxels) if isinstance(self.volume_voxels,
                                                         (tuple, list)) else ()
        if len(voxels) != 3 or not all(isinstance(n, (int, np.integer)) and n >= 2
                                       for n in voxels):
            raise ValueError(f"volume_voxels must be 3 integers >= 2, got "
                             f"{self.volume_voxels!r}")
        object.__setattr__(self, "volume_voxels", tuple(int(n) for n in voxels))
        if self.near_m is not None and not (_finite(self.near_m) and self.near_m >= 0):
            raise ValueError(f"near_m must be a number >= 0 or None, got {self.near_m!r}")
        if not (_finite(self.truncation_m) and self.truncation_m > 0):
            raise ValueError(f"truncation_m must be a number > 0, got {self.truncation_m!r}")
        if not (isinstance(self.slab_voxels, (int, np.integer)) and self.slab_voxels >= 2):
            raise ValueError(f"slab_voxels must be an integer >= 2, got {self.slab_voxels!r}")

    def to_dict(self) -> dict:
        return {"voxels_per_metre": self.voxels_per_metre,
                "volume_voxels": list(self.volume_voxels), "near_m": self.near_m,
                "truncation_m": self.truncation_m}

    @classmethod
    def from_dict(cls, data: dict) -> "FusionParams":
        known = ("voxels_per_metre", "volume_voxels", "near_m", "truncation_m", "slab_voxels")
        kwargs = {k: data[k] for k in known if k in data}
        if "volume_voxels" in kwargs and isinstance(kwargs["volume_voxels"], list):
            kwargs["volume_voxels"] = tuple(kwargs["volume_voxels"])
        return cls(**kwargs)


def _finite(value) -> bool:
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, bool) and math.isfinite(value))


def fusion_mesh(depth: np.ndarray, spec: KinectSpec,
                params: FusionParams = FusionParams()) -> tuple[np.ndarray, np.ndarray]:
    """Integrate one depth frame into a TSDF volume and extract its surface.

    Parameters
    ----------
    depth : (H, W) float, metres along the optical axis, 0 (or NaN) = no reading
        ``(H, W) = (spec.height, spec.width)``.
    spec : KinectSpec
    params : FusionParams

    Returns
    -------
    vertices : (n, 3) float64, metres, Kinect camera frame (x right, y up, -z forward)
    faces : (m, 3) int64
        Wound counter-clockwise as seen from the sensor (normals towards it), like
        :func:`kinect_model.mesh.organized_mesh`.
    """
    from skimage.measure import marching_cubes

    depth = np.asarray(depth, dtype=np.float64)
    if depth.shape != (spec.height, spec.width):
        raise ValueError(f"depth must have shape (spec.height, spec.width) = ({spec.height}, "
                         f"{spec.width}), got {depth.shape}")
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0)
    nx, ny, nz = params.volume_voxels
    size = 1.0 / params.voxels_per_metre
    near = spec.min_range_m if params.near_m is None else params.near_m
    # voxel centres: x, y centred on the optical axis, depth from the near face
    xs = (np.arange(nx) - (nx - 1) / 2.0) * size
    ys = ((ny - 1) / 2.0 - np.arange(ny)) * size          # index j grows downwards, like rows
    zs = near + (np.arange(nz) + 0.5) * size
    trunc = params.truncation_m

    readings = depth[depth > 0]
    if readings.size == 0:
        return np.empty((0, 3)), np.empty((0, 3), dtype=np.int64)
    first, last = readings.min() - trunc, readings.max() + trunc

    vertex_parts, face_parts, offset = [], [], 0
    step = params.slab_voxels - 1                          # slabs share one slice
    for k0 in range(0, nz - 1, step):
        k1 = min(k0 + params.slab_voxels, nz)
        if zs[k1 - 1] < first or zs[k0] > last:            # no reading reaches this slab
            continue
        slab = _integrate(depth, spec, xs, ys, zs[k0:k1], trunc)
        if slab is None:
            continue
        tsdf, observed, (j0, i0) = slab
        if not observed.any():                             # readings' rays miss the slab
            continue
        if tsdf[observed].min() > 0 or tsdf[observed].max() < 0:
            continue
        verts, faces, _, _ = marching_cubes(tsdf, 0.0, mask=_whole_cubes(observed),
                                            allow_degenerate=False)
        if len(faces) == 0:
            continue
        vertex_parts.append(verts.astype(np.float64) + [k0, j0, i0])
        face_parts.append(faces.astype(np.int64) + offset)
        offset += len(verts)
    if not vertex_parts:
        return np.empty((0, 3)), np.empty((0, 3), dtype=np.int64)

    index = np.concatenate(vertex_parts)                   # (k, j, i) in voxel units
    faces = np.concatenate(face_parts)
    # slabs share a slice, whose vertices come out of both (up to float32 rounding): merge
    _, keep, inverse = np.unique(np.rint(index * 1024.0).astype(np.int64), axis=0,
                                 return_index=True, return_inverse=True)
    index = index[keep]
    faces = inverse.reshape(-1)[faces]
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
                  & (faces[:, 0] != faces[:, 2])]
    vertices = np.column_stack([
        xs[0] + index[:, 2] * size,
        ys[0] - index[:, 1] * size,
        -(zs[0] + index[:, 0] * size),
    ])
    return vertices, _orient_towards_sensor(vertices, faces)


def _integrate(depth, spec, xs, ys, zs, trunc):
    """TSDF of a slab of depth slices, cropped to the voxels the image can see.

    Returns ``(tsdf, observed, (j0, i0))``: (k, j, i) float32 and bool arrays and the offset of
    the crop in the volume, or None when no voxel of the slab projects into the image.
    """
    height, width = depth.shape
    depth = depth.astype(np.float32)
    u = np.rint(spec.cx + spec.fx * xs[None, :] / zs[:, None]).astype(np.int64)  # (k, i)
    v = np.rint(spec.cy - spec.fy * ys[None, :] / zs[:, None]).astype(np.int64)  # (k, j)
    u_ok = (u >= 0) & (u < width)
    v_ok = (v >= 0) & (v < height)
    cols, rows = np.flatnonzero(u_ok.any(axis=0)), np.flatnonzero(v_ok.any(axis=0))
    if cols.size < 2 or rows.size < 2:
        return None
    i0, i1, j0, j1 = cols[0], cols[-1] + 1, rows[0], rows[-1] + 1
    u, u_ok = np.clip(u[:, i0:i1], 0, width - 1), u_ok[:, i0:i1]
    v, v_ok = np.clip(v[:, j0:j1], 0, height - 1), v_ok[:, j0:j1]
    reading = np.empty((len(zs), j1 - j0, i1 - i0), dtype=np.float32)
    for k in range(len(zs)):                   # two 1-D gathers per slice: rows, then columns
        np.take(depth[v[k]], u[k], axis=1, out=reading[k])
    reading *= v_ok[:, :, None]
    reading *= u_ok[:, None, :]
    sdf = reading - zs.astype(np.float32)[:, None, None]
    observed = (reading > 0) & (sdf >= -trunc)
    tsdf = np.clip(sdf / np.float32(trunc), -1.0, 1.0, out=sdf)
    return tsdf, observed, (j0, i0)


def _whole_cubes(observed: np.ndarray) -> np.ndarray:
    """Cubes whose 8 corners are all observed, as marching_cubes reads its mask.

    ``mask[k, j, i]`` names the cube ``[k-1, k] x [j-1, j] x [i-1, i]`` (its last corner). A
    cube with an unobserved corner would invent a surface at the edge of the readings.
    """
    whole = np.zeros_like(observed)
    inner = observed[1:, 1:, 1:].copy()
    for dk in (0, 1):
        for dj in (0, 1):
            for di in (0, 1):
                inner &= observed[1 - dk:observed.shape[0] - dk, 1 - dj:observed.shape[1] - dj,
                                  1 - di:observed.shape[2] - di]
    whole[1:, 1:, 1:] = inner
    return whole


def _orient_towards_sensor(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Flip every face whose normal points away from the sensor (at the origin)."""
    if len(faces) == 0:
        return faces
    v0, v1, v2 = (vertices[faces[:, i]] for i in range(3))
    normals = np.cross(v1 - v0, v2 - v0)
    away = np.einsum("ij,ij->i", normals, -(v0 + v1 + v2) / 3.0) < 0
    faces = faces.copy()
    faces[away] = faces[away][:, ::-1]
    return faces
