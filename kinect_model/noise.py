"""Depth noise models: what the sensor adds to an ideal (ray-cast) depth image.

Every model is a frozen dataclass with ``apply(depth, rng, *, spec)`` returning a new image:
pixels without a reading (0) stay 0, and readings that the noise pushes outside the sensor's
range become 0, as the Kinect reports them. Randomness comes only from ``rng`` (a
``numpy.random.Generator`` or a seed), so the same seed gives the same image bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import ClassVar

import numpy as np

from kinect_model.spec import KINECT_V1, KinectSpec

__all__ = ["NoiseModel", "NoNoise", "GaussianNoise", "noise_from_name", "NOISE_MODELS"]


@dataclass(frozen=True)
class NoiseModel:
    """Base of the depth noise models; ``name`` identifies the model in capture.json."""

    name: ClassVar[str] = ""

    def apply(self, depth: np.ndarray, rng=None, *, spec: KinectSpec = KINECT_V1) -> np.ndarray:
        """Return a noisy copy of ``depth``.

        Parameters
        ----------
        depth : (H, W) float, metres along the optical axis, 0 = no reading
        rng : numpy.random.Generator, int or None
            Passed to ``numpy.random.default_rng``.
        spec : KinectSpec
            Its ``[min_range_m, max_range_m]`` is the range a noisy reading must stay in.

        Returns
        -------
        noisy : (H, W) array of the same dtype as ``depth`` (float64 for integer input)
        """
        depth = np.asarray(depth)
        if depth.ndim != 2:
            raise ValueError(f"depth must be a 2-D image, got shape {depth.shape}")
        dtype = depth.dtype if depth.dtype.kind == "f" else np.dtype(np.float64)
        valid = depth > 0
        noisy = self._perturb(depth.astype(np.float64), valid, np.random.default_rng(rng))
        in_range = valid & (noisy >= spec.min_range_m) & (noisy <= spec.max_range_m)
        return np.where(in_range, noisy, 0.0).astype(dtype)

    def _perturb(self, depth: np.ndarray, valid: np.ndarray,
                 rng: np.random.Generator) -> np.ndarray:
        raise NotImplementedError

    def to_dict(self) -> dict:
        """``{"name": ..., <parameters>}``; ``noise_from_name(**d)`` rebuilds the model."""
        return {"name": self.name, **asdict(self)}


@dataclass(frozen=True)
class NoNoise(NoiseModel):
    """The ideal sensor: readings pass unchanged (only the range limit applies)."""

    name: ClassVar[str] = "none"

    def _perturb(self, depth, valid, rng):
        return depth


@dataclass(frozen=True)
class GaussianNoise(NoiseModel):
    """Independent zero-mean Gaussian noise on every reading.

    Parameters
    ----------
    sigma_m : float, metres, >= 0
        Standard deviation of the depth error.
    """

    name: ClassVar[str] = "gaussian"
    sigma_m: float = 0.002

    def __post_init__(self) -> None:
        try:
            ok = math.isfinite(self.sigma_m) and self.sigma_m >= 0
        except TypeError:
            ok = False
        if not ok:
            raise ValueError(f"sigma_m must be a finite number >= 0, got {self.sigma_m!r}")

    def _perturb(self, depth, valid, rng):
        # draw for every pixel (not only valid ones) so the stream does not depend on the scene
        return depth + self.sigma_m * rng.standard_normal(depth.shape)


#: Registered models by name.
NOISE_MODELS: dict[str, type[NoiseModel]] = {cls.name: cls for cls in (NoNoise, GaussianNoise)}


def noise_from_name(name: str, **params) -> NoiseModel:
    """Build a noise model from its name and parameters (the inverse of ``to_dict``).

    Parameters
    ----------
    name : {"none", "gaussian"}
    **params
        The model's fields, e.g. ``sigma_m=0.004`` for ``"gaussian"``.
    """
    try:
        cls = NOISE_MODELS[name]
    except (KeyError, TypeError):
        raise ValueError(f"name must be one of {sorted(NOISE_MODELS)}, got {name!r}") from None
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(f"noise {name!r} has no parameter {unknown[0]!r} "
                         f"(parameters: {sorted(known) or 'none'})")
    return cls(**params)
