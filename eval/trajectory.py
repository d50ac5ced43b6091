"""Trajectory errors (ATE / RPE) computed with evo, not by hand (optional extra ``evo``).

:func:`trajectory_errors` takes two pose sequences (camera-to-world, one frame's axes for both)
and returns evo's absolute trajectory error (APE on the translation part, no alignment: both
trajectories are in the world frame already) and its relative pose error between consecutive
frames (rotation angle and translation part), with per-frame arrays and summary statistics.
:func:`odometry_errors` applies it to a simulated capture: how far its (possibly noisy)
odometry drifts from the true poses (:func:`eval.export.camera_poses`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from kinect_model.errors import FloorbenchError

__all__ = ["trajectory_errors", "odometry_errors"]


def _evo():
    try:
        from evo.core import metrics, trajectory
    except ImportError:
        raise FloorbenchError("trajectory errors need evo: pip install 'floorbench[evo]'") \
            from None
    return metrics, trajectory


def _check(poses, name: str) -> list[np.ndarray]:
    poses = [np.asarray(p, dtype=np.float64) for p in poses]
    if not poses or any(p.shape != (4, 4) for p in poses):
        raise ValueError(f"{name} must be a non-empty sequence of (4, 4) poses")
    return poses


def _stats(values: np.ndarray) -> dict:
    return {"rmse": float(np.sqrt(np.mean(values ** 2))), "mean": float(values.mean()),
            "median": float(np.median(values)), "max": float(values.max()),
            "values": [float(v) for v in values]}


def trajectory_errors(true_poses, estimated_poses, *, timestamps=None) -> dict:
    """evo's ATE and RPE (delta one frame) of an estimated trajectory.

    Parameters
    ----------
    true_poses, estimated_poses : sequence of (4, 4) float, metres
        Camera-to-world, the same length, the same camera axes.
    timestamps : (n,) float, seconds, optional
        Default ``0, 1, 2, ...``.

    Returns
    -------
    dict
        ``ate_m`` (per-frame position error, no alignment), ``rpe_rotation_deg`` and
        ``rpe_translation_m`` (per consecutive pair: ``E = (Q_a^-1 Q_b)^-1 (P_a^-1 P_b)``),
        each ``{"rmse", "mean", "median", "max", "values"}``; RPE entries are None for a
        single frame.
    """
    metrics, trajectory = _evo()
    true_poses = _check(true_poses, "true_poses")
    estimated_poses = _check(estimated_poses, "estimated_poses")
    if len(true_poses) != len(estimated_poses):
        raise ValueError(f"true_poses and estimated_poses differ in length: "
                         f"{len(true_poses)} vs {len(estimated_poses)}")
    stamps = np.arange(len(true_poses), dtype=float) if timestamps is None else \
        np.asarray(timestamps, dtype=float)
    reference = trajectory.PoseTrajectory3D(poses_se3=true_poses, timestamps=stamps)
    estimate = trajectory.PoseTrajectory3D(poses_se3=estimated_poses, timestamps=stamps)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((reference, estimate))
    out = {"ate_m": _stats(np.asarray(ape.error)), "rpe_rotation_deg": None,
           "rpe_translation_m": None}
    if len(true_poses) > 1:
        for key, relation in (("rpe_rotation_deg", metrics.PoseRelation.rotation_angle_deg),
                              ("rpe_translation_m", metrics.PoseRelation.translation_part)):
            rpe = metrics.RPE(relation, delta=1, delta_unit=metrics.Unit.frames)
            rpe.process_data((reference, estimate))
            out[key] = _stats(np.asarray(rpe.error))
    return out


def odometry_errors(capture_dir: str | os.PathLike) -> dict:
    """:func:`trajectory_errors` of a simulated capture's odometry against its true poses."""
    from eval.export import _manifest, camera_poses

    manifest = _manifest(Path(capture_dir))
    return trajectory_errors(camera_poses(manifest, "groundtruth"),
                             camera_poses(manifest, "odometry"))
