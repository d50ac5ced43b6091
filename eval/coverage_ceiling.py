"""How much of the observed floor a simulated capture's frames measured at all: the sensor's
coverage, an upper bound on what a mapper can recover without filling in floor it never saw.

The exact observed floor (``ground_truth.geojson``) is what the sensor *could* see: every floor
point in the image and within range of the noise-free depth. The noisy sensor delivers less:
dropout, the projector's shadow and readings that noise pushes past the range leave no reading,
and the capture's mesh keeps a triangle only where its three readings lie on one surface
(``kinect_model.mesh``'s jump-ratio test). This module re-renders each frame of a capture
exactly as ``floorbench capture`` did (same scene, poses, noise model and seeds: the numbers of
triangles are checked against the capture's PLY files), takes the triangles of the grid mesh
whose three pixels see true floor and that the noisy mesh keeps, lays them on the floor at
their *true* positions, and measures the share of the observed floor they cover.

A mapper's recall (``eval.metrics.area_scores``) is at most this coverage, and so is its IoU,
unless it fills floor between measurements (a raster's pixel-centre rule, hole filling): the
coverage of the noise-free frames (``noise_free_coverage``, 0.99-1.0 on the library scenes)
shows how much of the truth lies in the one-pixel gaps between triangles that any raster of
a few cm covers anyway.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

__all__ = ["CoverageCeiling", "sensor_coverage"]

#: Floor pixels: the noise-free surface point within this height of the floor, metres.
FLOOR_HEIGHT_TOLERANCE_M = 0.01


@dataclass(frozen=True)
class CoverageCeiling:
    """The share of a capture's exact observed floor that its frames measured.

    Attributes
    ----------
    coverage : float in [0, 1]
        Observed floor covered by the floor triangles the noisy meshes keep (true positions).
    noise_free_coverage : float in [0, 1]
        The same for the noise-free frames' floor triangles (what the gaps between one frame's
        triangles and the edge of the truth leave out).
    observed_area_m2 : float
        Area of the exact observed floor.
    pixel_size_m : float
        Side of the raster the covered area was measured on.
    n_frames : int
    """

    coverage: float
    noise_free_coverage: float
    observed_area_m2: float
    pixel_size_m: float
    n_frames: int

    def to_dict(self) -> dict:
        return {"coverage": self.coverage, "noise_free_coverage": self.noise_free_coverage,
                "observed_area_m2": self.observed_area_m2, "pixel_size_m": self.pixel_size_m,
                "n_frames": self.n_frames}


def _grid_triangles(points_world: np.ndarray, keep: np.ndarray, floor: np.ndarray):
    """The (k, 3, 2) map-plane triangles of an organised frame: per pixel block ``a b / c d``
    the triangles ``(a, c, b)`` and ``(b, c, d)`` (``kinect_model.mesh``'s split), those whose
    three pixels are floor, and of them those ``keep`` keeps."""
    xy = points_world[..., :2]
    a, b, c, d = xy[:-1, :-1], xy[:-1, 1:], xy[1:, :-1], xy[1:, 1:]
    fa, fb, fc, fd = floor[:-1, :-1], floor[:-1, 1:], floor[1:, :-1], floor[1:, 1:]
    first, second = fa & fc & fb, fb & fc & fd
    all_floor = [np.stack([a, c, b], axis=2)[first], np.stack([b, c, d], axis=2)[second]]
    kept = [np.stack([a, c, b], axis=2)[first & keep[..., 0]],
            np.stack([b, c, d], axis=2)[second & keep[..., 1]]]
    return np.concatenate(all_floor), np.concatenate(kept)


def _covered_share(triangles: np.ndarray, truth, pixel_size_m: float) -> float:
    from mapping.contour import rasterise

    if len(triangles) == 0:
        return 0.0
    raster = rasterise(triangles, pixel_size_m)
    rows, cols = raster.mask.shape
    x_min, y_max = raster.origin
    xs = x_min + (np.arange(cols) + 0.5) * pixel_size_m
    ys = y_max - (np.arange(rows) + 0.5) * pixel_size_m
    inside = shapely.contains_xy(truth, *np.meshgrid(xs, ys))
    covered = float(np.count_nonzero(raster.mask & inside)) * pixel_size_m ** 2
    return min(1.0, covered / truth.area) if truth.area > 0 else 0.0


def sensor_coverage(capture_dir: str | os.PathLike, *, pixel_size_m: float = 0.01,
                    progress=None) -> CoverageCeiling:
    """The share of a simulated capture's observed floor its noisy frames measured.

    Parameters
    ----------
    capture_dir : path
        A simulated capture made by ``floorbench capture`` (or ``run``) with the grid mesh.
    pixel_size_m : float, metres
        Side of the raster the covered area is measured on (1 cm: well below a map's pixel).
    progress : callable(done, total), optional

    Returns
    -------
    CoverageCeiling

    Raises
    ------
    CaptureError
        The capture is not simulated, not a grid-mesh capture, or its frames cannot be
        re-rendered as recorded (a PLY's triangle count differs: another floorbench version
        or noise model made it).
    """
    from kinect_model.errors import CaptureError
    from kinect_model.mesh import _kept_triangles
    from kinect_model.noise import noise_from_dict
    from kinect_model.ply import read_ply_arrays
    from kinect_model.spec import KinectSpec
    from mapping.capture_io import read_manifest
    from scenes.ground_truth import load_ground_truth
    from scenes.io import scene_from_dict
    from sim.render import make_renderer

    capture_dir = Path(capture_dir)
    raw = read_manifest(capture_dir, simulated=True)      # the whole validated capture.json
    mesh = raw.get("mesh") or {}
    if mesh.get("mode", "grid") != "grid":
        raise CaptureError(f"{capture_dir / 'capture.json'}: mesh.mode is {mesh.get('mode')!r}; "
                           "the sensor coverage needs a grid-mesh capture")
    if "scene" not in raw or "trajectory" not in raw:
        raise CaptureError(f"{capture_dir / 'capture.json'}: no scene/trajectory recorded, so "
                           "its frames cannot be re-rendered")
    scene = scene_from_dict(raw["scene"], source=str(capture_dir / "capture.json"))
    spec = KinectSpec.from_dict(raw["sensor"])
    noise = noise_from_dict(raw["noise"])
    seed = int(raw["seed"])
    renderer = make_renderer(scene, spec, backend=raw.get("renderer", "raycast"))
    poses = scene.trajectory(raw["trajectory"]).poses
    frames = raw["frames"]
    if len(poses) != len(frames):
        raise CaptureError(f"{capture_dir / 'capture.json'}: {len(frames)} frames, the "
                           f"trajectory {raw['trajectory']!r} has {len(poses)} poses")
    jump = float(mesh.get("max_jump_ratio", 0.05))
    rays = spec.pixel_rays()
    all_floor, kept = [], []
    for k, pose in enumerate(poses):
        depth = renderer.render(pose)
        noisy = renderer.render_noisy(pose, noise, np.random.default_rng([seed, k]))
        keep = _kept_triangles(np.asarray(noisy, dtype=np.float64), jump)
        _, faces = read_ply_arrays(capture_dir / frames[k]["file"])
        if int(keep.sum()) != len(faces):
            raise CaptureError(f"{capture_dir / frames[k]['file']}: {len(faces)} triangles, the "
                               f"re-rendered frame {k} gives {int(keep.sum())}: the capture was "
                               "made by another version or noise model")
        points = (depth[..., None] * rays) @ pose.camera_to_world().T + pose.position
        floor = (depth > 0) & (np.abs(points[..., 2]) < FLOOR_HEIGHT_TOLERANCE_M)
        a, b = _grid_triangles(points, keep, floor)
        all_floor.append(a)
        kept.append(b)
        if progress is not None:
            progress(k + 1, len(poses))
    truth = load_ground_truth(capture_dir / "ground_truth.geojson")["observed_floor"]
    return CoverageCeiling(
        coverage=_covered_share(np.concatenate(kept), truth, pixel_size_m),
        noise_free_coverage=_covered_share(np.concatenate(all_floor), truth, pixel_size_m),
        observed_area_m2=float(truth.area), pixel_size_m=float(pixel_size_m),
        n_frames=len(poses))
