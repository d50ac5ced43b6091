"""Wheel-odometry noise for simulated captures: Gaussian per step, optional drift.

A robot's odometry integrates its measured motion step by step, so its error grows along the
trajectory. The true odometry of a capture (:func:`scenes.model.odometry_of`, common map frame
of thesis 2.5: ``[tx, ty]`` and the heading ``rotation_deg``) is turned into increments, each
expressed in the frame of the pose it starts from; every increment is corrupted and the noisy
increments are integrated again from the first pose (which stays at the origin, as every
odometry does)::

    d_k      = R(-theta_{k-1}) (T_k - T_{k-1}),    dtheta_k = theta_k - theta_{k-1}
    d'_k     = (1 + drift_scale) d_k + N(0, sigma_translation_m^2 I_2)
    dtheta'_k = dtheta_k + drift_rotation_deg + N(0, sigma_rotation_deg^2)
    theta'_k = theta'_{k-1} + dtheta'_k,           T'_k = T'_{k-1} + R(theta'_{k-1}) d'_k
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["OdometryNoise", "noisy_odometry"]


@dataclass(frozen=True)
class OdometryNoise:
    """How each odometry step is corrupted.

    Parameters
    ----------
    sigma_translation_m : float, metres
        Standard deviation of the error of each step's translation, per horizontal axis.
    sigma_rotation_deg : float, degrees
        Standard deviation of the error of each step's heading change.
    drift_scale : float
        Systematic scale error of every step's translation (0.02: each step measured 2 % long;
        a wheel radius off).
    drift_rotation_deg : float, degrees
        Systematic heading error added to every step (a wheel base off: the robot "turns"
        a little each step).
    """

    sigma_translation_m: float = 0.0
    sigma_rotation_deg: float = 0.0
    drift_scale: float = 0.0
    drift_rotation_deg: float = 0.0

    def __post_init__(self) -> None:
        for name in ("sigma_translation_m", "sigma_rotation_deg"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0:
                raise ValueError(f"OdometryNoise.{name} must be a finite number >= 0, "
                                 f"got {value!r}")
        for name in ("drift_scale", "drift_rotation_deg"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ValueError(f"OdometryNoise.{name} must be a finite number, got {value!r}")
        if self.drift_scale <= -1:
            raise ValueError(f"OdometryNoise.drift_scale must be > -1, got {self.drift_scale!r}")

    @property
    def is_zero(self) -> bool:
        """True when the noise changes nothing."""
        return not any((self.sigma_translation_m, self.sigma_rotation_deg, self.drift_scale,
                        self.drift_rotation_deg))

    def to_dict(self) -> dict:
        """JSON-ready: ``{"model": "gaussian_per_step", <fields>}``."""
        return {"model": "gaussian_per_step", **asdict(self)}


def _rot2(theta_deg: float) -> np.ndarray:
    t = math.radians(theta_deg)
    return np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])


def noisy_odometry(odometry: list[dict], noise: OdometryNoise,
                   rng: np.random.Generator | int | None = None) -> list[dict]:
    """Corrupt a trajectory's odometry step by step (see the module docstring).

    Parameters
    ----------
    odometry : list of dict
        ``{"translation_m": [tx, ty], "rotation_deg": theta}`` per frame, metres and degrees,
        the first at the origin (:func:`scenes.model.odometry_of`).
    noise : OdometryNoise
    rng : Generator, int or None
        Draws three normals per step (x, y, heading), in frame order.

    Returns
    -------
    list of dict
        The same layout; the first frame unchanged. The input is not modified.
    """
    if not isinstance(noise, OdometryNoise):
        raise ValueError(f"noise must be an OdometryNoise, got {noise!r:.60}")
    if not odometry:
        raise ValueError("odometry must hold at least one frame, got []")
    rng = np.random.default_rng(rng)
    out = [{"translation_m": [float(v) for v in odometry[0]["translation_m"]],
            "rotation_deg": float(odometry[0]["rotation_deg"])}]
    position = np.asarray(out[0]["translation_m"], dtype=np.float64)
    heading = out[0]["rotation_deg"]
    for before, after in zip(odometry[:-1], odometry[1:]):
        step = _rot2(-before["rotation_deg"]) @ (np.asarray(after["translation_m"], dtype=float)
                                                 - np.asarray(before["translation_m"], dtype=float))
        turn = after["rotation_deg"] - before["rotation_deg"]
        draw = rng.standard_normal(3)
        step = (1.0 + noise.drift_scale) * step + noise.sigma_translation_m * draw[:2]
        turn = turn + noise.drift_rotation_deg + noise.sigma_rotation_deg * draw[2]
        position = position + _rot2(heading) @ step
        heading = heading + turn
        out.append({"translation_m": [float(v) for v in position],
                    "rotation_deg": float(heading)})
    return out
