"""Other mappers' maps in: a floor region from a map file, scored like floorbench's own maps.

Readers, each returning the floor as a shapely (Multi)Polygon in the map file's own frame
(metres, x and y on the floor):

- ROS ``map_server`` occupancy grid (``.yaml`` naming a ``.pgm``/``.png``): a cell is floor when
  it is *free* by the YAML's rules: ``p = (255 - value) / 255`` (``value / 255`` with
  ``negate: 1``), free when ``p < free_thresh``; ``resolution`` is the cell size and
  ``origin: [x, y, yaw]`` the pose of the image's lower-left corner.
- GeoJSON (``.geojson``/``.json``): a Polygon or MultiPolygon, a Feature, or a FeatureCollection
  (its features named ``floor``, or all of them, united).
- A floor mesh (``.ply``): its triangles projected onto the floor plane and united.
- OctoMap (``.bt``/``.ot``, with ``pyoctomap``): columns where the floor was hit or the voxels
  just above it (:data:`OCTOMAP_FLOOR_BAND_M`) are known free, and none of those is occupied
  (:func:`octree_floor`).

The map's frame is given, not guessed (:data:`MAP_FRAMES`): ``world`` is the capture's world
frame (what ``groundtruth.txt`` of a TUM export uses); ``first-pose`` has its origin at the first
sensor's position on the floor, x along its heading and y to its left (ROS's base frame at the
start, a SLAM system's map frame when it starts at identity).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import box, shape
from shapely.geometry.base import BaseGeometry

from kinect_model.errors import FloorbenchError

__all__ = ["MapImportError", "MAP_FRAMES", "MAP_FORMATS", "read_floor_map", "read_map_server",
           "read_geojson_floor", "read_mesh_floor", "read_octomap_floor", "octree_floor",
           "grid_floor", "outer_contour", "OCTOMAP_FLOOR_BAND_M",
           "to_world", "score_floor_map", "map_format_of"]

MAP_FRAMES = ("world", "first-pose")
MAP_FORMATS = ("map_server", "geojson", "mesh", "octomap")
#: Heights above the floor, metres, whose voxels an OctoMap floor column must have free.
OCTOMAP_FLOOR_BAND_M = (0.04, 0.15)


class MapImportError(FloorbenchError):
    """A map file that cannot be read as a floor; the message names the file and the field."""


# --------------------------------------------------------------------------------------------
# Occupancy grids


def grid_floor(free: np.ndarray, resolution_m: float, origin_xy: tuple[float, float] = (0, 0),
               yaw_rad: float = 0.0) -> BaseGeometry:
    """The union of a grid's free cells as a polygon.

    Parameters
    ----------
    free : (H, W) bool
        Row 0 is the top of the image (the largest y), as in a map_server image.
    resolution_m : float, metres per cell
    origin_xy : (2,) float, metres
        Position of the lower-left corner of the image (row ``H - 1``, column 0).
    yaw_rad : float
        Rotation of the grid about its origin, counter-clockwise.

    Returns
    -------
    Polygon or MultiPolygon, metres (empty when no cell is free)
    """
    free = np.asarray(free, dtype=bool)
    if free.ndim != 2:
        raise ValueError(f"free must be a 2-D array, got shape {free.shape}")
    if not (math.isfinite(resolution_m) and resolution_m > 0):
        raise ValueError(f"resolution_m must be a number > 0, got {resolution_m!r}")
    height = free.shape[0]
    boxes = []
    # one box per horizontal run of free cells, then one union
    padded = np.zeros((height, free.shape[1] + 2), dtype=np.int8)
    padded[:, 1:-1] = free
    for row, (starts, stops) in enumerate(_runs(padded)):
        y0 = height - 1 - row
        for c0, c1 in zip(starts, stops):
            boxes.append(box(c0, y0, c1, y0 + 1))
    if not boxes:
        return shapely.Polygon()
    # united in whole cells (exact), scaled and placed afterwards
    floor = shapely.union_all(boxes)
    cos, sin = math.cos(yaw_rad), math.sin(yaw_rad)
    ox, oy = origin_xy
    r = float(resolution_m)
    return shapely.transform(floor, lambda xy: np.column_stack(
        [ox + r * (cos * xy[:, 0] - sin * xy[:, 1]), oy + r * (sin * xy[:, 0] + cos * xy[:, 1])]))


def _runs(padded: np.ndarray):
    edges = np.diff(padded, axis=1)
    for row in edges:
        yield np.flatnonzero(row == 1), np.flatnonzero(row == -1)


def read_map_server(path: str | os.PathLike) -> BaseGeometry:
    """The free cells of a ROS ``map_server`` map (YAML + image) as a polygon, map frame.

    Parameters
    ----------
    path : path to the ``.yaml`` (``image``, ``resolution``, ``origin``; optional ``negate``
        (default 0), ``free_thresh`` (0.196), ``occupied_thresh`` (0.65), ``mode``
        (``trinary``, ``scale`` or ``raw``))

    Returns
    -------
    Polygon or MultiPolygon, metres, the map's frame
    """
    import yaml
    from PIL import Image

    path = Path(path)
    try:
        meta = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise MapImportError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(meta, dict):
        raise MapImportError(f"{path}: must hold a YAML mapping (image, resolution, origin)")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise MapImportError(f"{path}: field '{key}' missing")
    resolution = meta["resolution"]
    if isinstance(resolution, bool) or not isinstance(resolution, (int, float)) \
            or not (math.isfinite(resolution) and resolution > 0):
        raise MapImportError(f"{path}: resolution must be a number > 0 (metres per cell), got "
                             f"{resolution!r}")
    origin = meta["origin"]
    if not (isinstance(origin, list) and len(origin) == 3
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in origin)):
        raise MapImportError(f"{path}: origin must be [x, y, yaw], got {origin!r}")
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise MapImportError(f"{path}: negate must be 0 or 1, got {negate!r}")
    free_thresh = float(meta.get("free_thresh", 0.196))
    occupied_thresh = float(meta.get("occupied_thresh", 0.65))
    if not 0 <= free_thresh <= occupied_thresh <= 1:
        raise MapImportError(f"{path}: need 0 <= free_thresh <= occupied_thresh <= 1, got "
                             f"{free_thresh} and {occupied_thresh}")
    mode = meta.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise MapImportError(f"{path}: mode must be trinary, scale or raw, got {mode!r}")
    image_path = Path(meta["image"])
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    try:
        with Image.open(image_path) as image:
            # map_server averages the channels of a colour image
            value = np.asarray(image.convert("L"), dtype=np.float64)
    except FileNotFoundError:
        raise MapImportError(f"{path}: image {meta['image']!r} not found") from None
    except OSError as exc:
        raise MapImportError(f"{image_path}: not a readable image: {exc}") from None
    if mode == "raw":
        free = value == 0       # raw: the value is the occupancy percentage, 0 = free
    else:
        occupancy = value / 255.0 if negate else (255.0 - value) / 255.0
        free = occupancy < free_thresh
    return grid_floor(free, float(resolution), (float(origin[0]), float(origin[1])),
                      float(origin[2]))


# --------------------------------------------------------------------------------------------
# GeoJSON and meshes


def _polygons_only(geometry: BaseGeometry, where: str) -> BaseGeometry:
    parts = [g for g in shapely.get_parts(shapely.make_valid(geometry))
             if g.geom_type in ("Polygon", "MultiPolygon") and not g.is_empty]
    if not parts:
        raise MapImportError(f"{where}: no Polygon or MultiPolygon (got "
                             f"{geometry.geom_type})")
    return shapely.union_all(parts)


def read_geojson_floor(path: str | os.PathLike) -> BaseGeometry:
    """A GeoJSON floor polygon, map frame (see the module docstring)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise MapImportError(f"{path}: invalid JSON at line {exc.lineno}: {exc.msg}") from None
    if not isinstance(data, dict) or "type" not in data:
        raise MapImportError(f"{path}: not a GeoJSON object (no 'type')")
    if data["type"] == "FeatureCollection":
        features = data.get("features")
        if not isinstance(features, list) or not features:
            raise MapImportError(f"{path}: features missing or empty")
        named = [f for f in features
                 if isinstance(f, dict) and (f.get("properties") or {}).get("name") == "floor"]
        geometries = [f.get("geometry") for f in (named or features) if isinstance(f, dict)]
    elif data["type"] == "Feature":
        geometries = [data.get("geometry")]
    else:
        geometries = [data]
    shapes = []
    for k, geometry in enumerate(geometries):
        try:
            shapes.append(shape(geometry))
        except Exception as exc:  # shapely raises several types for bad GeoJSON
            raise MapImportError(f"{path}: geometry {k} is not valid GeoJSON ({exc})") from None
    return _polygons_only(shapely.union_all(shapes), str(path))


def read_mesh_floor(path: str | os.PathLike) -> BaseGeometry:
    """A floor mesh (PLY) projected onto the floor plane: the union of its triangles.

    Parameters
    ----------
    path : path to a ``.ply`` whose vertices are ``(x, y, z)`` with z up, metres
    """
    from kinect_model.ply import read_ply

    mesh = read_ply(path)
    if len(mesh.faces) == 0:
        raise MapImportError(f"{path}: the mesh has no faces")
    triangles = mesh.vertices[mesh.faces][:, :, :2]
    polygons = shapely.polygons(np.concatenate([triangles, triangles[:, :1]], axis=1))
    keep = shapely.area(polygons) > 0
    return _polygons_only(shapely.union_all(polygons[keep]), str(path))


def read_octomap_floor(path: str | os.PathLike, *, floor_z_m: float = 0.0,
                       band_m: tuple[float, float] = OCTOMAP_FLOOR_BAND_M) -> BaseGeometry:
    """Free space at floor level of an OctoMap file, projected onto the floor plane.

    Parameters
    ----------
    path : path to a ``.bt`` (binary) or ``.ot`` OctoMap file
    floor_z_m : float, metres
        The floor's height in the map's frame.
    band_m : (lo, hi) float, metres above the floor
        See :func:`octree_floor`.
    """
    try:
        import pyoctomap
    except ImportError:
        raise MapImportError("an OctoMap map needs pyoctomap: pip install "
                             "'floorbench[octomap]'") from None
    tree = pyoctomap.OcTree(0.1)
    read = tree.readBinary if str(path).endswith(".bt") else tree.read
    if not read(str(path)):
        raise MapImportError(f"{path}: not a readable OctoMap file")
    return octree_floor(tree, floor_z_m=floor_z_m, band_m=band_m)


def octree_floor(tree, *, floor_z_m: float = 0.0,
                 band_m: tuple[float, float] = OCTOMAP_FLOOR_BAND_M) -> BaseGeometry:
    """The floor of a ``pyoctomap.OcTree``: floor seen, or free just above it.

    A column of the tree's finest cells is floor when nothing in the band
    ``(floor_z_m + lo, floor_z_m + hi]`` (the voxels whose centres lie there) is occupied and
    either a voxel in the band is known free (rays crossed it on their way down) or the floor
    voxel under the band, centre in ``(floor_z_m - resolution, floor_z_m + lo]``, is occupied
    (rays ended on the floor there). The band starts above the floor's own voxels and stays
    below a robot's clearance.

    Parameters
    ----------
    tree : pyoctomap.OcTree
    floor_z_m : float, metres
    band_m : (lo, hi) float, metres, ``0 <= lo < hi``
    """
    lo_m, hi_m = (float(v) for v in band_m)
    if not (0 <= lo_m < hi_m):
        raise ValueError(f"band_m must be (lo, hi) with 0 <= lo < hi, got {band_m!r}")
    resolution = float(tree.getResolution())
    lo_z, hi_z = floor_z_m + lo_m, floor_z_m + hi_m
    free_cells, occupied_cells, floor_hits = set(), set(), set()
    for leaf in tree.begin_leafs():
        x, y, z = leaf.getCoordinate()
        size = float(leaf.getSize())
        n = max(1, int(round(size / resolution)))
        # a coarse leaf covers n x n x n finest voxels: where do their centres fall?
        centres_z = z - size / 2 + (np.arange(n) + 0.5) * resolution
        in_band = np.any((centres_z > lo_z) & (centres_z <= hi_z))
        at_floor = np.any((centres_z > floor_z_m - resolution) & (centres_z <= lo_z))
        occupied = tree.isNodeOccupied(leaf)
        if not (in_band or (at_floor and occupied)):
            continue
        offsets = (np.arange(n) + 0.5) * resolution - size / 2
        cols = np.floor((x + offsets) / resolution).astype(int)
        rows = np.floor((y + offsets) / resolution).astype(int)
        cells = {(int(c), int(r)) for c in cols for r in rows}
        if in_band:
            (occupied_cells if occupied else free_cells).update(cells)
        if at_floor and occupied:
            floor_hits.update(cells)
    floor = (free_cells | floor_hits) - occupied_cells
    if not floor:
        return shapely.Polygon()
    ij = np.array(sorted(floor))
    lo = ij.min(axis=0)
    grid = np.zeros(tuple(ij.max(axis=0) - lo + 1)[::-1], dtype=bool)   # (rows=y, cols=x)
    grid[ij[:, 1] - lo[1], ij[:, 0] - lo[0]] = True
    return grid_floor(grid[::-1], resolution, (lo[0] * resolution, lo[1] * resolution))


# --------------------------------------------------------------------------------------------
# Any map, into the world, scored


def map_format_of(path: str | os.PathLike) -> str:
    """The :data:`MAP_FORMATS` entry a file's name says."""
    suffix = Path(path).suffix.lower()
    formats = {".yaml": "map_server", ".yml": "map_server", ".geojson": "geojson",
               ".json": "geojson", ".ply": "mesh", ".bt": "octomap", ".ot": "octomap"}
    if suffix not in formats:
        raise MapImportError(f"{path}: unknown map type {suffix!r} (need .yaml map_server, "
                             ".geojson, .ply floor mesh or .bt OctoMap)")
    return formats[suffix]


def read_floor_map(path: str | os.PathLike, *, format: str | None = None) -> BaseGeometry:
    """The floor of a map file in its own frame, by ``format`` (from the suffix by default)."""
    path = Path(path)
    if not path.is_file():
        raise MapImportError(f"{path}: no such map file")
    format = map_format_of(path) if format is None else format
    readers = {"map_server": read_map_server, "geojson": read_geojson_floor,
               "mesh": read_mesh_floor, "octomap": read_octomap_floor}
    if format not in readers:
        raise ValueError(f"format must be one of {MAP_FORMATS}, got {format!r}")
    floor = readers[format](path)
    if floor.is_empty or floor.area <= 0:
        raise MapImportError(f"{path}: the map holds no floor (no free cell / no polygon area)")
    return floor


def to_world(floor: BaseGeometry, map_frame: str, first_pose: dict) -> BaseGeometry:
    """A floor from ``map_frame`` into the world frame.

    Parameters
    ----------
    floor : Polygon or MultiPolygon, metres
    map_frame : {"world", "first-pose"}
    first_pose : dict
        The first frame's ``true_pose`` (``x``, ``y``, ``yaw_deg``).
    """
    if map_frame not in MAP_FRAMES:
        raise ValueError(f"map_frame must be one of {MAP_FRAMES}, got {map_frame!r}")
    if map_frame == "world":
        return floor
    yaw = math.radians(float(first_pose["yaw_deg"]))
    cos, sin = math.cos(yaw), math.sin(yaw)
    ox, oy = float(first_pose["x"]), float(first_pose["y"])
    return shapely.transform(floor, lambda xy: np.column_stack(
        [ox + cos * xy[:, 0] - sin * xy[:, 1], oy + sin * xy[:, 0] + cos * xy[:, 1]]))


def outer_contour(floor: BaseGeometry) -> np.ndarray:
    """The exterior ring of the floor's largest polygon, (n, 2) metres (the map's contour)."""
    polygons = [g for g in shapely.get_parts(floor) if g.geom_type == "Polygon"]
    largest = max(polygons, key=lambda g: g.area)
    return np.asarray(largest.exterior.coords)[:-1]


def score_floor_map(capture_dir: str | os.PathLike, map_path: str | os.PathLike, *,
                    map_frame: str = "world", format: str | None = None,
                    timings_s: dict | None = None):
    """Score a map file against a simulated capture's ground truth.

    Every piece of the floor, with its holes, is the map's boundary (the primary score
    ``boundary_error_cm``); the thesis's contour error uses the largest piece's exterior; the
    areas use the whole floor. No rotations are scored (a map file carries none).

    Returns
    -------
    eval.metrics.MapScore
        ``extra`` holds ``map_format`` and ``map_frame``.
    """
    from eval.metrics import score_map
    from eval.score import _read_truth

    if map_frame not in MAP_FRAMES:
        raise ValueError(f"map_frame must be one of {MAP_FRAMES}, got {map_frame!r}")
    manifest, truth = _read_truth(Path(capture_dir))
    format = map_format_of(map_path) if format is None else format
    floor = to_world(read_floor_map(map_path, format=format), map_frame,
                     manifest["frames"][0]["true_pose"])
    pieces = [(np.asarray(g.exterior.coords)[:-1], [np.asarray(r.coords)[:-1]
                                                    for r in g.interiors])
              for g in shapely.get_parts(floor) if g.geom_type == "Polygon"]
    score = score_map(outer_contour(floor), floor, truth["observed_floor"],
                      truth["free_floor"], used_rotation_deg=[], true_yaw_deg=[],
                      timings_s=dict(timings_s or {}), contour_pieces=pieces)
    score.extra.update({"map_format": format, "map_frame": map_frame})
    return score
