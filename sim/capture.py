"""Writing a capture folder (DESIGN.md) from a scene: render, add noise, mesh, PLY, ground truth.

The folder is built in a temporary sibling and renamed into place at the end, so an interrupted
capture leaves either the previous complete folder or none, never a half-written one.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Literal

import numpy as np

from kinect_model.atomic import CAPTURE_FOLDER, FolderWriter, building_dir, check_output_dir
from kinect_model.fusion import FusionParams, fusion_mesh
from kinect_model.mesh import organized_mesh, write_grid_ply
from kinect_model.noise import NoiseModel, NoNoise
from kinect_model.ply import write_ply
from kinect_model.spec import TILT_LIMIT_DEG, KinectSpec
from scenes.ground_truth import ground_truth_geojson
from scenes.io import scene_to_dict
from scenes.model import Scene, odometry_of
from sim.odometry import OdometryNoise, noisy_odometry

__all__ = ["CAPTURE_SCHEMA_VERSION", "CaptureSummary", "write_capture", "frame_mesh",
           "MESH_MODES"]

#: How a frame's depth becomes its mesh: the organized pixel grid, or a TSDF volume (Kinect
#: Fusion Explorer's "Create Mesh").
MESH_MODES = ("grid", "fusion")

CAPTURE_SCHEMA_VERSION = 1

#: Largest sensor image a capture renders unless ``max_pixels`` lifts it (2048 x 2048; the
#: Kinect's is 640 x 480): a mistyped resolution is refused before any memory is taken.
MAX_PIXELS = 2048 * 2048
#: Most frames a capture renders unless ``max_frames`` lifts it.
MAX_FRAMES = 2000


@dataclass(frozen=True)
class CaptureSummary:
    """What :func:`write_capture` wrote."""

    path: Path
    n_frames: int
    n_vertices: tuple[int, ...]
    n_faces: tuple[int, ...]


def frame_mesh(depth: np.ndarray, spec: KinectSpec, *, mesh: str = "grid",
               max_jump_ratio: float = 0.05,
               fusion: FusionParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The mesh of one depth frame, by ``mesh`` mode.

    Parameters
    ----------
    depth : (H, W) float, metres, 0 = no reading
    spec : KinectSpec
    mesh : {"grid", "fusion"}
        ``grid``: :func:`kinect_model.mesh.organized_mesh`; ``fusion``:
        :func:`kinect_model.fusion.fusion_mesh`.
    max_jump_ratio : float
        For ``grid``.
    fusion : FusionParams, optional
        For ``fusion`` (Kinect Fusion Explorer's defaults when None).

    Returns
    -------
    vertices : (n, 3) float64, metres, camera frame
    faces : (m, 3) int64
    """
    if mesh == "grid":
        return organized_mesh(depth, spec, max_jump_ratio=max_jump_ratio)
    if mesh == "fusion":
        return fusion_mesh(depth, spec, FusionParams() if fusion is None else fusion)
    raise ValueError(f"mesh must be one of {MESH_MODES}, got {mesh!r}")


def _true_pose_entry(pose) -> dict:
    """``frames[k].true_pose`` of a scene pose: position (metres) and attitude (degrees).

    ``roll_deg`` is written only when it is not 0, so a capture whose poses are not rolled has
    the bytes it had before roll existed; a reader takes a missing ``roll_deg`` as 0
    (:func:`mapping.capture_io.validate_manifest`).
    """
    entry = {"x": pose.x, "y": pose.y, "z": pose.height_m, "yaw_deg": pose.yaw_deg,
             "tilt_deg": pose.tilt_deg}
    if pose.roll_deg != 0.0:
        entry["roll_deg"] = pose.roll_deg
    return entry


def write_capture(scene: Scene, out_dir: str | os.PathLike, *, spec: KinectSpec = KinectSpec(),
                  trajectory: str | None = None, noise=None, seed: int = 0,
                  encoding: Literal["binary_little_endian", "binary_big_endian",
                                    "ascii"] = "binary_little_endian",
                  max_jump_ratio: float = 0.05,
                  progress: Callable[[int, int], None] | None = None,
                  mesh: Literal["grid", "fusion"] = "grid",
                  fusion: FusionParams | None = None,
                  renderer: str = "raycast",
                  odometry_noise: OdometryNoise | None = None,
                  inputs=(), force: bool = False, max_pixels: int = MAX_PIXELS,
                  max_frames: int = MAX_FRAMES) -> CaptureSummary:
    """Render every pose of a trajectory and write the capture folder.

    Parameters
    ----------
    scene : Scene
    out_dir : path
        The capture folder; replaced as a whole if it is absent, empty or an earlier capture
        folder (:func:`kinect_model.atomic.check_output_dir`), else refused unless ``force``.
    spec : KinectSpec
    trajectory : str, optional
        Name of the scene's trajectory; its first one by default.
    noise : NoiseModel, optional
        ``NoNoise()`` by default. Frame k draws from ``default_rng([seed, k])``, so a capture is
        the same bit for bit for the same seed. The renderer supplies the normals and the
        projector's visibility the model needs.
    seed : int
    encoding : {"binary_little_endian", "binary_big_endian", "ascii"}
    max_jump_ratio : float
        Triangles whose depth spread exceeds this share of their nearest depth are dropped
        (``mesh="grid"``).
    progress : callable(done, total), optional
    mesh : {"grid", "fusion"}
        How each frame is meshed (see :func:`frame_mesh`); recorded in capture.json ``mesh``.
    fusion : FusionParams, optional
        The TSDF volume of ``mesh="fusion"``.
    renderer : {"raycast", "gl"}
        The depth backend (:func:`sim.render.make_renderer`).
    odometry_noise : OdometryNoise, optional
        Corrupt the odometry step by step (:func:`sim.odometry.noisy_odometry`, drawn from
        ``default_rng(SeedSequence(seed, spawn_key=(0xD0,)))``, a stream apart from the
        frames'). ``frames[k].odometry`` is then the noisy odometry the mapper reads,
        ``frames[k].true_odometry`` the exact one, and ``odometry_noise`` in capture.json the
        model (null without noise; ``true_odometry`` equals ``odometry`` then).
        ``frames[k].true_pose`` holds the pose (``roll_deg`` only when not 0). A trajectory
        with a pose rolled or tilted beyond the motor's +-27 degrees (hand-held, rig) also
        records every frame's attitude as mapping reads it: ``frames[k].tilt_deg``,
        ``roll_deg`` and ``height_m`` (:class:`mapping.capture_io.FrameInput`).
    inputs : iterable of path
        The files the capture is made from (the scene file): ``out_dir`` may not be, hold or
        lie inside one, even with ``force``.
    force : bool
        Replace an ``out_dir`` that is not an earlier capture folder.
    max_pixels, max_frames : int
        Limits checked before any work: sensor pixels per frame, frames of the trajectory.

    Raises
    ------
    OutputError
        For an ``out_dir`` that must not be replaced (nothing is written).
    ValueError
        For a limit exceeded, a bad option.
    """
    from sim.render import make_renderer

    noise = NoNoise() if noise is None else noise
    if not isinstance(noise, NoiseModel):
        raise ValueError(f"noise must be a NoiseModel, got {noise!r:.60}")
    if mesh not in MESH_MODES:
        raise ValueError(f"mesh must be one of {MESH_MODES}, got {mesh!r}")
    if odometry_noise is not None and not isinstance(odometry_noise, OdometryNoise):
        raise ValueError(f"odometry_noise must be an OdometryNoise, got {odometry_noise!r:.60}")
    fusion = FusionParams() if (fusion is None and mesh == "fusion") else fusion
    traj = scene.trajectory(trajectory)
    if spec.width * spec.height > max_pixels:
        raise ValueError(f"resolution {spec.width}x{spec.height} is {spec.width * spec.height} "
                         f"pixels a frame, more than the limit {max_pixels} "
                         "(lift it with --max-pixels)")
    if len(traj.poses) > max_frames:
        raise ValueError(f"trajectory {traj.name!r} has {len(traj.poses)} poses, more than the "
                         f"limit {max_frames} (lift it with --max-frames)")
    out_dir = check_output_dir(out_dir, CAPTURE_FOLDER, inputs=inputs, force=force)
    depth_renderer = make_renderer(scene, spec, backend=renderer)
    true_odometry = odometry_of(traj.poses)
    odometry = true_odometry
    if odometry_noise is not None:
        odometry = noisy_odometry(true_odometry, odometry_noise,
                                  np.random.SeedSequence(seed, spawn_key=(0xD0,)))
    mesh_info = {"mode": mesh, "max_jump_ratio": max_jump_ratio, "encoding": encoding}
    if mesh == "fusion":
        mesh_info["fusion"] = fusion.to_dict()

    # A hand-held or rig capture (a pose rolled or tilted beyond the motor's range) records
    # each frame's attitude as the importer does a real one's, which mapping reads
    # (mapping.capture_io.FrameInput: the roll is turned out before levelling, the tilt and
    # height level a frame with no floor plane); a motor capture keeps its bytes of before.
    handheld = any(p.roll_deg != 0.0 or abs(p.tilt_deg) > TILT_LIMIT_DEG for p in traj.poses)

    # The folder is built in a temporary and swapped in whole; its files are written and synced
    # by a background writer while the next frame renders, all on disk before the swap
    # (kinect_model.atomic.FolderWriter: the bytes are those of write_ply / write_text).
    with building_dir(out_dir) as tmp, FolderWriter(tmp) as writer:
        (tmp / "frames").mkdir()
        frames, n_vertices, n_faces = [], [], []
        for k, pose in enumerate(traj.poses):
            depth = depth_renderer.render_noisy(pose, noise, np.random.default_rng([seed, k]))
            name = f"frames/frame_{k:03d}.ply"
            if mesh == "grid":      # the same bytes as frame_mesh + write_ply, fewer copies
                n_v, n_f = write_grid_ply(tmp / name, depth, spec, max_jump_ratio=max_jump_ratio,
                                          encoding=encoding, writer=writer)
            else:
                vertices, faces = frame_mesh(depth, spec, mesh=mesh,
                                             max_jump_ratio=max_jump_ratio, fusion=fusion)
                write_ply(tmp / name, vertices, faces, encoding=encoding, writer=writer)
                n_v, n_f = len(vertices), len(faces)
            n_vertices.append(n_v)
            n_faces.append(n_f)
            frames.append({
                "file": name,
                "odometry": odometry[k],
                "true_odometry": true_odometry[k],
                "true_pose": _true_pose_entry(pose),
            })
            if handheld:
                frames[-1].update(tilt_deg=pose.tilt_deg, roll_deg=pose.roll_deg,
                                  height_m=pose.height_m)
            if progress is not None:
                progress(k + 1, len(traj.poses))
        manifest = {
            "schema_version": CAPTURE_SCHEMA_VERSION,
            "kind": "simulated",
            "sensor": spec.to_dict(),
            "noise": noise.to_dict(),
            "odometry_noise": None if odometry_noise is None else odometry_noise.to_dict(),
            "seed": int(seed),
            "mesh": mesh_info,
            "renderer": renderer,
            "scene": scene_to_dict(scene),
            "trajectory": traj.name,
            "frames": frames,
        }
        writer.write(tmp / "capture.json", (json.dumps(manifest, indent=2) + "\n").encode())
        geojson = ground_truth_geojson(scene, traj.poses, spec)
        writer.write(tmp / "ground_truth.geojson", (json.dumps(geojson) + "\n").encode())
    return CaptureSummary(out_dir, len(frames), tuple(n_vertices), tuple(n_faces))
