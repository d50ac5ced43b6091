"""Mappers side by side: one interface, a capture folder in and a map file out.

An entrant is a function ``run(capture_dir, out_dir, *, seed) -> EntrantMap`` registered under a
name with :func:`register`; ``floorbench leaderboard`` runs every entrant on the same captures
and scores each map file with :func:`eval.map_import.score_floor_map`, so every entrant is
measured the same way. A map file is anything ``floorbench score --map`` reads (ROS map_server
YAML + PGM, GeoJSON, floor mesh PLY, OctoMap ``.bt``) in the ``world`` or ``first-pose`` frame.

Adding yours (README): a module, say ``my_entrant.py`` in the current folder, ::

    from eval.entrants import EntrantMap, register
    from eval.export import export_tum

    def my_mapper(capture_dir, out_dir, *, seed):
        export_tum(capture_dir, out_dir / "tum")   # or read capture.json + frames/ directly
        ...                                         # run your mapper on out_dir / "tum"
        return EntrantMap(out_dir / "map.yaml", map_frame="world")   # map_server, GeoJSON...

    register("mine", my_mapper, description="my mapper")

then ``floorbench leaderboard --import my_entrant --out board``.

Built in:

- ``floorbench`` and ``floorbench-fast``: this project's faithful pipeline (thesis chapter 2)
  and its fast mode; the floor polygon as GeoJSON in the first-pose frame.
- ``open3d`` (extra ``open3d``): each frame's depth image integrated into a TSDF volume
  (Open3D, tiled uniform volumes) at its odometry pose, the fused mesh extracted, the floor
  found with Open3D's RANSAC plane segmentation (the lowest near-horizontal plane), its
  vertices rasterised into a map_server grid (5 cm cells, one closing).
- ``octomap`` (extra ``octomap``): each frame's points inserted into an OctoMap at its odometry
  pose (rays clear the space they cross); the map written as ``.bt`` and read as the columns
  where the floor was hit or the space just above it is free
  (:func:`eval.map_import.octree_floor`).

The Open3D and OctoMap entrants get the poses a TUM export's ``odometry.txt`` holds: the 2-D
odometry with the true height and tilt (which a robot knows from its mount), world frame.
"""

from __future__ import annotations

import importlib.util
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["EntrantMap", "Entrant", "ENTRANTS", "register", "get_entrant", "list_entrants",
           "run_entrant", "OPEN3D_VOXEL_M", "OCTOMAP_RESOLUTION_M", "GRID_CELL_M"]

#: TSDF voxel of the Open3D entrant, metres.
OPEN3D_VOXEL_M = 0.03
#: Leaf size of the OctoMap entrant, metres.
OCTOMAP_RESOLUTION_M = 0.05
#: Cell of the Open3D entrant's output grid, metres.
GRID_CELL_M = 0.05


@dataclass(frozen=True)
class EntrantMap:
    """What an entrant wrote: the map file and its frame (``world`` or ``first-pose``)."""

    path: Path
    map_frame: str = "world"
    format: str | None = None


@dataclass(frozen=True)
class Entrant:
    """A registered mapper.

    Parameters
    ----------
    name : str
    run : callable(capture_dir: Path, out_dir: Path, *, seed: int) -> EntrantMap
    description : str
    requires : tuple of str
        Importable modules it needs; missing ones make :meth:`unavailable` say which extra.
        :meth:`unavailable` imports them, so a timed run does not pay for the imports.
    extra : str or None
        The floorbench extra that installs them.
    """

    name: str
    run: Callable[..., EntrantMap]
    description: str = ""
    requires: tuple[str, ...] = ()
    extra: str | None = None

    def unavailable(self) -> str | None:
        """None when it can run here, else why not (naming the extra to install)."""
        for module in self.requires:
            try:
                found = importlib.util.find_spec(module) is not None
                if found:
                    importlib.import_module(module)
            except ImportError as exc:
                return f"{module} does not import ({exc})"
            if not found:
                hint = f": pip install 'floorbench[{self.extra}]'" if self.extra else ""
                return f"needs {module}{hint}"
        return None


ENTRANTS: dict[str, Entrant] = {}


def register(name: str, run: Callable[..., EntrantMap], *, description: str = "",
             requires: tuple[str, ...] = (), extra: str | None = None) -> Entrant:
    """Add an entrant under ``name`` (replacing one of the same name)."""
    if not isinstance(name, str) or not name or any(c.isspace() for c in name):
        raise ValueError(f"name must be a non-empty word, got {name!r}")
    if not callable(run):
        raise TypeError(f"run must be callable, got {type(run).__name__}")
    entrant = Entrant(name, run, description, tuple(requires), extra)
    ENTRANTS[name] = entrant
    return entrant


def get_entrant(name: str) -> Entrant:
    """The entrant registered as ``name``."""
    try:
        return ENTRANTS[name]
    except KeyError:
        raise ValueError(f"entrant must be one of {sorted(ENTRANTS)}, got {name!r}") from None


def list_entrants() -> list[str]:
    """Registered names, in registration order."""
    return list(ENTRANTS)


def run_entrant(name: str, capture_dir: str | os.PathLike, out_dir: str | os.PathLike, *,
                seed: int = 0) -> EntrantMap:
    """Run entrant ``name`` on a capture into ``out_dir`` (created)."""
    entrant = get_entrant(name)
    reason = entrant.unavailable()         # imports what it needs before the clock starts
    if reason is not None:
        raise ValueError(f"entrant {name!r} cannot run here: {reason}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    result = entrant.run(Path(capture_dir), out_dir, seed=seed)
    if not isinstance(result, EntrantMap) or not Path(result.path).is_file():
        raise ValueError(f"entrant {name!r} returned no map file (got {result!r:.80})")
    return result


# --------------------------------------------------------------------------------------------
# floorbench itself


def _floorbench(capture_dir: Path, out_dir: Path, *, seed: int, mode: str,
                params=None) -> EntrantMap:
    import shapely
    from shapely.geometry import mapping

    from mapping.fast import map_capture_fast
    from mapping.params import PipelineParams
    from mapping.pipeline import map_capture, write_map

    params = PipelineParams(seed=seed) if params is None else params
    if mode == "fast":
        result = map_capture_fast(capture_dir, params)
    else:
        result = map_capture(capture_dir, params)
    write_map(result, out_dir / "map")
    # the common map frame has x along -forward and y along -left of the first sensor
    floor = shapely.transform(result.floor_geometry, lambda xy: -xy)
    path = out_dir / "floor.geojson"
    path.write_text(json.dumps({"type": "Feature", "properties": {"name": "floor"},
                                "geometry": mapping(floor)}) + "\n")
    return EntrantMap(path, map_frame="first-pose", format="geojson")


def floorbench_faithful(capture_dir: Path, out_dir: Path, *, seed: int = 0) -> EntrantMap:
    """The thesis pipeline (``floorbench map --mode faithful``), default parameters."""
    return _floorbench(capture_dir, out_dir, seed=seed, mode="faithful")


def floorbench_fast(capture_dir: Path, out_dir: Path, *, seed: int = 0) -> EntrantMap:
    """The fast mode (``floorbench map --mode fast``), default parameters."""
    return _floorbench(capture_dir, out_dir, seed=seed, mode="fast")


# --------------------------------------------------------------------------------------------
# helpers for the library entrants


def _frames(capture_dir: Path):
    """The capture's spec, and per frame: depth image, optical camera-to-world (odometry)."""
    from eval.export import _depths, _manifest, _spec, camera_poses

    manifest = _manifest(capture_dir)
    spec = _spec(manifest, capture_dir)
    poses = camera_poses(manifest, "odometry")
    return spec, zip(_depths(capture_dir, manifest, spec), poses)


def write_map_server(path: Path, free: np.ndarray, resolution_m: float,
                     origin_xy: tuple[float, float]) -> Path:
    """A map_server map (``path`` = the YAML; the PGM beside it): free 254, else 0.

    Parameters
    ----------
    free : (H, W) bool, row 0 the top (largest y)
    resolution_m : float
    origin_xy : (2,) float, the lower-left corner, metres
    """
    from PIL import Image

    image = path.with_suffix(".pgm")
    Image.fromarray(np.where(free, 254, 0).astype(np.uint8)).save(image)
    path.write_text(f"image: {image.name}\nresolution: {resolution_m!r}\n"
                    f"origin: [{float(origin_xy[0])!r}, {float(origin_xy[1])!r}, 0.0]\n"
                    "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return path


def _points_to_grid(xy: np.ndarray, cell_m: float) -> tuple[np.ndarray, tuple[float, float]]:
    """Cells holding a point, closed over one-cell gaps: (H, W) bool (row 0 on top), origin."""
    from scipy import ndimage

    lo = np.floor(xy.min(axis=0) / cell_m) - 2
    col, row_up = (np.floor(xy / cell_m) - lo).astype(int).T
    width, height = col.max() + 3, row_up.max() + 3
    grid = np.zeros((height, width), dtype=bool)
    grid[height - 1 - row_up, col] = True
    grid = ndimage.binary_closing(grid, iterations=1)
    return grid, (float(lo[0] * cell_m), float(lo[1] * cell_m))


# --------------------------------------------------------------------------------------------
# Open3D: TSDF fusion + plane segmentation


def open3d_tsdf(capture_dir: Path, out_dir: Path, *, seed: int = 0,
                voxel_m: float = OPEN3D_VOXEL_M, cell_m: float = GRID_CELL_M,
                tile_voxels: int = 160) -> EntrantMap:
    """TSDF integration over the sequence, floor from the fused mesh (see the module doc).

    Open3D's hashed volumes (``ScalableTSDFVolume``, ``t.geometry.VoxelBlockGrid``) extract
    nothing in the ``open3d-cpu`` 0.20 wheel on this machine, so the sequence is fused into
    ``UniformTSDFVolume`` cubes of ``tile_voxels`` voxels tiled over the frames' footprint, and
    the tiles' meshes are joined.
    """
    import open3d as o3d

    from kinect_model.mesh import depth_to_points

    o3d.utility.random.seed(int(seed))
    spec, frames = _frames(capture_dir)
    frames = list(frames)
    intrinsic = o3d.camera.PinholeCameraIntrinsic(spec.width, spec.height, spec.fx, spec.fy,
                                                  spec.cx, spec.cy)
    grey = o3d.geometry.Image(np.zeros((spec.height, spec.width, 3), dtype=np.uint8))
    images, lo, hi = [], np.full(3, np.inf), np.full(3, -np.inf)
    kinect_to_optical = np.diag([1.0, -1.0, -1.0])
    for depth, camera_to_world in frames:
        images.append(o3d.geometry.RGBDImage.create_from_color_and_depth(
            grey, o3d.geometry.Image(depth.astype(np.float32)), depth_scale=1.0,
            depth_trunc=float(spec.max_range_m) + 1e-3, convert_rgb_to_intensity=False))
        points = depth_to_points(depth, spec).reshape(-1, 3)
        points = points[np.isfinite(points[:, 0])] @ kinect_to_optical
        world = points @ camera_to_world[:3, :3].T + camera_to_world[:3, 3]
        if len(world):
            lo, hi = np.minimum(lo, world.min(axis=0)), np.maximum(hi, world.max(axis=0))
    if not np.all(np.isfinite(lo)):
        raise ValueError(f"{capture_dir}: no depth reading in any frame")
    side = tile_voxels * voxel_m
    pad = 4 * voxel_m
    lo, hi = lo - pad, hi + pad
    fused = o3d.geometry.TriangleMesh()
    for x0 in np.arange(lo[0], hi[0], side):
        for y0 in np.arange(lo[1], hi[1], side):
            for z0 in np.arange(lo[2], hi[2], side):
                volume = o3d.pipelines.integration.UniformTSDFVolume(
                    length=side, resolution=tile_voxels, sdf_trunc=4 * voxel_m,
                    color_type=o3d.pipelines.integration.TSDFVolumeColorType.NoColor,
                    origin=np.array([x0, y0, z0]))
                for rgbd, (_, camera_to_world) in zip(images, frames):
                    volume.integrate(rgbd, intrinsic, np.linalg.inv(camera_to_world))
                fused += volume.extract_triangle_mesh()
    vertices = np.asarray(fused.vertices)
    if len(vertices) < 3:
        raise ValueError(f"{capture_dir}: the fused mesh is empty")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(vertices))
    floor_points = _lowest_horizontal_plane(cloud, voxel_m)
    o3d.io.write_triangle_mesh(str(out_dir / "fused.ply"), fused)
    grid, origin = _points_to_grid(floor_points[:, :2], cell_m)
    return EntrantMap(write_map_server(out_dir / "map.yaml", grid, cell_m, origin),
                      map_frame="world", format="map_server")


def _lowest_horizontal_plane(cloud, voxel_m: float, *, max_planes: int = 8,
                             max_tilt_deg: float = 10.0) -> np.ndarray:
    """Inlier points of the lowest near-horizontal plane ``segment_plane`` finds, (n, 3)."""
    rest = cloud
    best = None
    cos_limit = np.cos(np.radians(max_tilt_deg))
    for _ in range(max_planes):
        if len(rest.points) < 100:
            break
        (a, b, c, d), inliers = rest.segment_plane(distance_threshold=1.5 * voxel_m,
                                                   ransac_n=3, num_iterations=500)
        points = np.asarray(rest.points)[inliers]
        if abs(c) >= cos_limit * np.linalg.norm([a, b, c]) and len(points) >= 100:
            height = float(np.median(points[:, 2]))
            if best is None or height < best[0]:
                best = (height, points)
        rest = rest.select_by_index(inliers, invert=True)
    if best is None:
        raise ValueError("no near-horizontal plane in the fused mesh")
    return best[1]


# --------------------------------------------------------------------------------------------
# OctoMap: rays into an occupancy octree


def octomap_rays(capture_dir: Path, out_dir: Path, *, seed: int = 0,
                 resolution_m: float = OCTOMAP_RESOLUTION_M) -> EntrantMap:
    """Each frame's points inserted with its pose; the ``.bt`` file (see the module doc)."""
    import pyoctomap

    from kinect_model.mesh import depth_to_points

    spec, frames = _frames(capture_dir)
    tree = pyoctomap.OcTree(resolution_m)
    kinect_to_optical = np.diag([1.0, -1.0, -1.0])
    for depth, camera_to_world in frames:
        points = depth_to_points(depth, spec).reshape(-1, 3)
        points = points[np.isfinite(points[:, 0])] @ kinect_to_optical   # into the optical frame
        world = points @ camera_to_world[:3, :3].T + camera_to_world[:3, 3]
        tree.insertPointCloud(np.ascontiguousarray(world), camera_to_world[:3, 3].copy(),
                              max_range=float(spec.max_range_m) + 0.5)
    path = out_dir / "map.bt"
    if not tree.writeBinary(str(path)):
        raise OSError(f"{path}: pyoctomap could not write the tree")
    return EntrantMap(path, map_frame="world", format="octomap")


register("floorbench", floorbench_faithful, requires=("mapping.pipeline",),
         description="floorbench, the thesis pipeline (faithful mode)")
register("floorbench-fast", floorbench_fast, requires=("mapping.fast",),
         description="floorbench, fast mode")
register("open3d", open3d_tsdf, requires=("open3d",), extra="open3d",
         description=f"Open3D TSDF ({OPEN3D_VOXEL_M * 100:g} cm voxels) + "
                     "segment_plane floor")
register("octomap", octomap_rays, requires=("pyoctomap",), extra="octomap",
         description=f"OctoMap ({OCTOMAP_RESOLUTION_M * 100:g} cm leaves), free space "
                     "above the floor")
