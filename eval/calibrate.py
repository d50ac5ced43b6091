"""How hard a depth sensor is: the statistics of issue 18, measured on depth frames, and the
calibration of a noise preset to them (``floorbench calibrate``).

The statistics (:func:`measure_statistics`) are measured the same way on real and on simulated
frames, on one *reference plane* per frame:

* With camera-to-world poses and a known world up (TUM: motion capture, ``+z``), the reference
  plane is the floor: the readings whose world height is within :data:`FLOOR_BAND_M` of the
  world's floor (``z = 0``), fitted by the project's RANSAC (:func:`mapping.ransac.
  fit_plane_ransac`, its least-squares refit on the consensus set). Without them (NYU, 7-Scenes
  estimated poses) it is the frame's largest plane, fitted the same way.
* *Plane pixels*: readings within :data:`GATE_M` of the frame's plane (perpendicular distance,
  signed: the *residual*) whose local surface (a 5 x 5 window's points) faces the plane's way
  (normals within :data:`NORMAL_GATE_DEG`) and that hold a reading in their whole window: not an
  object's side standing on the floor, a crease or an edge. *Expected-plane pixels*: pixels whose ray meets the plane in front of
  the sensor, outside the registration border, that have no reading or a plane reading (a reading
  more than ``GATE_M`` in front of the plane is an occluder and not counted).

Measured (keys of the returned dict):

``autocorrelation_rows`` / ``autocorrelation_columns``
    Pearson correlation of the high-passed residuals (less their mean over a 33 x 33 window,
    :data:`HIGH_PASS_PX`, so the smooth fixed pattern measured below does not swamp the
    matching window's correlation; each divided by the sd of its 0.5-m range bin) of two plane
    pixels ``k`` = 1, 2, 4, 8 pixels apart along a row / a column, frames pooled.
``pattern_sd_px``
    The fixed pattern: the disparity residual ``f b / z - f b / z_plane`` averaged over all frames
    in 16 x 16 pixel blocks (blocks with >= 64 samples; both windows scale with the image width
    from 640); the sd of the block means, pixels of
    disparity (``* 8``: Kinect raw units).
``normal_error_deg`` / ``height_error_cm``
    With poses: the angle of the fitted floor's normal to the world up, and the plane's distance
    from the sensor minus the pose's height (median, max / mean, worst).
``disparity_plane_px``
    With poses: per frame, the plane ``offset + tilt_x x + tilt_y y`` fitted to the plane
    pixels' disparity residual against the floor the pose puts there (``x``, ``y`` about -1 to
    1 across the image); the mean and sd over the frames of each coefficient, pixels
    (:class:`kinect_model.noise.FrameTilt`). Not one of the issue's statistics: it is what the
    per-frame tilt starts from.
``normal_error_camera_deg``
    With poses: the fitted floor normal's error along the camera's x and y axes (mean and sd
    over the frames, degrees), the sd of the height error, and the gains of the per-frame
    tilt on them (degrees, cm per pixel of disparity): the per-frame tilt's mean is fitted
    to the mean errors.
``within_1p5cm_2p5_3p5``
    Share of the plane pixels at depth 2.5-3.5 m within 1.5 cm of their frame's plane.
``sd_mm``
    sd of the residual per depth band (1.8-2.5, 2.5-3.5 m and 0.5-m bins).
``invalid_by_incidence`` / ``invalid_by_range``
    Share of the expected-plane pixels without a reading, by incidence angle and by depth.
``border_share``
    The always-invalid band along the edges: per side, the columns (rows) from the edge in which
    fewer than 2 % of the pixels ever hold a reading in any frame; the share of the image.
``quantisation_mm_at_2m``
    Median gap between consecutive distinct depth values within 1.95-2.05 m.
``edge_invalid``
    Share without a reading among the pixels near a depth edge (in a 5 x 5 window the readings
    span more than 10 % of the nearest).

The dropout's structure (session 6; not among the issue's statistics, reported beside them,
:data:`BLOB_KEYS`): independent per-pixel dropout riddles a mesh with one-pixel holes where a
real Kinect loses readings in blobs, and no share of pixels shows the difference.

``invalid_blobs_per_1000``
    Connected pieces (8-neighbours) of the expected-plane pixels without a reading, per 1000
    expected-plane pixels with one, frames pooled.
``invalid_blob_px_mean``
    Their mean size, pixels (the expected-plane pixels without a reading over the pieces).
``mesh_border_per_1000_faces``
    The plane's grid mesh (:func:`grid_mesh_topology` of the plane pixels' readings, the
    other pixels blanked): edges of one triangle only per 1000 triangles, frames pooled.
``mesh_pieces_median``
    That mesh's edge-connected pieces per frame, the median over the frames.

:func:`calibrate_noise` fits a :class:`kinect_model.noise.KinectNoise` with every issue-18 part to
these statistics by simulation: each frame's plane is rendered (analytically) at the frame's real
pose through the model, the statistics measured again, and the parameters updated by the ratios
of real to simulated statistics; the registration border and the dropout's logistic curves are
fitted directly (maximum likelihood for the dropout), and the dropout's blob scale follows the
ratio of simulated to real ``invalid_blobs_per_1000`` (:func:`_blob_update`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

__all__ = ["RealFrames", "load_frames", "measure_statistics", "plane_replica_frames",
           "calibrate_noise", "fit_dropout", "real_occluders", "DROPOUT_FITS", "LAGS", "INCIDENCE_BINS_DEG", "RANGE_BINS_M",
           "SD_BANDS_M", "FLOOR_BAND_M", "GATE_M", "LAYOUTS", "summary_row_values",
           "grid_mesh_topology", "BLOB_KEYS", "MESH_JUMP_RATIO", "BLOB_START_PX",
           "BLOB_ROWS", "blob_row_values", "TABLE_INCIDENCE_EDGES_DEG", "TABLE_RANGE_EDGES_M",
           "TABLE_MIN_PIXELS", "table_counts", "fit_keep_table", "table_loss_factor"]

#: Lags of the autocorrelation, pixels.
LAGS = (1, 2, 4, 8)
#: Incidence bins of the dropout statistic, degrees.
INCIDENCE_BINS_DEG = ((0.0, 60.0), (60.0, 70.0), (70.0, 75.0), (75.0, 80.0), (80.0, 90.0))
#: Depth bins of the dropout statistic, metres.
RANGE_BINS_M = ((0.5, 2.5), (2.5, 3.5), (3.5, 4.5), (4.5, 6.0))
#: Depth bands of the residual's sd, metres.
SD_BANDS_M = ((1.8, 2.5), (2.5, 3.5))
#: Readings this close to the world floor (metres) are the floor candidates of a posed frame.
FLOOR_BAND_M = 0.12
#: Readings within this of the frame's plane (metres) are plane pixels...
GATE_M = 0.15
#: ... when their local surface's normal is within this of the plane's (degrees).
NORMAL_GATE_DEG = 25.0
#: Window of the local mean taken out of the residual before its autocorrelation, pixels.
HIGH_PASS_PX = 33
#: Block size of the fixed pattern, pixels.
PATTERN_BLOCK_PX = 16
#: The baseline assumed for the disparity of real frames (Kinect v1), metres.
BASELINE_M = 0.075
#: The dropout-structure statistics (session 6), not among the issue's.
BLOB_KEYS = ("invalid_blobs_per_1000", "invalid_blob_px_mean", "mesh_border_per_1000_faces",
             "mesh_pieces_median")
#: The grid mesh's depth-jump cut (``kinect_model.mesh.organized_mesh``'s default).
MESH_JUMP_RATIO = 0.05
#: The dropout's keep table (``floorbench calibrate --dropout table``, session 7): its bins'
#: edges in incidence (degrees) and depth (metres); the table holds one keep chance per bin at
#: the bin's centre (:class:`kinect_model.noise.GradualDropout`'s ``table_keep``). Evenly
#: spaced, so the sensor finds a pixel's cell by arithmetic (``numpy.interp`` on uneven
#: centres made the dropout 3.5x slower than the logistic curves' on a 640x480 frame).
TABLE_INCIDENCE_EDGES_DEG = tuple(2.5 * k for k in range(37))
TABLE_RANGE_EDGES_M = tuple(0.5 + 0.5 * k for k in range(16))
#: A table cell is measured (fitted to the real frames) when the real frames hold at least
#: this many expected-plane pixels in it (two of the clumped dropout's 500-pixel blobs; the
#: TUM floor's cells beyond 82.5 deg hold 1400-4900); the others lean on the logistic
#: curves (:func:`fit_keep_table`).
TABLE_MIN_PIXELS = 1000

_OPTICAL_TO_KINECT = np.diag([1.0, -1.0, -1.0])
_SD_BINS = tuple((0.5 * k, 0.5 * k + 0.5) for k in range(1, 12))

#: Folder layouts :func:`load_frames` knows: defaults per layout.
LAYOUTS = {
    "tum": {"depth_scale": 5000.0, "intrinsics": (535.4, 539.2, 320.1, 247.6), "world_up": "+z"},
    "nyu": {"depth_scale": 1000.0, "intrinsics": (518.0, 519.0, 325.5, 253.5), "world_up": None},
    "7scenes": {"depth_scale": 1000.0, "intrinsics": (585.0, 585.0, 320.0, 240.0),
                "world_up": None},
}


@dataclass(frozen=True)
class RealFrames:
    """Depth frames with their camera and (optionally) poses.

    Attributes
    ----------
    depths : tuple of (H, W) float64, metres, 0 = no reading
    spec : KinectSpec
        The camera (explicit intrinsics for real frames).
    poses : tuple of ((3, 3) float64, (3,) float64) or None
        Camera-to-world of the optical frame (x right, y down, z forward) per frame.
    world_up : (3,) float64 or None
        The world's up axis; with it the reference plane is the floor at world height 0.
    names : tuple of str
    source : str
    """

    depths: tuple
    spec: object
    poses: tuple | None
    world_up: np.ndarray | None
    names: tuple
    source: str = ""


# --------------------------------------------------------------------------------------------
# Reading


def _detect_layout(folder: Path) -> str:
    if (folder / "groundtruth_keyframes.txt").is_file() or (folder / "groundtruth.txt").is_file():
        return "tum"
    if (folder / "pose.txt").is_file():
        return "nyu"
    if any(folder.glob("frame-*.depth.png")):
        return "7scenes"
    if (folder / "depth").is_dir():
        return "tum"
    from kinect_model.errors import CaptureError

    raise CaptureError(f"{folder}: not a TUM (depth/ + groundtruth_keyframes.txt), NYU (depth/ + "
                       "pose.txt) or 7-Scenes (frame-*.depth.png) folder")


def _read_7scenes_pose(path: Path) -> tuple[np.ndarray, np.ndarray]:
    from kinect_model.importer import DepthImportError

    try:
        matrix = np.array([float(v) for v in path.read_text().split()]).reshape(4, 4)
    except ValueError:
        raise DepthImportError(f"{path}: expected a 4x4 camera-to-world matrix") from None
    return matrix[:3, :3], matrix[:3, 3]


def load_frames(real_dir: str | Path, *, layout: str | None = None,
                depth_scale: float | None = None, intrinsics: tuple | None = None,
                world_up: str | None = "layout", pgm_byte_order: str = "big",
                min_range_m: float = 0.35, max_range_m: float = 8.0,
                max_frames: int | None = None) -> RealFrames:
    """Read a folder of real depth frames (TUM, NYU or 7-Scenes layout) with its poses.

    Parameters
    ----------
    real_dir : path
    layout : {"tum", "nyu", "7scenes"}, optional
        Detected from the folder's files by default.
    depth_scale, intrinsics : optional
        ``import-depth``'s options; the layout's (:data:`LAYOUTS`) by default.
    world_up : {"+x", ..., "-z"}, None or "layout"
        The pose world's up axis; ``"layout"`` takes the layout's (TUM ``+z``, else unknown).
    pgm_byte_order : {"big", "little"}
    min_range_m, max_range_m : float, metres
        Readings outside are dropped (``import-depth``'s defaults, 0.35-8 m).
    max_frames : int, optional
        Only the first frames.

    Returns
    -------
    RealFrames
    """
    from kinect_model.importer import (WORLD_UP_AXES, DepthImportError, list_depth_images,
                                       quaternion_to_matrix, read_depth_image, read_poses)
    from kinect_model.spec import KinectSpec

    folder = Path(real_dir)
    if not folder.is_dir():
        raise DepthImportError(f"{folder}: no such folder of depth frames")
    layout = _detect_layout(folder) if layout is None else layout
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {sorted(LAYOUTS)}, got {layout!r}")
    defaults = LAYOUTS[layout]
    scale = defaults["depth_scale"] if depth_scale is None else depth_scale
    fx, fy, cx, cy = defaults["intrinsics"] if intrinsics is None else intrinsics
    up_name = defaults["world_up"] if world_up == "layout" else world_up
    if up_name is not None and up_name not in WORLD_UP_AXES:
        raise ValueError(f"world_up must be one of {sorted(WORLD_UP_AXES)}, None or 'layout', "
                         f"got {up_name!r}")
    if layout == "7scenes":
        images = sorted(folder.glob("frame-*.depth.png"))
        poses = [_read_7scenes_pose(p.with_name(p.name.replace(".depth.png", ".pose.txt")))
                 for p in images]
    else:
        images = list_depth_images(folder / "depth")
        images = sorted(images, key=lambda p: (int(re.sub(r"\D", "", p.stem) or 0), p.name))
        pose_file = next((folder / n for n in ("groundtruth_keyframes.txt", "pose.txt")
                          if (folder / n).is_file()), None)
        poses = None
        if pose_file is not None:
            poses = [(quaternion_to_matrix(q), t) for t, q in read_poses(pose_file)]
            if len(poses) < len(images):
                raise DepthImportError(f"{pose_file}: {len(poses)} poses for {len(images)} depth "
                                       "images (line k must belong to image k)")
            poses = poses[:len(images)]
    if max_frames is not None:
        images = images[:max_frames]
        poses = None if poses is None else poses[:max_frames]
    depths = []
    spec = None
    for image in images:
        depth = read_depth_image(image, depth_scale=scale, pgm_byte_order=pgm_byte_order)
        if layout == "7scenes":
            depth[depth >= 65.535 * 1000.0 / scale] = 0.0       # 65535 = no reading
        depth[(depth < min_range_m) | (depth > max_range_m)] = 0.0
        if spec is None:
            spec = KinectSpec.from_intrinsics(depth.shape[1], depth.shape[0], fx, fy, cx, cy,
                                              min_range_m=min_range_m, max_range_m=max_range_m)
        elif depth.shape != (spec.height, spec.width):
            raise DepthImportError(f"{image}: image is {depth.shape[1]}x{depth.shape[0]}, the "
                                   f"first was {spec.width}x{spec.height}")
        depths.append(depth)
    up = None if up_name is None or poses is None else np.asarray(WORLD_UP_AXES[up_name], float)
    return RealFrames(tuple(depths), spec, None if poses is None else tuple(poses), up,
                      tuple(str(p.name) for p in images), str(folder))


# --------------------------------------------------------------------------------------------
# Geometry of one frame


def _optical_rays(spec) -> np.ndarray:
    """Depth-1 rays of the optical frame (x right, y down, z forward), (H, W, 3)."""
    rays = spec.pixel_rays() @ _OPTICAL_TO_KINECT        # Kinect -> optical: flip y and z
    return rays


def _fit_reference_plane(depth: np.ndarray, rays: np.ndarray, pose, up, rng) -> np.ndarray | None:
    """``[A, B, C, D]`` of the frame's reference plane in the optical frame (normal towards the
    sensor), or None."""
    from mapping.params import RansacParams
    from mapping.ransac import fit_plane_ransac

    valid = (depth > 0) & (depth < 4.0)
    points = depth[valid][:, None] * rays[valid]
    if pose is not None and up is not None:
        rotation, t = pose
        height = points @ (rotation.T @ up) + float(t @ up)
        points = points[np.abs(height) < FLOOR_BAND_M]
    if len(points) < 500:
        return None
    sample = points[rng.choice(len(points), min(len(points), 3000), replace=False)]
    plane = fit_plane_ransac(sample, RansacParams(distance_threshold_m=0.03,
                                                  min_consensus_fraction=0.2,
                                                  max_iterations=100, max_refits=3), rng)
    if plane is None:
        return None
    # the least-squares refit on every candidate of the consensus (RANSAC saw a sample)
    from mapping.ransac import fit_plane_lstsq

    inliers = points[np.abs(points @ plane.abcd[:3] + plane.abcd[3]) < 0.03]
    return fit_plane_lstsq(inliers) if len(inliers) >= 3 else plane.abcd


def _plane_depth(abcd: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """Depth (optical z) where each pixel's ray meets the plane; 0 behind the sensor."""
    denominator = rays @ abcd[:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = -abcd[3] / denominator
    return np.where(np.isfinite(z) & (z > 0), z, 0.0)


def _incidence_deg(abcd: np.ndarray, rays: np.ndarray) -> np.ndarray:
    cos = np.abs(rays @ abcd[:3]) / np.linalg.norm(rays, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))


def _border_widths(ever_valid: np.ndarray, share: float = 0.02) -> dict:
    """Per side, the rows/columns from the edge with fewer than ``share`` ever-valid pixels."""
    columns = ever_valid.mean(axis=0)
    rows = ever_valid.mean(axis=1)

    def leading(profile):
        good = np.flatnonzero(profile >= share)
        return int(good[0]) if len(good) else len(profile)

    return {"left_px": leading(columns), "right_px": leading(columns[::-1]),
            "top_px": leading(rows), "bottom_px": leading(rows[::-1])}


def _border_mask(shape, widths: dict) -> np.ndarray:
    from kinect_model.noise import RegistrationBorder

    return RegistrationBorder(**widths, reference_height=shape[0],
                              reference_width=shape[1]).mask(shape)


def _facing_plane(depth: np.ndarray, rays: np.ndarray, normal: np.ndarray,
                  max_angle_deg: float = NORMAL_GATE_DEG) -> np.ndarray:
    """Readings whose local surface (the points of a 5 x 5 window, averaged) has a normal
    within ``max_angle_deg`` of ``normal``: the plane's own pixels, not a crease or an object
    side standing on it."""
    from scipy.ndimage import uniform_filter

    valid = depth > 0
    weight = uniform_filter(valid.astype(np.float64), size=5)
    points = np.empty(rays.shape)
    for i in range(3):
        points[..., i] = uniform_filter(np.where(valid, depth * rays[..., i], 0.0), size=5)
    points /= np.maximum(weight, 1e-9)[..., None]
    du = np.zeros(rays.shape)
    dv = np.zeros(rays.shape)
    du[:, 1:-1] = points[:, 2:] - points[:, :-2]
    dv[1:-1] = points[2:] - points[:-2]
    local = np.cross(du, dv)
    length = np.linalg.norm(local, axis=-1)
    cos = np.abs(local @ normal) / np.maximum(length, 1e-12)
    return valid & (weight > 0.99) & (length > 0) & (cos > math.cos(math.radians(max_angle_deg)))


def _high_pass(residual: np.ndarray, window: int = 33) -> np.ndarray:
    """The residual less its local mean over ``window`` pixels (NaN stays NaN): the
    short-range error the matching window correlates, without the smooth pattern."""
    from scipy.ndimage import uniform_filter

    present = np.isfinite(residual)
    weight = uniform_filter(present.astype(np.float64), size=window)
    total = uniform_filter(np.where(present, residual, 0.0), size=window)
    return np.where(present, residual - total / np.maximum(weight, 1e-9), np.nan)


def _edge_zone(depth: np.ndarray) -> np.ndarray:
    """Pixels whose 5 x 5 window holds readings more than 10 % apart."""
    from scipy.ndimage import maximum_filter, minimum_filter

    valid = depth > 0
    high = maximum_filter(np.where(valid, depth, 0.0), size=5)
    low = minimum_filter(np.where(valid, depth, np.inf), size=5)
    return np.isfinite(low) & (high > 1.1 * low)


def grid_mesh_topology(depth: np.ndarray, max_jump_ratio: float = MESH_JUMP_RATIO
                       ) -> tuple[int, int, int]:
    """Faces, border edges and pieces of a depth image's grid mesh.

    The mesh is :func:`kinect_model.mesh.organized_mesh`'s: per 2 x 2 block ``a b / c d`` the
    triangles ``(a, c, b)`` and ``(b, c, d)``, each kept when its three pixels hold readings
    within ``max_jump_ratio`` of the nearest; counted on the grid, without building it.

    Parameters
    ----------
    depth : (H, W) float, metres, 0 = no reading
    max_jump_ratio : float

    Returns
    -------
    faces : int
        Kept triangles.
    border_edges : int
        Edges of exactly one kept triangle (a hole's or the outline's).
    pieces : int
        Edge-connected pieces of kept triangles.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    depth = np.asarray(depth, dtype=np.float64)
    a, b = depth[:-1, :-1], depth[:-1, 1:]
    c, d = depth[1:, :-1], depth[1:, 1:]

    def kept(p, q, r):
        low = np.minimum(np.minimum(p, q), r)
        high = np.maximum(np.maximum(p, q), r)
        return (low > 0) & (high - low <= max_jump_ratio * low)

    first, second = kept(a, c, b), kept(b, c, d)          # (a, c, b), (b, c, d)
    rows, cols = first.shape
    index = np.arange(rows * cols * 2).reshape(rows, cols, 2)
    # shared edges: the diagonal b-c of a block; the top a-b of (a, c, b) with the bottom c-d
    # of the block above's (b, c, d); its left a-c with the right b-d of the block to the left
    pairs = [(first & second, index[..., 0], index[..., 1]),
             (first[1:] & second[:-1], index[1:, :, 0], index[:-1, :, 1]),
             (first[:, 1:] & second[:, :-1], index[:, 1:, 0], index[:, :-1, 1])]
    faces = int(first.sum() + second.sum())
    shared = sum(int(m.sum()) for m, _, _ in pairs)
    border = 3 * faces - 2 * shared
    if faces == 0:
        return 0, 0, 0
    kept_index = np.concatenate([index[..., 0][first], index[..., 1][second]])
    u = np.concatenate([i[m] for m, i, _ in pairs])
    v = np.concatenate([j[m] for m, _, j in pairs])
    # the graph of the kept triangles alone (renumbered), pieces = its components
    number = np.full(rows * cols * 2, -1, dtype=np.int64)
    number[kept_index] = np.arange(kept_index.size)
    graph = coo_matrix((np.ones(u.size, dtype=np.int8), (number[u], number[v])),
                       shape=(kept_index.size, kept_index.size))
    pieces, _ = connected_components(graph, directed=False)
    return faces, border, int(pieces)


def _invalid_blobs(missing: np.ndarray) -> int:
    """Pieces (8-neighbours) of a bool image."""
    from scipy.ndimage import label

    _, count = label(missing, structure=np.ones((3, 3), dtype=bool))
    return int(count)


def _tilt_jacobian(normal: np.ndarray, height_m: float, fb: float, spec) -> np.ndarray:
    """How a disparity offset ``c`` and tilts ``tilt_x``, ``tilt_y`` (pixels;
    :class:`kinect_model.noise.FrameTilt`) move a floor's fitted height (cm) and its normal's
    x and y components (degrees, camera frame), (3, 3): rows height, normal x, normal y;
    columns ``c``, ``tilt_x``, ``tilt_y``.

    The floor ``n . X + D = 0`` (``n`` unit, towards the sensor, ``D`` the camera's height)
    has disparity ``-f b (n . r) / D`` at the ray ``r = (x', y', 1)``; adding ``e g . r``
    (``g`` = ``e_z`` for the offset, ``e_x`` for ``tilt_x`` with ``e = tilt_x (fx / (W / 2))
    D / (f b)``, ``e_y`` likewise) gives the plane of normal ``n - e g`` (unnormalised), so to
    first order the normal moves by ``-e (g - (g . n) n)`` and the height by ``D e (g . n)``.
    """
    scales = (height_m / fb, spec.fx / (spec.width / 2.0) * height_m / fb,
              spec.fy / (spec.height / 2.0) * height_m / fb)
    jacobian = np.zeros((3, 3))
    for column, (axis, scale) in enumerate(zip((2, 0, 1), scales)):
        g = np.zeros(3)
        g[axis] = 1.0
        along = float(g @ normal)
        turn = -scale * (g - along * normal)
        jacobian[:, column] = (100.0 * height_m * scale * along, math.degrees(turn[0]),
                               math.degrees(turn[1]))
    return jacobian


def _disparity_plane(depth: np.ndarray, on_plane: np.ndarray, true_abcd: np.ndarray,
                     rays: np.ndarray, fb: float, spec) -> tuple[float, float, float] | None:
    """The plane ``offset + tilt_x x + tilt_y y`` (pixels; ``x = (u - cx) / (W / 2)``,
    ``y = (v - cy) / (H / 2)``) least-squares fitted to the disparity residual ``f b / z -
    f b / z_true`` of the plane pixels, ``z_true`` the depth of the plane the pose puts there
    (:class:`kinect_model.noise.FrameTilt`'s parameters, per frame), or None with fewer than
    500 pixels."""
    z_true = _plane_depth(true_abcd, rays)
    ok = on_plane & (z_true > 0)
    if ok.sum() < 500:
        return None
    v, u = np.nonzero(ok)
    x = (u - spec.cx) / (spec.width / 2.0)
    y = (v - spec.cy) / (spec.height / 2.0)
    residual = fb / depth[ok] - fb / z_true[ok]
    design = np.column_stack([np.ones(x.size), x, y])
    coefficients, *_ = np.linalg.lstsq(design, residual, rcond=None)
    return tuple(float(c) for c in coefficients)


# --------------------------------------------------------------------------------------------
# The statistics


def measure_statistics(frames: RealFrames, *, rng=0, planes: list | None = None,
                       border: dict | None = None, occluded: list | None = None) -> dict:
    """The issue-18 statistics of a set of depth frames (see the module docstring).

    Parameters
    ----------
    frames : RealFrames
    rng : Generator, int or None
        RANSAC's random stream.
    planes : list of (4,) float or None, optional
        The reference planes (optical frame), to measure on given planes (``None`` entries are
        fitted); fitted for every frame by default.
    border : dict, optional
        The registration border's widths (``left_px`` ...); measured from the frames by default.
    occluded : list of (H, W) bool or None, optional
        Per frame, pixels left out of the expected-plane pixels (the dropout statistics): where
        the real frame saw something in front of its plane that a replica lacks
        (:func:`real_occluders`), so real and simulated dropout count the same pixels.

    Returns
    -------
    dict
        The statistics (JSON-ready floats and lists), plus ``"planes"`` (the reference planes,
        lists), ``"curves"`` (sd vs depth, dropout vs incidence, autocorrelation vs lag up to
        8 px) and ``"pattern_blocks_px"`` (the block-mean image, NaN where too few samples).
    """
    rng = np.random.default_rng(rng)
    spec = frames.spec
    shape = (spec.height, spec.width)
    rays = _optical_rays(spec)
    fb = spec.fx * BASELINE_M
    ever_valid = np.zeros(shape, dtype=bool)
    for depth in frames.depths:
        ever_valid |= depth > 0
    widths = _border_widths(ever_valid) if border is None else dict(border)
    inner = ~_border_mask(shape, widths)

    scale = spec.width / 640.0               # the windows are set for 640x480; others scale
    block = max(2, int(round(PATTERN_BLOCK_PX * scale)))
    window = max(3, 2 * int(round(HIGH_PASS_PX * scale / 2)) + 1)
    by, bx = -(-shape[0] // block), -(-shape[1] // block)
    pattern_sum = np.zeros((by, bx))
    pattern_n = np.zeros((by, bx))
    block_index = ((np.arange(shape[0]) // block)[:, None] * bx
                   + (np.arange(shape[1]) // block)[None, :])
    residuals, depths_kept, inc_all, z_all, invalid_all, rho2_all = [], [], [], [], [], []
    from kinect_model.noise import image_radius2

    rho2 = image_radius2(spec)
    highpass = []
    normal_errors, height_errors, fitted = [], [], []
    disparity_planes, camera_errors, jacobians = [], [], []
    edge_total = edge_invalid = 0
    # the dropout's structure: blobs without a reading, the plane's mesh (session 6)
    blob_count = blob_pixels = blob_valid = 0
    mesh_faces = mesh_border = 0
    mesh_pieces = []
    levels = []
    max_lag = 8
    for k, depth in enumerate(frames.depths):
        pose = None if frames.poses is None else frames.poses[k]
        abcd = None if planes is None or planes[k] is None else np.asarray(planes[k], float)
        if abcd is None:
            abcd = _fit_reference_plane(depth, rays, pose, frames.world_up, rng)
        fitted.append(None if abcd is None else [float(v) for v in abcd])
        valid = depth > 0
        zone = _edge_zone(depth) & inner
        edge_total += int(zone.sum())
        edge_invalid += int((zone & ~valid).sum())
        near2 = depth[(depth > 1.95) & (depth < 2.05)]
        if near2.size:
            levels.append(np.unique(np.round(near2, 7)))
        if abcd is None:
            continue
        signed = np.where(valid, (depth[..., None] * rays) @ abcd[:3] + abcd[3], np.nan)
        on_plane = (valid & (np.abs(signed) < GATE_M) & inner
                    & _facing_plane(depth, rays, abcd[:3]))
        residual = np.where(on_plane, signed, np.nan)
        z_plane = _plane_depth(abcd, rays)
        incidence = _incidence_deg(abcd, rays)
        near_plane = valid & (np.abs(signed) < GATE_M)
        expected = (z_plane > 0.5) & (z_plane < 8.0) & inner & (~valid | near_plane)
        if occluded is not None and occluded[k] is not None:
            expected &= ~np.asarray(occluded[k], dtype=bool)
        missing = expected & ~valid
        blob_count += _invalid_blobs(missing)
        blob_pixels += int(missing.sum())
        blob_valid += int((expected & valid).sum())
        faces, border_edges, pieces = grid_mesh_topology(np.where(expected & valid, depth, 0.0))
        mesh_faces += faces
        mesh_border += border_edges
        mesh_pieces.append(pieces)
        inc_all.append(incidence[expected])
        rho2_all.append(rho2[expected])
        z_all.append(z_plane[expected])
        invalid_all.append(~valid[expected])
        residuals.append(residual)
        highpass.append(_high_pass(residual, window))
        depths_kept.append(np.where(on_plane, depth, np.nan))
        disparity = np.where(on_plane & (z_plane > 0),
                             fb / np.where(valid, depth, 1.0) - fb / np.where(z_plane > 0,
                                                                              z_plane, 1.0),
                             np.nan)
        ok = np.isfinite(disparity)
        np.add.at(pattern_sum.reshape(-1), block_index[ok], disparity[ok])
        np.add.at(pattern_n.reshape(-1), block_index[ok], 1.0)
        if pose is not None and frames.world_up is not None:
            rotation, t = pose
            normal_world = rotation @ abcd[:3]
            up = frames.world_up
            normal_errors.append(math.degrees(math.acos(min(1.0, abs(float(normal_world @ up))))))
            height_errors.append(100.0 * (abcd[3] - float(t @ up)))
            true_normal = rotation.T @ up                      # optical frame, to the sensor
            coefficients = _disparity_plane(depth, on_plane, np.array(
                [*true_normal, float(t @ up)]), rays, fb, spec)
            if coefficients is not None:
                disparity_planes.append(coefficients)
            # the fitted normal's error along the camera's x and y (radians, small angles):
            # what a disparity tilt along the image's x and y turns the floor by
            towards = abcd[:3] if abcd[3] >= 0 else -abcd[:3]
            camera_errors.append((float(towards[0] - true_normal[0]),
                                  float(towards[1] - true_normal[1]), float(t @ up),
                                  *(float(v) for v in true_normal)))
            jacobians.append(_tilt_jacobian(true_normal, float(t @ up), fb, spec))

    out: dict = {"n_frames": len(frames.depths), "n_frames_with_plane":
                 sum(p is not None for p in fitted), "planes": fitted, "border": widths,
                 "border_share": float(1.0 - inner.mean())}
    out["edge_invalid"] = edge_invalid / edge_total if edge_total else None
    gaps = [np.diff(v) for v in levels if len(v) > 1]
    gaps = np.concatenate(gaps) if gaps else np.zeros(0)
    gaps = gaps[gaps > 1e-4]
    out["quantisation_mm_at_2m"] = float(1000 * np.median(gaps)) if gaps.size else None
    if not residuals:
        return out
    residual = np.stack(residuals)
    depth_on = np.stack(depths_kept)
    # residual sd per depth bin, and the standardised residual for the autocorrelation
    fine = np.stack(highpass)
    sd_curve = []
    standard = np.full(residual.shape, np.nan)
    for low, high in _SD_BINS:
        sel = (depth_on >= low) & (depth_on < high)
        n = int(sel.sum())
        sd = float(np.nanstd(residual[sel])) if n >= 200 else None
        sd_curve.append({"low_m": low, "high_m": high, "n": n,
                         "sd_mm": None if sd is None else 1000 * sd})
        fine_sd = float(np.nanstd(fine[sel])) if n >= 200 else 0.0
        if fine_sd > 0:
            standard[sel] = fine[sel] / fine_sd
    auto = {}
    present = np.isfinite(standard)
    zeroed = np.where(present, standard, 0.0).astype(np.float32)
    squared = zeroed * zeroed
    mask = present.astype(np.float32)
    for axis, key in ((2, "rows"), (1, "columns")):
        values = []
        for lag in range(1, max_lag + 1):
            head = [slice(None)] * 3
            tail = [slice(None)] * 3
            head[axis], tail[axis] = slice(None, -lag), slice(lag, None)
            head, tail = tuple(head), tuple(tail)
            both = mask[head] * mask[tail]
            n = float(both.sum(dtype=np.float64))
            if n < 100:
                values.append(None)
                continue
            # Pearson over the pairs where both residuals exist (each standardised already)
            a_sum = float((zeroed[head] * both).sum(dtype=np.float64))
            b_sum = float((zeroed[tail] * both).sum(dtype=np.float64))
            ab = float((zeroed[head] * zeroed[tail]).sum(dtype=np.float64))
            aa = float((squared[head] * both).sum(dtype=np.float64))
            bb = float((squared[tail] * both).sum(dtype=np.float64))
            cov = ab / n - (a_sum / n) * (b_sum / n)
            var = (aa / n - (a_sum / n) ** 2) * (bb / n - (b_sum / n) ** 2)
            values.append(float(cov / math.sqrt(var)) if var > 0 else None)
        auto[key] = values
    out["autocorrelation_rows"] = [auto["rows"][lag - 1] for lag in LAGS]
    out["autocorrelation_columns"] = [auto["columns"][lag - 1] for lag in LAGS]
    out["sd_mm"] = {}
    for low, high in SD_BANDS_M:
        sel = (depth_on >= low) & (depth_on < high)
        out["sd_mm"][f"{low:g}-{high:g}"] = (1000 * float(np.nanstd(residual[sel]))
                                            if sel.sum() >= 200 else None)
    sel = (depth_on >= 2.5) & (depth_on < 3.5)
    out["within_1p5cm_2p5_3p5"] = (float(np.mean(np.abs(residual[sel]) < 0.015))
                                  if sel.sum() >= 200 else None)
    inc = np.concatenate(inc_all)
    zz = np.concatenate(z_all)
    bad = np.concatenate(invalid_all)

    def shares(values, bins):
        result = []
        for low, high in bins:
            sel = (values >= low) & (values < high)
            result.append({"low": low, "high": high, "n": int(sel.sum()),
                           "invalid": float(bad[sel].mean()) if sel.sum() >= 200 else None})
        return result

    out["invalid_blobs_per_1000"] = 1000.0 * blob_count / blob_valid if blob_valid else None
    out["invalid_blob_px_mean"] = blob_pixels / blob_count if blob_count else None
    out["mesh_border_per_1000_faces"] = 1000.0 * mesh_border / mesh_faces if mesh_faces else None
    out["mesh_pieces_median"] = float(np.median(mesh_pieces)) if mesh_pieces else None
    out["invalid_by_incidence"] = shares(inc, INCIDENCE_BINS_DEG)
    out["invalid_by_range"] = shares(zz, RANGE_BINS_M)
    out["invalid_table"] = table_counts(inc, zz, bad)
    means = np.where(pattern_n >= max(8, block * block // 4), pattern_sum / np.maximum(pattern_n, 1), np.nan)
    out["pattern_sd_px"] = float(np.nanstd(means)) if np.isfinite(means).sum() > 4 else None
    out["pattern_blocks_px"] = [[None if not math.isfinite(v) else float(v) for v in row]
                                for row in means]
    if normal_errors:
        out["normal_error_deg"] = {"median": float(np.median(normal_errors)),
                                   "max": float(np.max(normal_errors))}
        out["height_error_cm"] = {"mean": float(np.mean(height_errors)),
                                  "worst": float(np.max(np.abs(height_errors))),
                                  "per_frame": [float(v) for v in height_errors]}
    if len(disparity_planes) >= 3:
        planes_px = np.array(disparity_planes)
        out["disparity_plane_px"] = {
            key: {"mean": float(planes_px[:, i].mean()), "sd": float(planes_px[:, i].std())}
            for i, key in enumerate(("offset", "tilt_x", "tilt_y"))}
        out["disparity_plane_px"]["per_frame"] = [[float(v) for v in row] for row in planes_px]
    if len(camera_errors) >= 3:
        errors = np.array(camera_errors)
        heights = np.array(height_errors)
        jacobian = np.mean(jacobians, axis=0)
        out["normal_error_camera_deg"] = {
            "x": {"mean": math.degrees(errors[:, 0].mean()),
                  "sd": math.degrees(errors[:, 0].std())},
            "y": {"mean": math.degrees(errors[:, 1].mean()),
                  "sd": math.degrees(errors[:, 1].std())},
            "height_cm_sd": float(heights.std()),
            "jacobian": [[float(v) for v in row] for row in jacobian],
            "gain_deg_per_px": {
                "x": float(jacobian[1, 1]), "y": float(jacobian[2, 2]),                "offset_cm": float(jacobian[0, 0])}}
    out["curves"] = {
        "sd_vs_depth": sd_curve,
        "autocorrelation_rows": auto["rows"], "autocorrelation_columns": auto["columns"],
        "invalid_vs_incidence": shares(inc, tuple((a, a + 2.5) for a in np.arange(40, 90, 2.5))),
        "invalid_vs_range": shares(zz, tuple((a, a + 0.5) for a in np.arange(0.5, 8.0, 0.5))),
    }
    # the dropout samples, kept (subsampled) for the maximum-likelihood fit
    take = rng.choice(len(inc), min(len(inc), 200000), replace=False)
    out["_dropout_samples"] = (inc[take], zz[take], bad[take], np.concatenate(rho2_all)[take])
    return out


def _table_cells(incidence_deg: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The keep table's cell (row-major over :data:`TABLE_INCIDENCE_EDGES_DEG` x
    :data:`TABLE_RANGE_EDGES_M`) of each pixel, (n,) int64, -1 outside the table."""
    rows = np.searchsorted(TABLE_INCIDENCE_EDGES_DEG, incidence_deg, side="right") - 1
    columns = np.searchsorted(TABLE_RANGE_EDGES_M, z, side="right") - 1
    n_rows, n_columns = len(TABLE_INCIDENCE_EDGES_DEG) - 1, len(TABLE_RANGE_EDGES_M) - 1
    inside = (rows >= 0) & (rows < n_rows) & (columns >= 0) & (columns < n_columns)
    return np.where(inside, rows * n_columns + columns, -1)


def table_counts(incidence_deg: np.ndarray, z: np.ndarray, invalid: np.ndarray) -> dict:
    """The expected-plane pixels and those without a reading per keep-table cell.

    Parameters
    ----------
    incidence_deg, z : (n,) float, degrees / metres (the plane's depth at the pixel)
    invalid : (n,) bool

    Returns
    -------
    dict
        ``incidence_edges_deg``, ``range_edges_m`` (:data:`TABLE_INCIDENCE_EDGES_DEG`,
        :data:`TABLE_RANGE_EDGES_M`), ``n`` and ``invalid``: (rows, columns) lists of ints.
    """
    shape = (len(TABLE_INCIDENCE_EDGES_DEG) - 1, len(TABLE_RANGE_EDGES_M) - 1)
    cells = _table_cells(np.asarray(incidence_deg, float), np.asarray(z, float))
    inside = cells >= 0
    size = shape[0] * shape[1]
    n = np.bincount(cells[inside], minlength=size).reshape(shape)
    bad = np.bincount(cells[inside], weights=np.asarray(invalid, bool)[inside].astype(float),
                      minlength=size).reshape(shape)
    return {"incidence_edges_deg": list(TABLE_INCIDENCE_EDGES_DEG),
            "range_edges_m": list(TABLE_RANGE_EDGES_M),
            "n": n.astype(int).tolist(), "invalid": np.rint(bad).astype(int).tolist()}


def _table_centres() -> tuple[tuple, tuple]:
    edges_i, edges_z = TABLE_INCIDENCE_EDGES_DEG, TABLE_RANGE_EDGES_M
    return (tuple(0.5 * (a + b) for a, b in zip(edges_i, edges_i[1:])),
            tuple(0.5 * (a + b) for a, b in zip(edges_z, edges_z[1:])))


#: The keep table's fit (:func:`fit_keep_table`): the weight of the first differences between
#: neighbouring cells and of the pull towards the logistic curves, each per real pixel of the
#: fit. Chosen on the TUM sample's pixels (the table's expected shares against the real
#: ones, invalid at 70-75 / 75-80 / > 80 deg and 3.5-4.5 / 4.5-6 m): 1e-4 and 1e-6 give
#: 13.8 / 49.3 / 47.3 / 39.0 / 59.2 % against the real 13.8 / 49.9 / 45.4 / 39.5 / 59.8; a
#: prior of 1e-5 pulls the empty grazing rows towards the curves' 0 and the > 80 deg bin to
#: 49.2 %; smoothness 1e-5 gives a rough table (steps of 0.73 between neighbours against
#: 0.32), 1e-3 smooths the 75-80 deg rise away (46.5 %). Without them the fit is a
#: checkerboard (0.21 beside 1.0): on a floor the pixels lie along a narrow band of the table
#: (incidence and range rise together), so the cells off the band are barely determined.
TABLE_SMOOTHNESS = 1e-4
TABLE_PRIOR = 1e-6
#: The pull towards the curves in the cells the real frames did not measure (fewer than
#: :data:`TABLE_MIN_PIXELS`): there the curves are the model. With the weak pull alone the
#: smoothness carried the TUM floor's band into the empty cells: frontal surfaces (walls, 0-40
#: deg) kept 0.83-0.89 of their readings against the curves' 0.96, and the floor within 1 m
#: at 40-50 deg 0.41-0.55, which took exp2 from 5.37 to 9.46 cm.
TABLE_EMPTY_PRIOR = 1e-2


def _bilinear_design(inc: np.ndarray, z: np.ndarray, centres_i: tuple, centres_z: tuple):
    """The (n, cells) sparse matrix of each pixel's bilinear weights on the table's cells
    (row-major), the interpolation of :func:`kinect_model.noise.table_keep_probability`."""
    from scipy.sparse import csr_matrix

    from kinect_model.noise import _bilinear_axis

    i0, i1, ti = _bilinear_axis(np.asarray(inc, float), centres_i)
    j0, j1, tj = _bilinear_axis(np.asarray(z, float), centres_z)
    columns = len(centres_z)
    cells = np.concatenate([i0 * columns + j0, i0 * columns + j1, i1 * columns + j0,
                            i1 * columns + j1])
    values = np.concatenate([(1 - ti) * (1 - tj), (1 - ti) * tj, ti * (1 - tj), ti * tj])
    rows = np.tile(np.arange(len(inc)), 4)
    return csr_matrix((values, (rows, cells)), shape=(len(inc), len(centres_i) * columns))


def _difference_operator(rows: int, columns: int):
    """The (pairs, cells) sparse first differences between each cell and its right and lower
    neighbour (row-major cells)."""
    from scipy.sparse import csr_matrix

    index = np.arange(rows * columns).reshape(rows, columns)
    left = np.concatenate([index[:, :-1].ravel(), index[:-1, :].ravel()])
    right = np.concatenate([index[:, 1:].ravel(), index[1:, :].ravel()])
    pair = np.arange(left.size)
    return csr_matrix((np.r_[np.ones(left.size), -np.ones(left.size)],
                       (np.r_[pair, pair], np.r_[left, right])),
                      shape=(left.size, rows * columns))


def fit_keep_table(samples: tuple, counts: dict, logistic: dict, *,
                   loss_factor: np.ndarray | None = None,
                   smoothness: float = TABLE_SMOOTHNESS, prior: float = TABLE_PRIOR,
                   empty_prior: float = TABLE_EMPTY_PRIOR,
                   min_pixels: int = TABLE_MIN_PIXELS) -> dict:
    """The dropout's keep table fitted to the real frames' expected-plane pixels.

    A bounded (0 to 1) least-squares fit of the table's bilinear interpolant
    (:func:`kinect_model.noise.table_keep_probability`, linear in the cells) to the pixels'
    kept indicator (1 with a reading), with two penalties per pixel of the fit:
    ``smoothness`` on the first differences between neighbouring cells and ``prior`` on each
    cell's distance from the logistic curves' chance at its centre (``logistic``,
    :func:`fit_dropout`'s fields, base rate included): ``prior`` in the *measured* cells (at
    least ``min_pixels`` real pixels, ``counts["n"]``), ``empty_prior`` in the others, which
    so fall back to the curves (on the TUM sample: frontal surfaces, the floor beyond the
    band the hand-held camera saw, beyond 85 deg), joined to the measured ones smoothly.

    Parameters
    ----------
    samples : (incidence_deg (n,), depth_m (n,), invalid (n,) bool[, ...])
        The real pixels (``measure_statistics``'s ``_dropout_samples``, a subsample).
    counts : dict
        :func:`table_counts` of the real frames (all their pixels).
    logistic : dict
        The logistic curves (``incidence50_deg`` ... ``base_probability``).
    loss_factor : (rows, columns) float, optional
        Per cell, what the other losses (depth edges, shadows, the range cut) do to the
        kept share (:func:`table_loss_factor`): the pixels' targets are divided by it. 1 by
        default.
    smoothness, prior, empty_prior : float, >= 0
        :data:`TABLE_SMOOTHNESS`, :data:`TABLE_PRIOR`, :data:`TABLE_EMPTY_PRIOR`.
    min_pixels : int

    Returns
    -------
    dict
        ``table_incidence_deg``, ``table_range_m`` (the cells' centres), ``table_keep``
        ((rows, columns) tuples, rounded to 1e-5) for :class:`kinect_model.noise.
        GradualDropout`, and ``measured`` ((rows, columns) bool lists).
    """
    from scipy.optimize import lsq_linear
    from scipy.sparse import diags, vstack

    from kinect_model.noise import GradualDropout

    inc, z, bad = (np.asarray(a) for a in samples[:3])
    centres_i, centres_z = _table_centres()
    rows, columns = len(centres_i), len(centres_z)
    ii, zz = np.meshgrid(centres_i, centres_z, indexing="ij")
    curves = GradualDropout(**logistic).keep_probability(zz, np.radians(ii)).ravel()
    target = (~bad.astype(bool)).astype(float)
    if loss_factor is not None:
        cells = _table_cells(inc, z)
        factor = np.asarray(loss_factor, dtype=float).ravel()
        target = target / np.where(cells >= 0, factor[np.maximum(cells, 0)], 1.0)
    n = max(len(inc), 1)
    measured = np.asarray(counts["n"], dtype=float) >= min_pixels
    # the pull towards the curves: weak where the real frames measured the cell, strong
    # where they did not (there the curves are the model, not the neighbours' values),
    # except beyond the steepest incidence measured, where the smoothness carries the last
    # measured row on (the curves would drop everything there, which the real frames do not
    # do as far as they reach: 45 % lost beyond 80 deg on the TUM sample)
    weight = np.where(measured, prior, empty_prior)
    rows_measured = np.flatnonzero(measured.any(axis=1))
    if rows_measured.size:
        weight[rows_measured[-1] + 1:] = prior
    pull = np.sqrt(weight.ravel() * n)
    differences = _difference_operator(rows, columns)
    design = vstack([_bilinear_design(inc, z, centres_i, centres_z),
                     math.sqrt(smoothness * n) * differences,
                     diags(pull, format="csr")]).tocsr()
    b = np.concatenate([target, np.zeros(differences.shape[0]), pull * curves])
    # the same bounded least squares through its normal equations: ||A x - b||^2 is
    # ||R x - R^-T A^T b||^2 plus a constant, R the Cholesky factor of A^T A (cells x
    # cells, positive definite with the prior), so the bounded solve has one row per cell
    # instead of one per pixel (seconds -> milliseconds)
    normal = (design.T @ design).toarray()
    upper = np.linalg.cholesky(normal).T
    rhs = np.linalg.solve(upper.T, design.T @ b)
    solution = lsq_linear(upper, rhs, bounds=(0.0, 1.0), method="bvls")
    table = np.clip(np.round(solution.x.reshape(rows, columns), 5), 0.0, 1.0)
    return {"table_incidence_deg": centres_i, "table_range_m": centres_z,
            "table_keep": tuple(tuple(float(v) for v in row) for row in table),
            "measured": measured.tolist()}


#: The most :func:`table_loss_factor` moves a cell's chance by (a factor either way).
_TABLE_STEP = 2.0
#: The fewest pixels a cell needs on both sides for :func:`table_loss_factor` (the far
#: floor's cells beyond 80 deg hold 1000-5000 on the TUM sample and lose there what the range
#: cut and the far noise add; the rounds' average over seeds evens out their draws).
TABLE_FACTOR_MIN_PIXELS = TABLE_MIN_PIXELS


def table_loss_factor(dropout, real: dict, sim: dict, *,
                      min_pixels: int = TABLE_FACTOR_MIN_PIXELS) -> np.ndarray:
    """Per keep-table cell, the simulated kept share over the one the table itself gives
    the real pixels: what the other losses (depth edges, including the rims of the table's
    own holes, shadows, the range cut) and the draws change.

    Parameters
    ----------
    dropout : GradualDropout
        With its ``table_keep``: the model ``sim`` was simulated with.
    real, sim : dict
        :func:`measure_statistics` of the real frames (its ``invalid_table`` and the pixels
        ``_dropout_samples``) and of the simulated ones (``invalid_table``).
    min_pixels : int
        Cells with fewer pixels on either side get 1.

    Returns
    -------
    (rows, columns) float64
        Within a factor :data:`_TABLE_STEP` of 1. :func:`calibrate_noise` averages it over
        rounds simulated with other seeds and fits the table again with the real pixels'
        targets divided by it (:func:`fit_keep_table`), so the table times the other losses
        keeps the real share in each cell.

    Why other seeds: with the clumped dropout (blobs of some 500 pixels) a cell of the far
    floor holds only some tens of blobs, and its simulated share changes by up to 7 points from
    one seed to another (4.5-6 m: 60 % with seed 0, 67 % with seed 1): the ratio on one seed
    fits that seed's draws, not the model.
    """
    from kinect_model.noise import table_keep_probability

    r, m = real["invalid_table"], sim["invalid_table"]
    inc, z = (np.asarray(v, float) for v in real["_dropout_samples"][:2])
    shape = np.asarray(r["n"]).shape
    cells = _table_cells(inc, z)
    inside = cells >= 0
    keep = table_keep_probability(dropout, inc, z)
    expected = np.bincount(cells[inside], weights=keep[inside], minlength=shape[0] * shape[1])
    count = np.bincount(cells[inside], minlength=shape[0] * shape[1])
    expected = (expected / np.maximum(count, 1)).reshape(shape)
    n_real, n_sim = np.asarray(r["n"], float), np.asarray(m["n"], float)
    kept_sim = (n_sim - np.asarray(m["invalid"], float)) / np.maximum(n_sim, 1.0)
    use = (n_real >= min_pixels) & (n_sim >= min_pixels) & (expected > 0)
    return np.where(use, np.clip(kept_sim / np.where(use, expected, 1.0), 1.0 / _TABLE_STEP,
                                 _TABLE_STEP), 1.0)


def real_occluders(frames: RealFrames, planes: list) -> list:
    """Per frame, the readings that are not on the frame's plane (more than :data:`GATE_M`
    off it: an object, a wall), (H, W) bool, or None without a plane.

    A replica holds only part of the real scene (the TUM replica: the floor and the cabinet;
    the plane replica: the plane alone), so where the real frame saw something else the
    simulated frame sees floor, which drops out at far range and grazing incidence where the
    real floor was hidden. Passed as ``occluded`` to :func:`measure_statistics` for the
    simulated frames, it lets both count dropout on the same pixels."""
    rays = _optical_rays(frames.spec)
    out = []
    for depth, abcd in zip(frames.depths, planes):
        if abcd is None:
            out.append(None)
            continue
        abcd = np.asarray(abcd, dtype=np.float64)
        valid = depth > 0
        signed = (depth[..., None] * rays) @ abcd[:3] + abcd[3]
        out.append(valid & (np.abs(signed) >= GATE_M))
    return out


# --------------------------------------------------------------------------------------------
# Simulated frames of the same planes


def plane_replica_frames(frames: RealFrames, planes: list, noise, *, seed: int = 0,
                         spec=None) -> RealFrames:
    """Each frame's plane seen through ``noise`` from the frame's own pose: the replica of a
    frame is its reference plane alone (no occluders, the projector sees all of it).

    Parameters
    ----------
    frames : RealFrames
        Poses and camera; the depths are not used.
    planes : list of (4,) float or None
        Per frame, ``[A, B, C, D]`` in the optical frame (None: an empty frame).
    noise : NoiseModel
    seed : int
        Frame ``k`` draws from ``default_rng([seed, k])`` (as ``write_capture``).
    spec : KinectSpec, optional
        The simulated sensor (``frames.spec`` by default).

    Returns
    -------
    RealFrames
        Same poses and world up, the simulated depths (float64).
    """
    spec = frames.spec if spec is None else spec
    rays = _optical_rays(spec)
    lit = np.ones((spec.height, spec.width), dtype=bool)
    depths = []
    for k, abcd in enumerate(planes):
        if abcd is None:
            depths.append(np.zeros((spec.height, spec.width)))
            continue
        abcd = np.asarray(abcd, dtype=np.float64)
        ideal = _plane_depth(abcd, rays)
        ideal[(ideal < spec.min_range_m) | (ideal > spec.max_range_m)] = 0.0
        normal_kinect = _OPTICAL_TO_KINECT @ abcd[:3]
        normals = np.where((ideal > 0)[..., None], normal_kinect, 0.0)
        noisy = noise.apply(ideal, np.random.default_rng([seed, k]), spec=spec,
                            normals=normals, projector_visible=lit & (ideal > 0))
        depths.append(np.asarray(noisy, dtype=np.float64))
    return replace(frames, depths=tuple(depths))


# --------------------------------------------------------------------------------------------
# Calibration


def fit_dropout(samples: tuple, *, start: tuple = (78.0, 2.0, 5.0, 0.8, 0.02)) -> dict:
    """The gradual dropout's parameters by maximum likelihood.

    Parameters
    ----------
    samples : (incidence_deg (n,), depth_m (n,), invalid (n,) bool[, rho2 (n,)])
        With the pixels' squared image radius ``rho2`` (1 at the corners,
        :func:`kinect_model.noise.image_radius2`) the angle's ceiling and the corner fall-off
        are fitted too.
    start : (incidence50, width, range50, range_width, base)

    Returns
    -------
    dict
        ``incidence50_deg``, ``incidence_width_deg``, ``range50_m``, ``range_width_m``,
        ``base_probability`` (:class:`kinect_model.noise.GradualDropout`'s fields), and with
        ``rho2`` also ``incidence_ceiling``, ``corner50``, ``corner_width``.
    """
    from scipy.optimize import minimize
    from scipy.special import expit

    inc, z, bad = (np.asarray(a) for a in samples[:3])
    bad = bad.astype(np.float64)
    if len(samples) >= 4:
        # the full model by its gradient from ``start`` (no 5-parameter pass first)
        first = dict(zip(("incidence50_deg", "incidence_width_deg", "range50_m",
                          "range_width_m", "base_probability"), (float(v) for v in start)))
        return _fit_dropout_full(inc, z, bad, np.asarray(samples[3], dtype=np.float64), first)

    def unpack(x):
        return (x[0], math.exp(x[1]), x[2], math.exp(x[3]), float(expit(x[4])))

    def nll(x):
        i50, iw, r50, rw, base = unpack(x)
        keep = (1 - expit((inc - i50) / iw)) * (1 - expit((z - r50) / rw)) * (1 - base)
        keep = np.clip(keep, 1e-9, 1 - 1e-9)
        return -float(np.sum(bad * np.log1p(-keep) + (1 - bad) * np.log(keep)))

    x0 = np.array([start[0], math.log(start[1]), start[2], math.log(start[3]),
                   math.log(start[4] / (1 - start[4]))])
    result = minimize(nll, x0, method="Nelder-Mead",
                      options={"maxiter": 2000, "xatol": 1e-4, "fatol": 1e-3})
    i50, iw, r50, rw, base = unpack(result.x)
    out = {"incidence50_deg": float(np.clip(i50, 0.0, 180.0)),
           "incidence_width_deg": float(iw), "range50_m": float(max(r50, 0.0)),
           "range_width_m": float(rw), "base_probability": float(base)}
    return out


def _fit_dropout_full(inc, z, bad, rho2, first: dict) -> dict:
    """:func:`fit_dropout` with the angle's ceiling and the corner fall-off: maximum
    likelihood by L-BFGS-B with the analytic gradient, started from ``first`` (the
    5-parameter curve's fields) with a ceiling near 1 and the corners' 50 % at rho2 0.8."""
    from scipy.optimize import minimize
    from scipy.special import expit, log_expit

    def unpack_full(x):
        return (x[0], math.exp(x[1]), x[2], math.exp(x[3]), float(expit(x[4])),
                float(expit(x[5])), x[6], math.exp(x[7]))

    n = len(bad)

    def nll_and_gradient(x):
        i50, iw, r50, rw, base, ceiling, c50, cw = unpack_full(x)
        a, b, e = (inc - i50) / iw, (r50 - z) / rw, (c50 - rho2) / cw
        sa, sb, se = expit(a), expit(b), expit(e)
        angle = 1.0 - ceiling * sa
        log_keep = np.minimum(np.log(np.maximum(angle, 1e-300)) + log_expit(b) + log_expit(e)
                              + math.log1p(-base), -1e-12)
        keep = np.exp(log_keep)
        value = -float(np.sum(bad * np.log(-np.expm1(log_keep)) + (1 - bad) * log_keep)) / n
        g = (bad * keep / (1.0 - keep) - (1.0 - bad)) / n      # d value / d log_keep
        d_angle_a = -ceiling * sa * (1.0 - sa) / angle
        gradient = np.array([
            float(g @ (d_angle_a * (-1.0 / iw))),              # incidence50
            float(g @ (d_angle_a * (-a))),                     # log width
            float(g @ ((1.0 - sb) / rw)),                      # range50
            float(g @ ((1.0 - sb) * (-b))),                    # log range width
            -float(g.sum()) * base,                            # logit base
            float(g @ (-sa / angle)) * ceiling * (1.0 - ceiling),   # logit ceiling
            float(g @ ((1.0 - se) / cw)),                      # corner50
            float(g @ ((1.0 - se) * (-e))),                    # log corner width
        ])
        return value, gradient

    b0 = min(max(first["base_probability"], 1e-4), 0.5)
    x0 = np.array([first["incidence50_deg"], math.log(first["incidence_width_deg"]),
                   min(max(first["range50_m"], 0.5), 40.0),
                   min(max(math.log(first["range_width_m"]), -3.0), 2.0),
                   math.log(b0 / (1 - b0)), math.log(0.95 / 0.05), 0.8, math.log(0.1)])
    x0[0] = min(max(x0[0], 40.0), 120.0)
    x0[1] = min(max(x0[1], -3.0), 3.0)
    full = minimize(nll_and_gradient, x0, jac=True, method="L-BFGS-B",
                    bounds=[(40.0, 120.0), (-3.0, 3.0), (0.5, 40.0), (-3.0, 2.0), (-12.0, 0.0),
                            (-6.0, 10.0), (0.05, 4.0), (-5.0, 0.5)])
    out = dict(first)
    i50, iw, r50, rw, base, ceiling, c50, cw = unpack_full(full.x)
    out.update({"incidence50_deg": float(i50), "incidence_width_deg": float(iw),
                "range50_m": float(r50), "range_width_m": float(rw),
                "base_probability": float(base), "incidence_ceiling": float(ceiling),
                "corner50": float(c50), "corner_width": float(cw)})
    return out


def _fit_pattern(blocks: np.ndarray, spec) -> dict:
    """Bowl and band amplitude of a block-mean disparity image (pixels)."""
    by, bx = blocks.shape
    block = max(2, int(round(PATTERN_BLOCK_PX * spec.width / 640.0)))
    v = (np.arange(by) + 0.5) * block - 0.5
    u = (np.arange(bx) + 0.5) * block - 0.5
    uu, vv = np.meshgrid(u, v)
    rho2 = ((uu - spec.cx) ** 2 + (vv - spec.cy) ** 2) / ((spec.width / 2) ** 2
                                                          + (spec.height / 2) ** 2)
    ok = np.isfinite(blocks)
    design = np.column_stack([np.ones(ok.sum()), uu[ok], vv[ok], rho2[ok]])
    coef, *_ = np.linalg.lstsq(design, blocks[ok], rcond=None)
    rest = np.where(ok, blocks - (np.column_stack([np.ones(uu.size), uu.ravel(), vv.ravel(),
                                                   rho2.ravel()]) @ coef).reshape(by, bx),
                    np.nan)
    finite = np.isfinite(rest)
    count = finite.sum(axis=0)
    columns = np.where(finite, rest, 0.0).sum(axis=0)[count > 0] / count[count > 0]
    return {"bowl_px": float(coef[3]), "band_px": float(np.std(columns)) if columns.size else 0.0}


def _ratio(real, sim) -> float | None:
    if real is None or sim is None or not math.isfinite(real) or not math.isfinite(sim) \
            or sim <= 0 or real <= 0:
        return None
    return real / sim


def _length_update(real: list, sim: list, length: float) -> float:
    """New correlation length from the lag-1/2/4 autocorrelations: ``rho ~ exp(-k / L)``."""
    factors = []
    for r, s in zip(real[:3], sim[:3]):
        if r is None or s is None or not (0.02 < r < 0.98) or not (0.02 < s < 0.98):
            continue
        factors.append(math.log(s) / math.log(r))
    if not factors:
        return length
    # half a step in log space: the residual's correlation also comes from the quantisation
    # and the pattern, so the full step overshoots
    return float(np.clip(length * math.sqrt(float(np.median(factors))), 0.3, 40.0))


#: The dropout models :func:`calibrate_noise` fits: ``logistic`` (incidence and range, 5
#: parameters), ``full`` (also the angle's ceiling and the corner fall-off, 8) or ``table``
#: (a keep chance per incidence x depth cell, :func:`fit_keep_table`; session 7).
DROPOUT_FITS = ("logistic", "full", "table")


def calibrate_noise(frames: RealFrames, *, iterations: int = 5, seed: int = 0,
                    start=None, progress=None, simulate=None,
                    dropout: str = "logistic",
                    blob_px: float | None = None) -> tuple[object, dict, dict]:
    """Fit a full issue-18 :class:`kinect_model.noise.KinectNoise` to real frames.

    Parameters
    ----------
    frames : RealFrames
    iterations : int, >= 1
        Rounds of simulate-measure-update.
    seed : int
    start : KinectNoise, optional
        The first guess (:func:`default_start` by default).
    progress : callable(done, total), optional
    simulate : callable(noise, seed=...) -> RealFrames, optional
        The simulated frames of a model at the real poses (drawn with ``seed`` by default;
        the keep table's rounds draw with others); each frame's plane alone
        (:func:`plane_replica_frames`) by default. A replica with the scene's objects (e.g.
        :func:`eval.realism.render_replica` of the TUM cabinet) lets shadows and depth edges
        come from the geometry rather than from the dropout's base rate.
    dropout : {"logistic", "full", "table"}
        The dropout fitted (:data:`DROPOUT_FITS`): ``full`` adds the angle's ceiling and the
        corner fall-off (maximum likelihood with the pixels' image radius; then only the base
        rate follows the simulation); ``table`` fits the logistic curves, then a keep table
        over incidence x depth to the real pixels (:func:`fit_keep_table`, the curves
        filling the cells far from any pixel), fitted again each round for the other losses
        (:func:`table_loss_factor`, on frames drawn with seed ``seed + 1 + round``, averaged
        over the rounds); the base rate is then in the table (0 apart).
    blob_px : float, optional
        The dropout's blob scale to start from (pixels; :class:`kinect_model.noise.
        GradualDropout`), fitted in the rounds to the real frames' ``invalid_blobs_per_1000``;
        0 keeps independent draws (not fitted). By default the start model's
        (:func:`default_start`: :data:`BLOB_START_PX`).

    Returns
    -------
    noise : KinectNoise
    real : dict
        The statistics of the real frames (:func:`measure_statistics`).
    sim : dict
        The statistics of the calibrated model on the frames' planes.
    """
    from kinect_model.noise import GradualDropout, RegistrationBorder

    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
    real = measure_statistics(frames, rng=seed)
    if real.get("autocorrelation_rows") is None:
        from kinect_model.errors import NoFloorFound

        raise NoFloorFound(f"{frames.source}: no reference plane found in any frame")
    planes = _replica_planes(frames, real["planes"])
    noise = default_start() if start is None else start
    border = RegistrationBorder(**real["border"], reference_width=frames.spec.width,
                                reference_height=frames.spec.height)
    if dropout not in DROPOUT_FITS:
        raise ValueError(f"dropout must be one of {DROPOUT_FITS}, got {dropout!r}")
    samples = real["_dropout_samples"]
    if blob_px is None:
        blob_px = getattr(noise.dropout, "blob_px", 0.0)
    # the curves give each pixel's chance of a loss (the marginal rate), the blob scale which
    # pixels lose theirs together: fitted separately (the curves first, directly)
    curves = fit_dropout(samples if dropout == "full" else samples[:3])
    if dropout == "table":
        table = fit_keep_table(samples, real["invalid_table"], curves)
        real["_dropout_curves"] = dict(curves)      # what the table's empty cells lean to
        del table["measured"]
        curves = {**curves, **table, "base_probability": 0.0}
    dropout = GradualDropout(**curves, blob_px=float(blob_px))
    fitted = _fit_pattern(np.array(real["pattern_blocks_px"], dtype=float), frames.spec)
    noise = replace(noise, border=border, dropout=dropout,
                    pattern=replace(noise.pattern, bowl_px=fitted["bowl_px"],
                                    band_px=max(fitted["band_px"], 0.0)))
    if noise.tilt is not None and "disparity_plane_px" in real:
        # the per-frame tilt's first guess: the real frames' own spread (then the simulation
        # takes out what the other parts add to it) about no mean tilt (the pattern's bowl
        # tilts the floor's part of the image too; the rounds fit the mean with the offset)
        measured = real["disparity_plane_px"]
        noise = replace(noise, tilt=replace(
            noise.tilt, offset_sd_px=measured["offset"]["sd"],
            tilt_x_sd_px=measured["tilt_x"]["sd"], tilt_y_sd_px=measured["tilt_y"]["sd"]))
    if simulate is None:
        def simulate(model, seed=seed):
            return plane_replica_frames(frames, planes, model, seed=seed)

    occluded = real_occluders(frames, real["planes"])
    sim, history, loss_factors = None, [], []
    for it in range(iterations):
        sim = measure_statistics(simulate(noise), rng=seed, border=real["border"],
                                 occluded=occluded)
        if getattr(noise.dropout, "table_keep", None) is not None:
            # the keep table's loss factor, on frames drawn with another seed each round and
            # averaged over the rounds (table_loss_factor)
            other = measure_statistics(simulate(noise, seed=seed + 1 + it), rng=seed,
                                       border=real["border"], occluded=occluded)
            loss_factors.append(table_loss_factor(noise.dropout, real, other))
        noise = _update(noise, real, sim, history)
        if loss_factors:
            table = fit_keep_table(real["_dropout_samples"], real["invalid_table"],
                                   real["_dropout_curves"],
                                   loss_factor=np.mean(loss_factors, axis=0))
            noise = replace(noise, dropout=replace(noise.dropout,
                                                   table_keep=table["table_keep"]))
        if progress is not None:
            progress(it + 1, iterations + 1)
    sim = measure_statistics(simulate(noise), rng=seed, border=real["border"],
                             occluded=occluded)
    if progress is not None:
        progress(iterations + 1, iterations + 1)
    return noise, real, sim


def _replica_planes(frames: RealFrames, fitted: list) -> list:
    """The plane each simulated frame sees: the world floor (height 0) for posed frames with a
    known up, else the real frame's fitted plane."""
    if frames.poses is None or frames.world_up is None:
        return fitted
    planes = []
    for (rotation, t), abcd in zip(frames.poses, fitted):
        normal = rotation.T @ frames.world_up          # world up in the optical frame
        planes.append([*normal, float(t @ frames.world_up)] if abcd is not None else None)
    return planes


#: The dropout's blob scale the calibration starts from, pixels (session 6; on the TUM sample
#: 6-24 px span the real frames' blob count, ``floorbench calibrate --blob-px``).
BLOB_START_PX = 8.0


def default_start():
    """The first guess of the calibration: Nguyen's fit with correlated error, edge-only
    lateral noise, gradual dropout in blobs (:data:`BLOB_START_PX`), a zero pattern, no
    per-frame tilt, no border."""
    from kinect_model.noise import (CorrelatedAxialNoise, EdgeLateralNoise, FixedPattern,
                                    FrameTilt, GradualDropout, KinectNoise, RegistrationBorder)

    return KinectNoise(lateral=EdgeLateralNoise(), dropout=GradualDropout(blob_px=BLOB_START_PX),
                       axial=CorrelatedAxialNoise(), pattern=FixedPattern(),
                       border=RegistrationBorder(), tilt=FrameTilt())


def _update(noise, real: dict, sim: dict, history: list):
    """One step of the simulate-measure-update loop; ``history`` collects (offset, height
    error) pairs for the offset's secant step."""
    from kinect_model.noise import GradualDropout

    axial = noise.axial
    # the sd the model should have at each depth bin: today's times real / simulated; then
    # scale * (a + b (z - z0)^2) fitted to it by non-negative least squares (a and b free)
    z_mid, target = [], []
    for r, m in zip(real["curves"]["sd_vs_depth"], sim["curves"]["sd_vs_depth"]):
        ratio = _ratio(r["sd_mm"], m["sd_mm"])
        if ratio is None or not (1.0 <= r["low_m"] < 4.0) or min(r["n"], m["n"]) < 2000:
            continue
        z = 0.5 * (r["low_m"] + r["high_m"])
        z_mid.append(z)
        target.append(axial.scale * (axial.a_m + axial.b_m * (z - axial.z0_m) ** 2) * ratio)
    a_m, b_m = axial.a_m, axial.b_m
    if len(z_mid) >= 2:
        from scipy.optimize import nnls

        design = np.column_stack([np.ones(len(z_mid)), (np.array(z_mid) - axial.z0_m) ** 2])
        (a_new, b_new), _ = nnls(design * axial.scale, np.array(target))
        a_m = float(np.clip(a_new, 1e-4, 0.05))
        b_m = float(np.clip(b_new, 1e-5, 0.05))
    rows = _length_update(real["autocorrelation_rows"], sim["autocorrelation_rows"],
                          axial.row_length_px)
    columns = _length_update(real["autocorrelation_columns"], sim["autocorrelation_columns"],
                             axial.column_length_px)
    axial = replace(axial, a_m=a_m, b_m=b_m, row_length_px=rows, column_length_px=columns)
    pattern = noise.pattern
    r_pattern = _ratio(real.get("pattern_sd_px"), sim.get("pattern_sd_px"))
    if r_pattern:
        r_pattern = float(np.clip(r_pattern, 0.5, 2.0))
        pattern = replace(pattern, bowl_px=pattern.bowl_px * r_pattern,
                          band_px=pattern.band_px * r_pattern)
    tilt = noise.tilt
    joint = tilt is not None and all(key in stats for key in ("normal_error_camera_deg",
                                                              "disparity_plane_px")
                                     for stats in (real, sim))
    if joint:
        offset_step, tilt_x_step, tilt_y_step = _offset_and_tilt_step(real, sim)
        pattern = replace(pattern, offset_px=float(pattern.offset_px + offset_step))
        tilt = replace(tilt, tilt_x_px=float(tilt.tilt_x_px + tilt_x_step),
                       tilt_y_px=float(tilt.tilt_y_px + tilt_y_step),
                       **_tilt_update(tilt, real, sim))
    elif "height_error_cm" in real and "height_error_cm" in sim:
        error = (sim["height_error_cm"]["mean"] - real["height_error_cm"]["mean"]) / 100.0
        history.append((pattern.offset_px, sim["height_error_cm"]["mean"]))
        if len(history) >= 2 and abs(history[-1][0] - history[-2][0]) > 1e-6:
            (x0, y0), (x1, y1) = history[-2], history[-1]
            slope = (y1 - y0) / (x1 - x0)                  # cm per pixel of offset
        else:
            # a disparity offset dd moves a plane at distance D seen at depth z by
            # -D z dd / (f b): about -7 cm per pixel at 1.2 m and 2.5 m
            slope = -100.0 * 1.2 * 2.5 / (580.0 * BASELINE_M)
        if slope < 0:
            pattern = replace(pattern, offset_px=float(pattern.offset_px
                                                       - 100.0 * error / slope))
    # vertical bands correlate the residual along the columns at every lag: too much
    # correlation 8 rows apart means too strong bands
    r8, s8 = (real.get("autocorrelation_columns") or [None] * 4)[-1], \
        (sim.get("autocorrelation_columns") or [None] * 4)[-1]
    if r8 is not None and s8 is not None and pattern.band_px > 0 and abs(s8 - r8) > 0.03:
        pattern = replace(pattern, band_px=pattern.band_px * (0.7 if s8 > r8 else 1.25))
    dropout = noise.dropout
    if isinstance(dropout, GradualDropout) and dropout.table_keep is not None:
        # the keep table holds the angle's, the range's and the base rate's losses together;
        # calibrate_noise fits it again each round (table_loss_factor)
        pass
    elif isinstance(dropout, GradualDropout):
        dropout = replace(dropout, **_dropout_shift(dropout, real, sim))
    if isinstance(dropout, GradualDropout):
        ratio = _ratio(real.get("edge_invalid"), sim.get("edge_invalid"))
        if ratio is not None:
            dropout = replace(dropout, edge_probability=float(np.clip(
                dropout.edge_probability * ratio, 0.0, 1.0)))
        dropout = replace(dropout, blob_px=_blob_update(dropout.blob_px, real, sim))
    return replace(noise, axial=axial, pattern=pattern, dropout=dropout, tilt=tilt)


def _blob_update(blob_px: float, real: dict, sim: dict) -> float:
    """The dropout's blob scale from the blob count (``invalid_blobs_per_1000``): the count
    falls about as ``1 / blob_px`` on the TUM replica (0.56, 0.25, 0.17 per 1000 at 6, 12,
    24 px: the large losses at grazing incidence and far range are blobs at any scale), so the
    scale moves by the ratio of simulated to real count, at most a factor 2 a round. A model
    without blobs (0) stays so."""
    ratio = _ratio(sim.get("invalid_blobs_per_1000"), real.get("invalid_blobs_per_1000"))
    if not blob_px or ratio is None:
        return blob_px
    return float(np.clip(blob_px * np.clip(ratio, 0.5, 2.0), 0.5, 200.0))


#: The fewest frames with a per-frame disparity plane (on both sides) from which
#: :func:`_tilt_update` fits the tilt's correlations; with fewer only the sds move (four frames'
#: sample correlation is anywhere within about +-0.9 of the truth).
TILT_CORRELATION_MIN_FRAMES = 10


def _tilt_update(tilt, real: dict, sim: dict) -> dict:
    """The per-frame tilt's spread (:func:`measure_statistics`'s ``disparity_plane_px`` of the
    real and the simulated frames), fitted in the sensor's own terms: the covariance of the
    three draws (offset, tilt_x, tilt_y) moves by the real less the simulated covariance of the
    per-frame disparity plane (the other parts' share of the simulated spread, e.g. the fit's
    own scatter under correlated noise, stays), its eigenvalues floored at 1e-6 px^2; the
    variances give the sds, the rest the correlations (session 7: on the TUM sample the
    offset and ``tilt_y`` go together at -0.74, which independent draws turned into a
    frame-to-frame height error of 0.95 cm against the real 0.58 and a worst frame of 3.8 cm
    against 2.7). With fewer than :data:`TILT_CORRELATION_MIN_FRAMES` per-frame planes on
    either side only the variances move.

    The floor normal's own frame-to-frame spread is not fitted: on the TUM sample it asks for
    about twice the disparity tilt the real frames show, with height errors the real frames do
    not have, so part of it is the motion capture's (README, issue 18). The means are fitted
    with the pattern's offset (:func:`_offset_and_tilt_step`).
    """
    keys = ("offset", "tilt_x", "tilt_y")
    fields = ("offset_sd_px", "tilt_x_sd_px", "tilt_y_sd_px")
    sd = np.array([getattr(tilt, field) for field in fields])
    model = tilt.correlation() * np.outer(sd, sd)
    per_frame = [np.asarray(stats["disparity_plane_px"].get("per_frame") or [], float)
                 for stats in (real, sim)]
    if all(len(rows) >= TILT_CORRELATION_MIN_FRAMES for rows in per_frame):
        measured = [np.cov(rows.T, bias=True) for rows in per_frame]
    else:
        measured = [np.diag([stats["disparity_plane_px"][key]["sd"] ** 2 for key in keys])
                    for stats in (real, sim)]
        measured[0] = measured[0] + model - np.diag(np.diag(model))   # keep the correlations
    covariance = model + measured[0] - measured[1]
    values, vectors = np.linalg.eigh(0.5 * (covariance + covariance.T))
    covariance = (vectors * np.maximum(values, 1e-6)) @ vectors.T
    new_sd = np.sqrt(np.diag(covariance))
    correlation = np.clip(covariance / np.outer(new_sd, new_sd), -0.99, 0.99)
    off_diagonal = ~np.eye(3, dtype=bool)
    while np.linalg.eigvalsh(np.where(off_diagonal, correlation, 1.0)).min() <= 1e-9:
        correlation = correlation * 0.95          # the clip can leave it indefinite
    out = {field: float(v) for field, v in zip(fields, new_sd)}
    out.update(offset_tilt_x_corr=float(correlation[0, 1]),
               offset_tilt_y_corr=float(correlation[0, 2]),
               tilt_x_tilt_y_corr=float(correlation[1, 2]))
    return out


#: The share of the Newton step :func:`_offset_and_tilt_step` takes.
_JOINT_STEP = 1.0


def _offset_and_tilt_step(real: dict, sim: dict) -> np.ndarray:
    """The step of the pattern's disparity offset and the mean tilts (pixels) that moves the
    simulated floor's mean height error and mean normal error along the camera's x and y to
    the real ones, by the geometry's Jacobian (:func:`_tilt_jacobian`): the three move
    together (a tilt along y moves the height, the offset turns the normal), so one Newton
    step for all three, half a step so the pattern's and the dropout's changes of the same
    round do not make it overshoot."""
    r, m = real["normal_error_camera_deg"], sim["normal_error_camera_deg"]
    misfit = np.array([real["height_error_cm"]["mean"] - sim["height_error_cm"]["mean"],
                       r["x"]["mean"] - m["x"]["mean"], r["y"]["mean"] - m["y"]["mean"]])
    step = np.linalg.solve(np.array(r["jacobian"]), misfit)
    return np.clip(_JOINT_STEP * step, -0.5, 0.5)


def _dropout_shift(dropout, real: dict, sim: dict) -> dict:
    """Move the logistic curves' 50 % points so the shares without a reading in the steepest
    bins (incidence 75-80 deg, depth 3.5-4.5 m) match: a Newton step on the share."""
    out = {}
    full = dropout.corner50 is not None
    r, m = (real.get("invalid_by_incidence") or [None])[0], (sim.get("invalid_by_incidence")
                                                              or [None])[0]
    if r and m and r["invalid"] is not None and m["invalid"] is not None:
        # the base rate from the frontal bin (0-60 deg), where angle and range drop nothing
        base = dropout.base_probability + (r["invalid"] - m["invalid"]) / max(
            1e-3, 1.0 - dropout.base_probability)
        out["base_probability"] = float(np.clip(base, 0.0, 0.5))
    if full:
        # the curves with the ceiling and the corners are fitted jointly by maximum likelihood
        # on the real pixels (incidence, range and image radius together); bin-by-bin Newton
        # steps on the confounded bins pull them apart (with them, on the TUM sample, the
        # 70-75 deg share reached 35 % against the real 14 %), so only the base rate follows
        # the simulation
        return out
    r70 = (real.get("invalid_by_incidence") or [None] * 5)[2]
    if r70 and r70["invalid"] is not None and dropout.incidence50_deg > 72.5:
        # the curve's width from the 70-75 deg bin: L((72.5 - i50) / w) = the share lost
        # to the angle there (the base rate taken out); half a step in log space
        q = (r70["invalid"] - dropout.base_probability) / max(1e-3, 1 - dropout.base_probability)
        if 1e-3 < q < 0.5:
            width = (72.5 - dropout.incidence50_deg) / math.log(q / (1 - q))
            out["incidence_width_deg"] = float(np.clip(
                math.sqrt(dropout.incidence_width_deg * width), 0.2, 10.0))
    for key, index, centre, field, width, height in (
            ("invalid_by_incidence", 3, 77.5, "incidence50_deg", dropout.incidence_width_deg,
             dropout.incidence_ceiling),
            ("invalid_by_range", 2, 4.0, "range50_m", dropout.range_width_m, 1.0)):
        r, m = (real.get(key) or [None] * 5)[index], (sim.get(key) or [None] * 5)[index]
        if r is None or m is None or r["invalid"] is None or m["invalid"] is None:
            continue
        # the logistic through tanh: no overflow for a 50 % point far from the bin
        p = 0.5 * (1.0 + math.tanh(0.5 * (centre - getattr(dropout, field)) / width))
        # d share / d centre (at most; the ceiling scales the curve's height)
        slope = max(height * p * (1 - p) / width, 0.02 / width)
        step = (m["invalid"] - r["invalid"]) / slope
        # within the model's bounds (a bin the curve barely reaches gives a flat slope)
        out[field] = float(np.clip(getattr(dropout, field) + np.clip(step, -3 * width,
                                                                     3 * width),
                                   0.0, 180.0 if field == "incidence50_deg" else 1e3))
    return out


def summary_row_values(stats: dict) -> dict:
    """The table's values of one statistics dict, as display strings."""
    def f(value, fmt):
        return "-" if value is None else fmt.format(value)

    def lags(values):
        return " / ".join(f(v, "{:.2f}") for v in values) if values else "-"

    def pct(entry):
        return f(None if entry is None or entry["invalid"] is None else 100 * entry["invalid"],
                 "{:.1f}")

    rows = {
        "autocorrelation along rows, lag 1/2/4/8 px": lags(stats.get("autocorrelation_rows")),
        "autocorrelation along columns, lag 1/2/4/8 px":
            lags(stats.get("autocorrelation_columns")),
        "fixed pattern: sd of 16-px block means of disparity (1/8 px)":
            f(None if stats.get("pattern_sd_px") is None else 8 * stats["pattern_sd_px"],
              "{:.2f}"),
    }
    if "normal_error_deg" in stats:
        n, h = stats["normal_error_deg"], stats["height_error_cm"]
        rows["floor normal error vs pose, median (max), deg"] = (
            f"{n['median']:.2f} ({n['max']:.2f})")
        rows["floor height error, mean (worst), cm"] = f"{h['mean']:.2f} ({h['worst']:.2f})"
    rows["plane within 1.5 cm of its frame's plane, 2.5-3.5 m, %"] = f(
        None if stats.get("within_1p5cm_2p5_3p5") is None
        else 100 * stats["within_1p5cm_2p5_3p5"], "{:.0f}")
    sd = stats.get("sd_mm", {})
    rows["sd of plane residual, 1.8-2.5 / 2.5-3.5 m, mm"] = (
        f"{f(sd.get('1.8-2.5'), '{:.1f}')} / {f(sd.get('2.5-3.5'), '{:.1f}')}")
    inc = stats.get("invalid_by_incidence") or [None] * 5
    rows["invalid at incidence 70-75 / 75-80 / > 80 deg, %"] = " / ".join(
        pct(e) for e in inc[2:5])
    rng_ = stats.get("invalid_by_range") or [None] * 4
    rows["invalid at 3.5-4.5 / 4.5-6 m, %"] = " / ".join(pct(e) for e in rng_[2:4])
    rows["always-invalid registration border, % of image"] = f(
        100 * stats["border_share"], "{:.1f}")
    rows["quantisation at 2 m, mm"] = f(stats.get("quantisation_mm_at_2m"), "{:.1f}")
    rows["invalid near depth edges, %"] = f(
        None if stats.get("edge_invalid") is None else 100 * stats["edge_invalid"], "{:.0f}")
    return rows


#: The rows of :func:`blob_row_values`: label -> statistic (:data:`BLOB_KEYS`), format.
BLOB_ROWS = {
    "invalid blobs per 1000 plane readings": ("invalid_blobs_per_1000", "{:.2f}"),
    "mean invalid blob size, px": ("invalid_blob_px_mean", "{:.0f}"),
    "plane mesh: border edges per 1000 faces": ("mesh_border_per_1000_faces", "{:.1f}"),
    "plane mesh: pieces per frame, median": ("mesh_pieces_median", "{:.0f}"),
}


def blob_row_values(stats: dict) -> dict:
    """The dropout-structure rows (session 6, :data:`BLOB_ROWS`) of one statistics dict, as
    display strings; kept apart from :func:`summary_row_values` (the issue's statistics)."""
    return {label: "-" if stats.get(key) is None else fmt.format(stats[key])
            for label, (key, fmt) in BLOB_ROWS.items()}
