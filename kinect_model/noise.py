"""Depth noise models: what the sensor adds to an ideal (ray-cast) depth image.

Every model is a frozen dataclass with
``apply(depth, rng, *, spec, normals=None, projector_visible=None)`` returning a new image:
pixels without a reading (0) stay 0, and readings that the noise pushes outside the sensor's
range become 0, as the Kinect reports them. Randomness comes only from ``rng`` (a
``numpy.random.Generator`` or a seed), so the same seed gives the same image bit for bit; every
random model draws one value per pixel whatever the scene, so the stream never depends on what
the sensor sees.

The models of the Kinect v1 (each usable on its own, and composed by :class:`KinectNoise`):

- :class:`ProjectorShadow`: no reading where the IR projector cannot see the surface;
- :class:`LateralNoise`: each pixel reads the depth of a neighbour ``sigma_L`` pixels away,
  ``sigma_L = 0.8 + 0.035 theta / (pi/2 - theta)`` pixels (Nguyen, Izadi & Lovell 2012);
- :class:`Dropout`: no reading at grazing incidence and (at random) at depth edges;
- :class:`AxialNoise`: ``sigma_z = 0.0012 + 0.0019 (z - 0.4)^2`` metres, plus
  ``0.0001 / sqrt(z) * theta^2 / (pi/2 - theta)^2`` above 60° (Nguyen et al. 2012);
- :class:`DisparityQuantisation`: disparity ``fx * b / z`` in steps of 1/8 pixel, so the depth
  step is ``z^2 / (8 fx b)``: 2.8 mm at 1 m, 35 mm at 3.5 m (Khoshelham & Oude Elberink 2012).

What white per-pixel noise cannot show (issue 18, measured on real TUM/NYU frames by
``floorbench calibrate``), each a part of :class:`KinectNoise` that the ``kinect`` preset leaves
as it was:

- :class:`CorrelatedAxialNoise`: Nguyen's sigma times a field correlated over the matching
  window (exponential autocorrelation, :func:`correlated_field`), the quantisation's variance
  taken out of the fit (it was measured on quantised data);
- :class:`FixedPattern`: a per-device disparity offset (bowl plus vertical bands, from
  ``device_seed``), the same in every frame;
- :class:`GradualDropout`: readings lost with a probability rising logistically with incidence
  and range (no hard cut), optionally in blobs (``blob_px``, :func:`clumped_uniforms`: which
  pixels drop is decided by a smooth seeded field, as the matching window fails over a region);
- :class:`RegistrationBorder`: the always-invalid band along the edges;
- :class:`EdgeLateralNoise`: the lateral error only near depth discontinuities.

The calibrated preset ``kinect-v1-real`` (:data:`NOISE_PRESETS`, a TOML file in
``kinect_model/presets``) uses them all; ``noise_from_name("kinect-v1-real")`` loads it.

``theta`` is the incidence angle: between the surface normal and the pixel's viewing ray (at
the image centre this is Nguyen's angle to the optical axis; elsewhere it is the angle the
measurement physically depends on; a floor seen by a level sensor is not at 90°).
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, fields
from typing import ClassVar

import numpy as np

from kinect_model.spec import KINECT_V1, KinectSpec

__all__ = ["NoiseModel", "NoNoise", "GaussianNoise", "AxialNoise", "LateralNoise",
           "DisparityQuantisation", "ProjectorShadow", "Dropout", "ComposedNoise", "KinectNoise",
           "CorrelatedAxialNoise", "EdgeLateralNoise", "GradualDropout", "FixedPattern",
           "FilledShadow", "FrameTilt", "clumped_uniforms", "normal_cdf", "table_keep_probability",
           "RegistrationBorder", "correlated_field", "fixed_pattern_px", "image_radius2",
           "incidence_angle", "axial_sigma", "lateral_sigma_px", "quantisation_step",
           "noise_from_name", "noise_from_dict", "NOISE_MODELS", "NOISE_PRESETS",
           "noise_preset_path", "noise_to_toml", "noise_from_toml", "noise_label"]

_HALF_PI = math.pi / 2.0
#: Keeps ``pi/2 - theta`` away from 0 at exactly grazing incidence (radians).
_MIN_GRAZE = 1e-3


# --------------------------------------------------------------------------------------------
# The published formulas, as plain functions


def incidence_angle(normals: np.ndarray, spec: KinectSpec) -> np.ndarray:
    """Angle between the surface normal and the viewing ray of every pixel.

    Parameters
    ----------
    normals : (H, W, 3) float, camera frame
        Surface normals (any length; the sign does not matter). A zero vector gives ``pi/2``.
    spec : KinectSpec
        ``(H, W) = (spec.height, spec.width)``.

    Returns
    -------
    theta : (H, W) float64, radians in ``[0, pi/2]``
    """
    normals = np.asarray(normals, dtype=np.float64)
    if normals.shape != (spec.height, spec.width, 3):
        raise ValueError(f"normals must have shape ({spec.height}, {spec.width}, 3), got "
                         f"{normals.shape}")
    rx, ry, rz, ray_length = _ray_components(spec)
    # component by component: numpy's norm over a last axis of 3 is a slow reduction
    nx, ny, nz = normals[..., 0], normals[..., 1], normals[..., 2]
    length = nx * nx
    length += ny * ny
    length += nz * nz
    np.sqrt(length, out=length)
    length *= ray_length
    dot = nx * rx
    dot += ny * ry
    dot += nz * rz
    np.abs(dot, out=dot)
    cos = np.divide(dot, length, out=np.zeros_like(dot), where=length > 0)
    np.clip(cos, 0.0, 1.0, out=cos)
    return np.arccos(cos, out=cos)


@functools.lru_cache(maxsize=8)
def _ray_components(spec: KinectSpec) -> tuple[np.ndarray, ...]:
    """``rx, ry, rz`` (contiguous) and ``|r|`` of the spec's pixel rays, (H, W) float64 each,
    read-only."""
    rays = spec.pixel_rays()
    rx, ry, rz = (np.ascontiguousarray(rays[..., i]) for i in range(3))
    length = np.sqrt(rx * rx + ry * ry + rz * rz)
    for array in (rx, ry, rz, length):
        array.flags.writeable = False
    return rx, ry, rz, length


def axial_sigma(z: np.ndarray, theta: np.ndarray | float = 0.0) -> np.ndarray:
    """Axial noise of the Kinect v1 (Nguyen, Izadi & Lovell 2012, eq. 2).

    Parameters
    ----------
    z : array of float, metres along the optical axis
    theta : array of float, radians, incidence angle (broadcast against ``z``)

    Returns
    -------
    sigma_z : array of float64, metres
        ``0.0012 + 0.0019 (z - 0.4)^2``, plus ``0.0001 / sqrt(z) * theta^2 / (pi/2 - theta)^2``
        where ``theta > 60°``.
    """
    return AxialNoise().sigma(np.asarray(z, dtype=np.float64), np.asarray(theta, np.float64))


def lateral_sigma_px(theta: np.ndarray | float) -> np.ndarray:
    """Lateral noise ``0.8 + 0.035 theta / (pi/2 - theta)`` pixels (Nguyen et al. 2012)."""
    return LateralNoise().sigma_px(np.asarray(theta, dtype=np.float64))


def quantisation_step(z: np.ndarray | float, spec: KinectSpec = KINECT_V1, *,
                      step_px: float = 0.125) -> np.ndarray:
    """Depth step of 1/8-pixel disparity quantisation at depth ``z``: ``z^2 step / (fx b)``.

    Parameters
    ----------
    z : array of float, metres
    spec : KinectSpec
        Its ``fx`` and ``baseline_m``.
    step_px : float, pixels

    Returns
    -------
    step : array of float64, metres (first order in the step)
    """
    z = np.asarray(z, dtype=np.float64)
    return z ** 2 * step_px / (spec.fx * spec.baseline_m)


# --------------------------------------------------------------------------------------------
# The base class


@dataclass
class _Frame:
    """What one ``apply`` call knows besides the depth."""

    spec: KinectSpec
    normals: np.ndarray | None
    projector_visible: np.ndarray | None
    _theta: np.ndarray | None = None

    @property
    def theta(self) -> np.ndarray:
        if self._theta is None:
            self._theta = incidence_angle(self.normals, self.spec)
        return self._theta


def _check_number(name: str, value, *, low: float = 0.0, high: float = math.inf,
                  strict: bool = False) -> None:
    try:
        ok = math.isfinite(value) and not isinstance(value, bool)
        ok = ok and (value > low if strict else value >= low) and value <= high
    except TypeError:
        ok = False
    if not ok:
        bound = f"> {low:g}" if strict else f">= {low:g}"
        extra = f" and <= {high:g}" if math.isfinite(high) else ""
        raise ValueError(f"{name} must be a finite number {bound}{extra}, got {value!r}")


def _check_fb_overrides(model) -> None:
    """Check a model's optional ``focal_px`` / ``baseline_m`` overrides (None: the spec's)."""
    for name in ("focal_px", "baseline_m"):
        if getattr(model, name) is not None:
            _check_number(name, getattr(model, name), strict=True)


def _depth_from_disparity(fb: float, disparity: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """``z = fb / d`` in place where a reading (``valid``) has ``d > 0``, 0 elsewhere: the way
    back from disparity (pixels) to depth (metres) of the disparity-domain noise models.

    Parameters
    ----------
    fb : float, pixel-metres
    disparity : (h, w) float64, pixels; overwritten with the depth
    valid : (h, w) bool

    Returns
    -------
    (h, w) float64, metres: ``disparity`` itself
    """
    lost = np.greater(disparity, 0.0)
    lost &= valid
    np.logical_not(lost, out=lost)
    np.copyto(disparity, 1.0, where=lost)
    np.divide(fb, disparity, out=disparity)
    np.copyto(disparity, 0.0, where=lost)
    return disparity


def _focal_times_baseline(spec: KinectSpec, focal_px: float | None,
                          baseline_m: float | None) -> float:
    """``f * b`` in pixel-metres, disparity = f b / depth: the spec's unless overridden."""
    focal = spec.fx if focal_px is None else focal_px
    baseline = spec.baseline_m if baseline_m is None else baseline_m
    return focal * baseline


@dataclass(frozen=True)
class NoiseModel:
    """Base of the depth noise models; ``name`` identifies the model in capture.json.

    Subclasses set ``needs`` to the inputs they cannot work without (``"normals"``,
    ``"projector_visible"``); :meth:`apply` refuses to run without them.
    """

    name: ClassVar[str] = ""
    needs: ClassVar[frozenset[str]] = frozenset()

    def required_inputs(self) -> frozenset[str]:
        """The keyword inputs of :meth:`apply` this model needs (besides depth and spec)."""
        return self.needs

    def apply(self, depth: np.ndarray, rng=None, *, spec: KinectSpec = KINECT_V1,
              normals: np.ndarray | None = None,
              projector_visible: np.ndarray | None = None) -> np.ndarray:
        """Return a noisy copy of ``depth``.

        Parameters
        ----------
        depth : (H, W) float, metres along the optical axis, 0 = no reading
        rng : numpy.random.Generator, int or None
            Passed to ``numpy.random.default_rng``.
        spec : KinectSpec
            Its ``[min_range_m, max_range_m]`` is the range a noisy reading must stay in; its
            focal length and baseline set the quantisation. Models that use the geometry need
            ``(H, W) = (spec.height, spec.width)``.
        normals : (H, W, 3) float, camera frame, optional
            Surface normal at every reading (``DepthRenderer.render_with_normals``); needed by
            the models using the incidence angle (axial, lateral, grazing dropout).
        projector_visible : (H, W) bool, optional
            Whether the projector sees each pixel's surface point
            (``DepthRenderer.projector_visibility``); needed by :class:`ProjectorShadow`.

        Returns
        -------
        noisy : (H, W) array of the same dtype as ``depth`` (float64 for integer input)

        Raises
        ------
        ValueError
            A bad array, or an input the model needs is missing.
        """
        depth = np.asarray(depth)
        if depth.ndim != 2:
            raise ValueError(f"depth must be a 2-D image, got shape {depth.shape}")
        needs = self.required_inputs()
        if needs and depth.shape != (spec.height, spec.width):
            raise ValueError(f"depth must have shape (spec.height, spec.width) = ({spec.height}, "
                             f"{spec.width}) for noise {self.name!r}, got {depth.shape}")
        given = {"normals": normals, "projector_visible": projector_visible}
        for key in sorted(needs):
            if given[key] is None:
                raise ValueError(f"noise {self.name!r} needs {key}=... (from the renderer: "
                                 f"{_SOURCE[key]}), got None")
        if normals is not None:
            normals = np.asarray(normals, dtype=np.float64)
            if normals.shape != depth.shape + (3,):
                raise ValueError(f"normals must have shape {depth.shape + (3,)}, got "
                                 f"{normals.shape}")
        if projector_visible is not None:
            projector_visible = np.asarray(projector_visible)
            if projector_visible.shape != depth.shape or projector_visible.dtype != bool:
                raise ValueError(f"projector_visible must be a bool array of shape "
                                 f"{depth.shape}, got {projector_visible.dtype} "
                                 f"{projector_visible.shape}")
        dtype = depth.dtype if depth.dtype.kind == "f" else np.dtype(np.float64)
        source = depth.astype(np.float64)
        valid = source > 0
        source[~valid] = 0.0                   # NaN and negative values: no reading
        frame = _Frame(spec, normals, projector_visible)
        noisy = self._perturb(source, valid, np.random.default_rng(rng), frame)
        in_range = (noisy > 0) & (noisy >= spec.min_range_m) & (noisy <= spec.max_range_m)
        return np.where(in_range, noisy, 0.0).astype(dtype, copy=False)

    def _perturb(self, depth: np.ndarray, valid: np.ndarray, rng: np.random.Generator,
                 frame: _Frame) -> np.ndarray:
        """The noisy depth (float64, 0 = dropped) from the ideal one (0 where not ``valid``)."""
        raise NotImplementedError

    def to_dict(self) -> dict:
        """``{"name": ..., <parameters>}``; ``noise_from_dict(d)`` rebuilds the model."""
        return {"name": self.name, **asdict(self)}


_SOURCE = {"normals": "DepthRenderer.render_with_normals",
           "projector_visible": "DepthRenderer.projector_visibility"}


# --------------------------------------------------------------------------------------------
# Simple models


@dataclass(frozen=True)
class NoNoise(NoiseModel):
    """The ideal sensor: readings pass unchanged (only the range limit applies)."""

    name: ClassVar[str] = "none"

    def _perturb(self, depth, valid, rng, frame):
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
        _check_number("sigma_m", self.sigma_m)

    def _perturb(self, depth, valid, rng, frame):
        # draw for every pixel (not only valid ones) so the stream does not depend on the scene
        return np.where(valid, depth + self.sigma_m * rng.standard_normal(depth.shape), 0.0)


# --------------------------------------------------------------------------------------------
# The Kinect v1 models


@dataclass(frozen=True)
class AxialNoise(NoiseModel):
    """Depth noise along the ray, growing with depth and incidence (Nguyen et al. 2012).

    ``sigma_z = a_m + b_m (z - z0_m)^2`` for incidence ``theta <= angle_deg``, plus
    ``c_m / sqrt(z) * theta^2 / (pi/2 - theta)^2`` above it. Needs ``normals``.

    Parameters
    ----------
    a_m, b_m, z0_m, c_m : float
        The published fit: 0.0012 m, 0.0019 m^-1, 0.4 m, 0.0001 m^1.5.
    angle_deg : float, degrees
        Incidence angle above which the angular term applies (60).
    """

    name: ClassVar[str] = "axial"
    needs: ClassVar[frozenset[str]] = frozenset({"normals"})
    a_m: float = 0.0012
    b_m: float = 0.0019
    z0_m: float = 0.4
    c_m: float = 0.0001
    angle_deg: float = 60.0

    def __post_init__(self) -> None:
        for name in ("a_m", "b_m", "z0_m", "c_m"):
            _check_number(name, getattr(self, name))
        _check_number("angle_deg", self.angle_deg, high=90.0)

    def sigma(self, z: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """``sigma_z`` (metres) at depth ``z`` (metres) and incidence ``theta`` (radians)."""
        z, theta = np.broadcast_arrays(np.asarray(z, np.float64), np.asarray(theta, np.float64))
        steep = theta > math.radians(self.angle_deg)
        if z.ndim == 0:
            sigma = self.a_m + self.b_m * (z - self.z0_m) ** 2
            return sigma + self._angular(z, theta) if steep else sigma
        sigma = z - self.z0_m
        np.square(sigma, out=sigma)
        sigma *= self.b_m
        sigma += self.a_m
        # + c / sqrt(z) * theta^2 / graze^2 where steep, in place, in the formula's order
        graze = np.subtract(_HALF_PI, theta)
        np.maximum(graze, _MIN_GRAZE, out=graze)
        np.square(graze, out=graze)
        angular = np.maximum(z, 1e-6)
        np.sqrt(angular, out=angular)
        np.divide(self.c_m, angular, out=angular)
        angular *= np.square(theta)
        angular /= graze
        np.add(sigma, angular, out=sigma, where=steep)
        return sigma

    def _angular(self, z: np.ndarray, theta: np.ndarray) -> np.ndarray:
        graze = np.maximum(_HALF_PI - theta, _MIN_GRAZE)
        return self.c_m / np.sqrt(np.maximum(z, 1e-6)) * theta ** 2 / graze ** 2

    def _perturb(self, depth, valid, rng, frame):
        draw = rng.standard_normal(depth.shape)
        noisy = self.sigma(depth, frame.theta)
        noisy *= draw
        noisy += depth
        np.copyto(noisy, 0.0, where=~valid)
        return noisy


@dataclass(frozen=True)
class LateralNoise(NoiseModel):
    """Pixel-position noise: each pixel reads a neighbour's depth (Nguyen et al. 2012).

    Offsets along rows and columns are drawn from ``N(0, sigma_L)``, ``sigma_L = sigma0_px +
    k_px * theta / (pi/2 - theta)``, and rounded to whole pixels; what moves is where depth
    edges (silhouettes, shadows) fall. A flat wall facing the sensor is left unchanged. Needs
    ``normals`` (for pixels without a reading, ``theta = 0``).

    Parameters
    ----------
    sigma0_px, k_px : float, pixels
        The published fit: 0.8 and 0.035.
    """

    name: ClassVar[str] = "lateral"
    needs: ClassVar[frozenset[str]] = frozenset({"normals"})
    sigma0_px: float = 0.8
    k_px: float = 0.035

    def __post_init__(self) -> None:
        _check_number("sigma0_px", self.sigma0_px)
        _check_number("k_px", self.k_px)

    def sigma_px(self, theta: np.ndarray) -> np.ndarray:
        """``sigma_L`` (pixels) at incidence ``theta`` (radians)."""
        theta = np.asarray(theta, dtype=np.float64)
        if theta.ndim == 0:
            return self.sigma0_px + self.k_px * theta / np.maximum(_HALF_PI - theta, _MIN_GRAZE)
        graze = np.subtract(_HALF_PI, theta)
        np.maximum(graze, _MIN_GRAZE, out=graze)
        sigma = np.multiply(self.k_px, theta)
        sigma /= graze
        sigma += self.sigma0_px
        return sigma

    def _perturb(self, depth, valid, rng, frame):
        height, width = depth.shape
        draw = rng.standard_normal((2, height, width))
        sigma = self.sigma_px(np.where(valid, frame.theta, 0.0))
        # the pixel each one reads, clipped to the image, as a flat index
        offset = np.multiply(sigma, draw[0], out=draw[0])
        np.rint(offset, out=offset)
        offset += np.arange(height, dtype=np.float64)[:, None]
        np.clip(offset, 0, height - 1, out=offset)
        index = offset.astype(np.intp)
        index *= width
        offset = np.multiply(sigma, draw[1], out=draw[1])
        np.rint(offset, out=offset)
        offset += np.arange(width, dtype=np.float64)[None, :]
        np.clip(offset, 0, width - 1, out=offset)
        index += offset.astype(np.intp)
        return depth.ravel().take(index)


@dataclass(frozen=True)
class DisparityQuantisation(NoiseModel):
    """Structured-light depth steps: disparity rounded to ``step_px`` pixels.

    ``d = f b / z`` is rounded to a multiple of ``step_px``, and ``z = f b / d`` recomputed, so
    distinct depths are spaced by ``z^2 step_px / (f b)``. Deterministic.

    Parameters
    ----------
    step_px : float, pixels, > 0
        1/8 pixel on the Kinect v1 (Khoshelham & Oude Elberink 2012).
    focal_px : float, pixels, optional
        ``f``; the spec's ``fx`` by default.
    baseline_m : float, metres, optional
        ``b``; the spec's ``baseline_m`` (0.075) by default.
    """

    name: ClassVar[str] = "quantisation"
    step_px: float = 0.125
    focal_px: float | None = None
    baseline_m: float | None = None

    def __post_init__(self) -> None:
        _check_number("step_px", self.step_px, strict=True)
        _check_fb_overrides(self)

    def fb(self, spec: KinectSpec) -> float:
        """``f * b`` in pixel-metres."""
        return _focal_times_baseline(spec, self.focal_px, self.baseline_m)

    def _perturb(self, depth, valid, rng, frame):
        fb = self.fb(frame.spec)
        # in one array, each operation that of the formula: d = fb / z where a reading (0
        # elsewhere), rounded to the step, z = fb / d where d > 0 (0 elsewhere)
        positive = depth > 0
        work = np.where(positive, depth, 1.0)
        np.divide(fb, work, out=work)
        positive &= valid
        np.copyto(work, 0.0, where=~positive)
        work /= self.step_px
        np.rint(work, out=work)
        work *= self.step_px
        return _depth_from_disparity(fb, work, valid)


@dataclass(frozen=True)
class ProjectorShadow(NoiseModel):
    """No reading where the IR projector cannot see the surface point (its shadow).

    The pattern the camera decodes comes from the projector ``spec.baseline_m`` to the side; a
    surface point hidden from it has no pattern and no depth. The visibility comes from the
    renderer's second ray cast (``projector_visible``), which this model needs.
    """

    name: ClassVar[str] = "shadow"
    needs: ClassVar[frozenset[str]] = frozenset({"projector_visible"})

    def _perturb(self, depth, valid, rng, frame):
        return np.where(frame.projector_visible, depth, 0.0)


@dataclass(frozen=True)
class FilledShadow(ProjectorShadow):
    """The projector's shadow with its edges read anyway (issue 18).

    Real frames lose less next to an object than the geometric shadow: the sensor's
    correlation window (about 9 px) straddling the shadow's edge still matches on its lit part,
    and a depth image registered to the colour camera (TUM's) sees the shadow from 2.5 cm
    nearer the projector. Here a shadowed pixel within ``fill_px`` pixels along its row of a
    lit reading keeps its depth; the rest of the shadow has none. On the TUM cabinet the
    geometric shadow alone leaves 18 % of the pixels near depth edges without a reading where
    the real frames have 11 %. Needs ``projector_visible``.

    Parameters
    ----------
    fill_px : int, >= 0
        Pixels from each lit side of a shadow that read depth (0: :class:`ProjectorShadow`).
    """

    name: ClassVar[str] = "shadow-filled"
    fill_px: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.fill_px, bool) or int(self.fill_px) != self.fill_px \
                or self.fill_px < 0:
            raise ValueError(f"fill_px must be an integer >= 0, got {self.fill_px!r}")

    def _perturb(self, depth, valid, rng, frame):
        lit = frame.projector_visible & valid
        reach = int(self.fill_px)
        if reach > 0:
            grown = lit.copy()
            for k in range(1, min(reach, lit.shape[1] - 1) + 1):
                grown[:, k:] |= lit[:, :-k]
                grown[:, :-k] |= lit[:, k:]
            lit = grown & valid
        return np.where(lit | frame.projector_visible, depth, 0.0)


@dataclass(frozen=True)
class Dropout(NoiseModel):
    """Missing readings at grazing incidence and at depth edges.

    Parameters
    ----------
    max_incidence_deg : float or None, degrees
        Readings whose incidence angle exceeds this are dropped (the pattern smears out);
        ``None`` turns it off. Needs ``normals`` when set.
    edge_jump_ratio : float, > 0
        A pixel is on a depth edge when a 4-neighbour's reading differs from its own by more
        than this share of its depth, or when a neighbour has no reading.
    edge_probability : float in [0, 1]
        Chance that an edge pixel is dropped (drawn per pixel).
    """

    name: ClassVar[str] = "dropout"
    max_incidence_deg: float | None = 80.0
    edge_jump_ratio: float = 0.05
    edge_probability: float = 0.5

    def __post_init__(self) -> None:
        if self.max_incidence_deg is not None:
            _check_number("max_incidence_deg", self.max_incidence_deg, high=90.0)
        _check_number("edge_jump_ratio", self.edge_jump_ratio, strict=True)
        _check_number("edge_probability", self.edge_probability, high=1.0)

    def required_inputs(self) -> frozenset[str]:
        return frozenset({"normals"}) if self.max_incidence_deg is not None else frozenset()

    def _perturb(self, depth, valid, rng, frame):
        draw = rng.random(depth.shape)
        edge = depth_edges(depth, self.edge_jump_ratio)
        keep = valid & ~(edge & (draw < self.edge_probability))
        if self.max_incidence_deg is not None:
            keep &= frame.theta <= math.radians(self.max_incidence_deg)
        return np.where(keep, depth, 0.0)


def depth_edges(depth: np.ndarray, jump_ratio: float) -> np.ndarray:
    """Readings next to a depth discontinuity or a missing reading (4-neighbourhood).

    Parameters
    ----------
    depth : (H, W) float, metres, 0 = no reading
    jump_ratio : float
        A neighbour differing by more than ``jump_ratio * depth`` makes an edge.

    Returns
    -------
    edge : (H, W) bool, False where ``depth == 0``
    """
    depth = np.ascontiguousarray(depth, dtype=np.float64)
    height, width = depth.shape
    # each pair of 4-neighbours once, on the flattened image (contiguous, several times faster
    # than 2-D slices): |a - b| is the same seen from either side, the threshold is the
    # centre's; outside the image the neighbour is the pixel itself (never an edge), and the
    # last pixel of a row is no neighbour of the next row's first
    flat = depth.ravel()
    missing = flat <= 0
    limit = flat * jump_ratio
    edge = np.zeros(flat.size, dtype=bool)
    jump = np.empty(flat.size)
    big = np.empty(flat.size, dtype=bool)
    for step, along_row in ((width, False), (1, True)):   # the pixel below, to the right
        n = flat.size - step
        if n <= 0:
            continue
        gap, flag = jump[:n], big[:n]
        np.subtract(flat[step:], flat[:n], out=gap)
        np.abs(gap, out=gap)
        for centre, other in ((slice(0, n), slice(step, None)), (slice(step, None),
                                                                  slice(0, n))):
            np.greater(gap, limit[centre], out=flag)
            flag |= missing[other]
            if along_row:
                flag[width - 1::width] = False
            edge[centre] |= flag
    edge &= ~missing
    return edge.reshape(height, width)


# --------------------------------------------------------------------------------------------
# The real sensor's structure (issue 18): what white per-pixel noise cannot show


def correlated_field(white: np.ndarray, row_length_px: float,
                     column_length_px: float) -> np.ndarray:
    """A unit-variance Gaussian field with exponential autocorrelation, from white noise.

    A first-order recursive filter along the rows and then along the columns (separable
    AR(1)), each stage started in its stationary state, so the field's correlation between two
    pixels ``k`` columns apart is ``exp(-k / row_length_px)`` and ``l`` rows apart
    ``exp(-l / column_length_px)``; the variance is 1 everywhere.

    Parameters
    ----------
    white : (H, W) float
        Independent standard normal draws.
    row_length_px, column_length_px : float, pixels, >= 0
        Correlation lengths along a row (between columns) and along a column (between rows);
        0 leaves that direction uncorrelated.

    Returns
    -------
    field : (H, W) float64
    """
    if row_length_px > 0:
        # along a row: the recursion runs over the columns, the first axis of the transpose
        # (a copy of ``white``, which is left as it was)
        work = np.array(np.asarray(white).T, dtype=np.float64, order="C")
        _ar1_along_first_axis(work, row_length_px)
        field = np.ascontiguousarray(work.T)
    else:
        field = np.array(white, dtype=np.float64)
    if column_length_px > 0:
        _ar1_along_first_axis(field, column_length_px)
    return field


def _ar1_along_first_axis(work: np.ndarray, length: float) -> None:
    """In place, the stationary first-order recursion ``y[0] = x[0]``, ``y[n] = a y[n-1] +
    g x[n]`` (``a = exp(-1 / length)``, ``g = sqrt(1 - a^2)``) along axis 0 of a C-contiguous
    (N, M) float64 array, every column at once.

    The same arithmetic, in the same order, as ``scipy.signal.lfilter([g], [1, -a])`` on the
    first sample divided by ``g`` (so the bytes are those of the lfilter version this
    replaces), without importing ``scipy.signal`` (about 1.3 s on first use); one vector
    operation of length M per step, N steps.
    """
    a = math.exp(-1.0 / length)
    gain = math.sqrt(1.0 - a * a)
    work[0] /= gain                   # the first sample already has the stationary variance
    work *= gain
    previous = np.empty(work.shape[1])
    # the rows' views made once and the ufuncs called directly: the loop's cost is the calls
    # (two per step on rows of 480-640 values), not the arithmetic
    rows = list(work)
    multiply, add = np.multiply, np.add
    for before, row in zip(rows, rows[1:]):
        multiply(before, a, out=previous)
        add(row, previous, out=row)


@dataclass(frozen=True)
class CorrelatedAxialNoise(AxialNoise):
    """Axial noise correlated over the sensor's matching window (issue 18).

    The Kinect decodes depth by correlating a window of the speckle pattern, so neighbouring
    readings share most of their error: the error is ``scale * sigma_z(z, theta) * e`` with
    ``sigma_z`` Nguyen's fit (:class:`AxialNoise`) and ``e`` a unit-variance field,
    ``sqrt(1 - white_share)`` times an exponentially correlated field
    (:func:`correlated_field`) plus ``sqrt(white_share)`` times independent noise. So the
    autocorrelation of the error at a lag of ``k`` pixels along a row is
    ``(1 - white_share) exp(-k / row_length_px)``.

    Nguyen et al. measured their fit on the sensor's quantised output, so it already holds the
    quantisation's variance ``step^2 / 12``; with ``deduct_quantisation`` that variance is taken
    out (``sigma^2 - step^2 / 12``, floored at 0), so a :class:`DisparityQuantisation` after this
    model does not count it twice. Needs ``normals``.

    Parameters
    ----------
    a_m, b_m, z0_m, c_m, angle_deg : float
        Nguyen's fit (see :class:`AxialNoise`).
    scale : float, >= 0
        Multiplies ``sigma_z`` (1: the published fit).
    row_length_px, column_length_px : float, pixels, >= 0
        Correlation lengths along rows and columns.
    white_share : float in [0, 1]
        Share of the variance that is independent per pixel.
    deduct_quantisation : bool
    step_px : float, pixels, > 0
        The disparity step deducted (1/8 px).
    """

    name: ClassVar[str] = "axial-correlated"
    scale: float = 1.0
    row_length_px: float = 4.0
    column_length_px: float = 4.0
    white_share: float = 0.0
    deduct_quantisation: bool = True
    step_px: float = 0.125

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_number("scale", self.scale)
        _check_number("row_length_px", self.row_length_px)
        _check_number("column_length_px", self.column_length_px)
        _check_number("white_share", self.white_share, high=1.0)
        _check_number("step_px", self.step_px, strict=True)
        if not isinstance(self.deduct_quantisation, bool):
            raise ValueError(f"deduct_quantisation must be True or False, got "
                             f"{self.deduct_quantisation!r}")

    def effective_sigma(self, z: np.ndarray, theta: np.ndarray, spec: KinectSpec) -> np.ndarray:
        """The error's standard deviation (metres) this model adds at depth ``z`` (metres) and
        incidence ``theta`` (radians): ``scale * sigma_z``, less the quantisation's share."""
        sigma = self.sigma(z, theta)
        if sigma.ndim == 0:
            sigma = self.scale * sigma
            if self.deduct_quantisation:
                step = quantisation_step(z, spec, step_px=self.step_px)
                sigma = np.sqrt(np.maximum(sigma * sigma - step * step / 12.0, 0.0))
            return sigma
        # in place: sqrt(max((scale sigma)^2 - (z^2 step / (f b))^2 / 12, 0))
        if self.scale != 1.0:
            sigma *= self.scale
        if self.deduct_quantisation:
            np.square(sigma, out=sigma)
            step = np.square(z)
            step *= self.step_px / (spec.fx * spec.baseline_m)
            np.square(step, out=step)
            step /= 12.0
            sigma -= step
            np.maximum(sigma, 0.0, out=sigma)
            np.sqrt(sigma, out=sigma)
        return sigma

    def _perturb(self, depth, valid, rng, frame):
        # one field per pixel, and a second only when a white share is asked for: the stream
        # depends on the parameters, never on the scene
        error = correlated_field(rng.standard_normal(depth.shape), self.row_length_px,
                                 self.column_length_px)
        if self.white_share > 0:
            error *= math.sqrt(1.0 - self.white_share)
            error += math.sqrt(self.white_share) * rng.standard_normal(depth.shape)
        error *= self.effective_sigma(depth, frame.theta, frame.spec)
        error += depth
        np.copyto(error, 0.0, where=~valid)
        return error


@dataclass(frozen=True)
class EdgeLateralNoise(LateralNoise):
    """Lateral noise where it shows: only within ``reach_px`` of a depth discontinuity.

    :class:`LateralNoise` moves every pixel, which on a slanted floor reads as extra depth
    noise (the floor's depth changes from pixel to pixel); the real sensor's lateral error
    moves the edges of surfaces. Here a pixel reads its neighbour only when a depth edge
    (:func:`depth_edges`: a jump above ``edge_jump_ratio`` of the depth, or a missing neighbour)
    lies within ``reach_px`` pixels. Needs ``normals``.

    Two uniforms are drawn for every pixel (the stream does not depend on the scene) and made
    standard normal by Box-Muller where an edge is near (until session 5: two normal draws
    per pixel; the same law, other bytes).

    Parameters
    ----------
    sigma0_px, k_px : float, pixels
        Nguyen's fit (see :class:`LateralNoise`).
    reach_px : int, >= 0
    edge_jump_ratio : float, > 0
    """

    name: ClassVar[str] = "lateral-edges"
    reach_px: int = 2
    edge_jump_ratio: float = 0.05

    def __post_init__(self) -> None:
        super().__post_init__()
        if isinstance(self.reach_px, bool) or int(self.reach_px) != self.reach_px \
                or self.reach_px < 0:
            raise ValueError(f"reach_px must be an integer >= 0, got {self.reach_px!r}")
        _check_number("edge_jump_ratio", self.edge_jump_ratio, strict=True)

    def _perturb(self, depth, valid, rng, frame):
        height, width = depth.shape
        # two uniforms per pixel, whatever the scene (the stream does not depend on it), made
        # standard normal by Box-Muller only where an edge is near: a normal draw for every
        # pixel cost 3/4 of this model's time
        draw = rng.random((2, height, width))
        edge = depth_edges(depth, self.edge_jump_ratio)
        # missing readings next to a reading are edges too (a silhouette's far side)
        edge |= ~valid & _dilate(valid, 1)
        near = _dilate(edge, int(self.reach_px))
        rows, cols = np.nonzero(near)
        if rows.size == 0:
            return depth
        radius = np.sqrt(-2.0 * np.log1p(-draw[0, rows, cols]))     # 1 - u in (0, 1]
        angle = (2.0 * math.pi) * draw[1, rows, cols]
        theta = (_incidence_at(frame, rows, cols) if frame.normals is not None
                 else np.zeros(rows.size))
        sigma = self.sigma_px(np.where(valid[rows, cols], theta, 0.0))
        sigma *= radius
        src_rows = np.clip(rows + np.rint(sigma * np.cos(angle)), 0, height - 1)
        src_cols = np.clip(cols + np.rint(sigma * np.sin(angle)), 0, width - 1)
        out = depth.copy()
        out[rows, cols] = depth[src_rows.astype(np.intp), src_cols.astype(np.intp)]
        return out


def _incidence_at(frame: _Frame, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The incidence angle (radians) at the pixels ``(rows, cols)`` only, (n,) float64: the
    frame's whole image if it was computed already, else these pixels' own (the same formula
    as :func:`incidence_angle`)."""
    if frame._theta is not None:
        return frame._theta[rows, cols]
    rx, ry, rz, ray_length = _ray_components(frame.spec)
    normals = frame.normals[rows, cols]
    length = np.sqrt(np.einsum("ij,ij->i", normals, normals)) * ray_length[rows, cols]
    dot = np.abs(normals[:, 0] * rx[rows, cols] + normals[:, 1] * ry[rows, cols]
                 + normals[:, 2] * rz[rows, cols])
    cos = np.divide(dot, length, out=np.zeros_like(dot), where=length > 0)
    return np.arccos(np.clip(cos, 0.0, 1.0))


def _dilate(mask: np.ndarray, reach: int) -> np.ndarray:
    """``mask`` grown by ``reach`` pixels in a square (a (2 reach + 1)^2 binary dilation), by
    shifted ORs along each axis (several times faster than scipy's general dilation)."""
    out = mask.copy()
    for axis in (0, 1):
        grown = out.copy()
        n = out.shape[axis]
        for k in range(1, min(reach, n - 1) + 1):
            if axis == 0:
                grown[k:] |= out[:-k]
                grown[:-k] |= out[k:]
            else:
                grown[:, k:] |= out[:, :-k]
                grown[:, :-k] |= out[:, k:]
        out = grown
    return out


def _logistic(x: np.ndarray) -> np.ndarray:
    """``1 / (1 + exp(-x))``, float64 (a new array), 0 without a warning where ``exp(-x)``
    overflows; numpy only (``scipy.special`` costs about 0.3 s to import)."""
    out = np.negative(np.asarray(x, dtype=np.float64))
    with np.errstate(over="ignore"):
        if out.ndim == 0:
            return 1.0 / (1.0 + np.exp(out))
        np.exp(out, out=out)
    out += 1.0
    return np.reciprocal(out, out=out)


#: Abramowitz & Stegun 7.1.26: ``erf(x) = 1 - (a1 t + ... + a5 t^5) exp(-x^2)``,
#: ``t = 1 / (1 + p x)`` for ``x >= 0``, absolute error below 1.5e-7.
_AS_P = 0.3275911
_AS_A = (0.254829592, -0.284496736, 1.421413741, -1.453152027, 1.061405429)


def normal_cdf(x: np.ndarray) -> np.ndarray:
    """The standard normal distribution function ``Phi(x)``, a new array: float32 for float32
    input (about 5x faster), float64 otherwise.

    Abramowitz & Stegun's formula 7.1.26 for ``erf`` (absolute error below 1.5e-7 in ``erf``,
    so below 7.5e-8 in ``Phi``; in float32 below 3e-7), numpy only: ``scipy.special.ndtr``
    would cost about 0.4 s to import on the sensor's path, which imports no scipy.
    """
    x = np.asarray(x)
    real = np.float32 if x.dtype == np.float32 else np.float64
    x = x.astype(real, copy=False)
    z = np.abs(x)
    z *= real(1.0 / math.sqrt(2.0))
    t = z * real(_AS_P)
    t += real(1.0)
    np.reciprocal(t, out=t)
    poly = t * real(_AS_A[4])
    for a in _AS_A[3::-1]:               # Horner: ((a5 t + a4) t + a3) t ... + a1) t
        poly += real(a)
        poly *= t
    np.square(z, out=z)
    np.negative(z, out=z)
    np.exp(z, out=z)
    poly *= z                            # erfc(|x| / sqrt 2) = 2 Phi(-|x|)
    # Phi(x) = 1/2 + sign(x) (1/2 - Phi(-|x|))
    np.multiply(poly, real(-0.5), out=poly)
    poly += real(0.5)
    np.copysign(poly, x, out=poly)
    poly += real(0.5)
    return poly


@functools.lru_cache(maxsize=8)
def _blob_weights(blob_px: float) -> tuple[int, int, np.ndarray]:
    """The smoothing of :func:`clumped_uniforms` along one axis: ``(spacing, reach, w)``.
    Nodes lie ``spacing`` pixels apart (``round(blob_px)``, at least 1); pixel ``q spacing +
    r`` takes ``w[r, o]`` of node ``q + o - reach`` (``o = 0 .. 2 reach``), a Gaussian of sd
    ``blob_px`` cut at about 3.5 sd, each row of ``w`` of unit length (so the smoothed field
    has variance 1 at every pixel); read-only."""
    spacing = max(1, round(blob_px))
    reach = math.ceil(3.5 * blob_px / spacing)
    offsets = (np.arange(2 * reach + 1) - reach) * spacing          # node minus pixel q s
    w = np.exp(-0.5 * ((np.arange(spacing)[:, None] - offsets[None, :]) / blob_px) ** 2)
    w /= np.sqrt(np.einsum("ij,ij->i", w, w))[:, None]
    w = w.astype(np.float32)
    w.flags.writeable = False
    return spacing, reach, w


def _smooth_nodes(nodes: np.ndarray, n: int, spacing: int, reach: int,
                  w: np.ndarray) -> np.ndarray:
    """Along axis 0: ``(count, M)`` node values to ``(n, M)`` pixel values, pixel ``q spacing
    + r`` the sum over ``o`` of ``w[r, o] nodes[q + o]`` (a banded product; the dense one
    would be mostly zeros)."""
    blocks = -(-n // spacing)
    out = np.zeros((blocks, spacing) + nodes.shape[1:], dtype=nodes.dtype)
    for o in range(2 * reach + 1):
        weight = w[:, o].reshape((1, spacing) + (1,) * (nodes.ndim - 1))
        out += nodes[o:o + blocks, None] * weight
    return out.reshape((blocks * spacing,) + nodes.shape[1:])[:n]


def clumped_uniforms(rng: np.random.Generator, shape: tuple[int, int],
                     blob_px: float) -> np.ndarray:
    """Uniform(0, 1) values per pixel that are spatially correlated over ``blob_px`` pixels.

    A Gaussian copula: independent standard normals on a grid of nodes about ``blob_px``
    apart (``round(blob_px)`` pixels, reaching 3.5 ``blob_px`` beyond the image), smoothed
    onto the pixels by a Gaussian kernel of sd ``blob_px`` (separable, banded) and normalised
    to unit variance at every pixel, then put through the normal distribution function
    (:func:`normal_cdf`). Each pixel's value is uniform, so a reading kept where the value is
    below its keep probability is kept with exactly that probability; neighbours share their
    value, so the readings lost come in blobs. Two pixels ``d`` apart are correlated by about
    ``exp(-d^2 / (4 blob_px^2))`` in the underlying field.

    Parameters
    ----------
    rng : numpy.random.Generator
        Draws one normal per node (the node grid's size depends on the shape and ``blob_px``
        only, never on the scene).
    shape : (H, W)
    blob_px : float, pixels, > 0
        The sd of the smoothing kernel: the blobs' scale.

    Returns
    -------
    u : (H, W) float32 in [0, 1]
        Float32 throughout (five times faster than float64 on the sensor's path; the uniforms
        are right to about 3e-7).
    """
    height, width = (int(v) for v in shape)
    spacing, reach, w = _blob_weights(float(blob_px))
    count = [-(-n // spacing) + 2 * reach for n in (height, width)]
    white = rng.standard_normal(count, dtype=np.float32)
    # along the rows (the smaller intermediate first), then along the columns
    half = _smooth_nodes(white.T, width, spacing, reach, w).T       # (ny, W)
    field = _smooth_nodes(np.ascontiguousarray(half), height, spacing, reach, w)
    return normal_cdf(field)


#: ``1 + exp(-x)`` is exactly 1.0 in float64 from here up (``exp(-37) < 2^-53``), so the
#: logistic is exactly 1 and a factor of it can be left out.
_LOGISTIC_ONE = 37.0


@dataclass(frozen=True)
class GradualDropout(Dropout):
    """Dropout that rises smoothly with the incidence angle and the range (issue 18).

    A reading is kept with probability
    ``(1 - base_probability) (1 - c L((theta - incidence50_deg) / incidence_width_deg))
    (1 - L((z - range50_m) / range_width_m)) (1 - L((rho2 - corner50) / corner_width))``,
    ``L`` the logistic function, drawn per pixel; depth edges drop as in :class:`Dropout`, and
    ``max_incidence_deg`` (a hard cut) is off by default. Needs ``normals``.

    ``c`` (``incidence_ceiling``) is the most the angle can take: on the TUM sample's floor the
    share without a reading levels off near half past 75 deg in the middle of the image rather
    than reaching 1 (the pattern smears but much of it still decodes). ``rho2`` is the squared
    distance of a pixel from the principal point, 1 at the image's corners
    (``((u - cx)^2 + (v - cy)^2) / ((W/2)^2 + (H/2)^2)``): the IR image darkens towards its
    corners (lens and projector fall-off), and real frames lose readings there at any angle
    (0-4 % in the middle, 27 % beyond ``rho2`` 0.6 on the TUM floor below 60 deg). The corner
    term is off with ``corner50 = None`` (the default), the ceiling with 1; both then give the
    same draws and the same bytes as before they existed.

    One uniform per pixel decides a reading's fate: it is kept when the draw is below the
    product of the gradual chance and, at a depth edge, ``1 - edge_probability`` (the two
    losses are independent). Until session 5 each loss had its own draw: the same law, other
    bytes.

    With ``blob_px > 0`` (session 6) the uniforms are not independent but a smooth field
    (:func:`clumped_uniforms`): each reading is still lost with the same probability (the
    marginal rate), but neighbours lose theirs together, in blobs of about ``blob_px`` pixels'
    scale, as a real Kinect's do (its matching window fails over a region; the TUM frames'
    meshes have few holes, the independent draws' many one-pixel ones). ``blob_px = 0`` (the
    default) keeps the independent draws and their bytes.

    Parameters
    ----------
    max_incidence_deg, edge_jump_ratio, edge_probability
        As :class:`Dropout`.
    incidence50_deg : float, degrees
        Incidence at which half the readings are lost to the angle.
    incidence_width_deg : float, degrees, > 0
        Width of that rise (10 % to 90 % over ``4.4 * width``).
    range50_m, range_width_m : float, metres
        The same for the depth ``z``.
    base_probability : float in [0, 1]
        Readings lost anywhere (before angle and range).
    incidence_ceiling : float in [0, 1]
        The largest share of the readings the angle takes (1: all, at grazing incidence).
    corner50 : float in [0, 4] or None
        ``rho2`` at which half the readings are lost towards the corners; None: no corner loss.
    corner_width : float, > 0
        Width of that rise in ``rho2``.
    blob_px : float, pixels, >= 0
        The scale of the dropout's blobs (the smoothing sd of :func:`clumped_uniforms`); 0:
        independent draws per pixel.
    table_incidence_deg : tuple of float or None, degrees
        The incidence angles of the keep table's rows (its bins' centres), increasing.
    table_range_m : tuple of float or None, metres
        The depths of its columns, increasing.
    table_keep : tuple of tuples of float in [0, 1] or None, (rows, columns)
        A measured keep chance over (incidence, depth) (session 7): with it the angle's and
        the range's logistic curves (``incidence50_deg`` ... ``incidence_ceiling``) are not
        used; the chance is the table's, bilinear between its centres and constant beyond
        the outermost ones (:func:`table_keep_probability`), times ``1 -
        base_probability`` and the corner term. On a floor the angle and the depth go
        together, so a product of one curve in each (the logistic model) trades one against
        the other; a table over both follows the real frames' joint shares
        (``floorbench calibrate --dropout table``). ``None`` (the default) keeps the curves
        and the bytes they gave; the three are given together or not at all.
    """

    name: ClassVar[str] = "dropout-gradual"
    max_incidence_deg: float | None = None
    incidence50_deg: float = 80.0
    incidence_width_deg: float = 2.0
    range50_m: float = 6.0
    range_width_m: float = 0.8
    base_probability: float = 0.0
    incidence_ceiling: float = 1.0
    corner50: float | None = None
    corner_width: float = 0.1
    blob_px: float = 0.0
    table_incidence_deg: tuple | None = None
    table_range_m: tuple | None = None
    table_keep: tuple | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_number("blob_px", self.blob_px, high=1000.0)
        _check_keep_table(self)
        _check_number("incidence50_deg", self.incidence50_deg, high=180.0)
        _check_number("incidence_width_deg", self.incidence_width_deg, strict=True)
        _check_number("range50_m", self.range50_m)
        _check_number("range_width_m", self.range_width_m, strict=True)
        _check_number("base_probability", self.base_probability, high=1.0)
        _check_number("incidence_ceiling", self.incidence_ceiling, high=1.0)
        if self.corner50 is not None:
            _check_number("corner50", self.corner50, high=4.0)
        _check_number("corner_width", self.corner_width, strict=True)

    def required_inputs(self) -> frozenset[str]:
        return frozenset({"normals"})

    def keep_probability(self, z: np.ndarray, theta: np.ndarray,
                         rho2: np.ndarray | float | None = None) -> np.ndarray:
        """Chance that a reading at depth ``z`` (metres), incidence ``theta`` (radians) and
        squared image radius ``rho2`` (1 at the corners; :func:`image_radius2`) survives the
        angle, the range and the corner fall-off (edges aside), (broadcast) float64.

        ``1 - L(x) = L(-x)``: the kept share of each curve is the logistic of minus its
        argument. ``rho2`` is needed only with ``corner50`` set."""
        theta = np.asarray(theta, dtype=np.float64)
        z = np.asarray(z, dtype=np.float64)
        if self.table_keep is not None:
            keep = table_keep_probability(self, theta, z, incidence_scale=180.0 / math.pi)
            return self._corner_and_base(keep, rho2)
        argument = np.subtract(math.radians(self.incidence50_deg), theta)
        argument *= 180.0 / math.pi / self.incidence_width_deg
        if self.incidence_ceiling == 1.0:
            keep = _logistic(argument)
        else:
            keep = _logistic(-argument)
            keep *= -self.incidence_ceiling
            keep += 1.0
        # the range's factor is exactly 1 when every depth is far enough below range50_m
        # (the shipped preset: 50 % at 28 m, every reading within 8 m)
        if z.size and (self.range50_m - float(z.max())) / self.range_width_m < _LOGISTIC_ONE:
            argument = np.subtract(self.range50_m, z)
            argument /= self.range_width_m
            keep = keep * _logistic(argument)
        return self._corner_and_base(keep, rho2)

    def _corner_and_base(self, keep: np.ndarray, rho2) -> np.ndarray:
        """``keep`` times the corner fall-off (with ``corner50``) and ``1 -
        base_probability``."""
        if self.corner50 is not None:
            if rho2 is None:
                raise ValueError("keep_probability needs rho2 when corner50 is set")
            keep = keep * _logistic((self.corner50 - np.asarray(rho2, dtype=np.float64))
                                    / self.corner_width)
        if self.base_probability:
            keep = keep * (1.0 - self.base_probability)
        return keep

    def _perturb(self, depth, valid, rng, frame):
        # one uniform per pixel decides both losses: the edge's (edge_probability) and the
        # gradual one's are independent, so a reading is kept with the product of the two
        # chances (the same law as one draw for each, at half the draws); with blob_px the
        # uniforms are a smooth field, so the same chances are lost in blobs
        if self.blob_px > 0:
            draw = clumped_uniforms(rng, depth.shape, self.blob_px)
        else:
            draw = rng.random(depth.shape)
        rho2 = None if self.corner50 is None else image_radius2(frame.spec)
        keep = self.keep_probability(depth, frame.theta, rho2)
        if self.edge_probability > 0:
            edge = depth_edges(depth, self.edge_jump_ratio)
            np.multiply(keep, 1.0 - self.edge_probability, out=keep, where=edge)
        kept = np.less(draw, keep, out=np.empty(depth.shape, dtype=bool))
        kept &= valid
        if self.max_incidence_deg is not None:
            kept &= frame.theta <= math.radians(self.max_incidence_deg)
        return np.where(kept, depth, 0.0)

    def to_dict(self) -> dict:
        # blob_px = 0 (independent draws) is left out, so a model without blobs writes the
        # same capture.json and preset as before the field existed
        data = super().to_dict()
        if not self.blob_px:
            del data["blob_px"]
        # likewise the keep table (session 7) when there is none
        for key in _TABLE_FIELDS:
            if data[key] is None:
                del data[key]
        return data


#: :class:`GradualDropout`'s keep-table fields (session 7).
_TABLE_FIELDS = ("table_incidence_deg", "table_range_m", "table_keep")


def _check_keep_table(model: "GradualDropout") -> None:
    """Check a :class:`GradualDropout`'s keep table (all three fields or none) and store it
    as tuples (a preset file gives lists)."""
    given = [getattr(model, key) is not None for key in _TABLE_FIELDS]
    if not any(given):
        return
    if not all(given):
        missing = [key for key, ok in zip(_TABLE_FIELDS, given) if not ok]
        raise ValueError(f"table_keep needs table_incidence_deg, table_range_m and table_keep "
                         f"together; {missing[0]} is missing")
    axes = {}
    for key in ("table_incidence_deg", "table_range_m"):
        try:
            values = tuple(float(v) for v in getattr(model, key))
        except (TypeError, ValueError):
            raise ValueError(f"{key} must be a list of numbers, got "
                             f"{getattr(model, key)!r:.80}") from None
        if not values or not all(math.isfinite(v) for v in values) \
                or any(b <= a for a, b in zip(values, values[1:])):
            raise ValueError(f"{key} must be a non-empty list of finite, increasing numbers, "
                             f"got {list(values)!r:.80}")
        axes[key] = values
        object.__setattr__(model, key, values)
    rows, columns = len(axes["table_incidence_deg"]), len(axes["table_range_m"])
    try:
        table = tuple(tuple(float(v) for v in row) for row in model.table_keep)
    except (TypeError, ValueError):
        raise ValueError(f"table_keep must be a list of lists of numbers, got "
                         f"{model.table_keep!r:.80}") from None
    if len(table) != rows or any(len(row) != columns for row in table):
        raise ValueError(f"table_keep must have {rows} rows (table_incidence_deg) of {columns} "
                         f"values (table_range_m), got "
                         f"{[len(row) for row in table]!r:.80} values per row")
    bad = [(i, j) for i, row in enumerate(table) for j, v in enumerate(row)
           if not (math.isfinite(v) and 0.0 <= v <= 1.0)]
    if bad:
        i, j = bad[0]
        raise ValueError(f"table_keep[{i}][{j}] must be a keep chance in [0, 1], got "
                         f"{table[i][j]!r}")
    object.__setattr__(model, "table_keep", table)


def _bilinear_axis(values: np.ndarray, centres: tuple) -> tuple[np.ndarray, np.ndarray,
                                                                    np.ndarray]:
    """Where ``values`` fall between the increasing ``centres``: the lower and upper
    centre's index (int64) and the weight of the upper one (float64 in [0, 1]), constant
    beyond the outermost centres (one centre: weight 0)."""
    n = len(centres)
    if n == 1:
        zero = np.zeros(np.shape(values), dtype=np.int64)
        return zero, zero, np.zeros(np.shape(values))
    position = _table_position(np.asarray(values, dtype=np.float64), tuple(centres))
    low = np.minimum(position.astype(np.int64), n - 2)
    return low, low + 1, position - low


def _table_position(values: np.ndarray, centres: tuple) -> np.ndarray:
    """The fractional index of ``values`` among the increasing ``centres`` (two or more),
    clipped to ``[0, n - 1]``, a new float64 array: arithmetic for evenly spaced centres
    (the calibrated tables'; several times faster), ``numpy.interp`` otherwise."""
    n = len(centres)
    step = _even_step(centres)
    if step is None:
        return np.interp(values, np.asarray(centres, dtype=np.float64),
                         np.arange(n, dtype=np.float64))
    position = np.array(values, dtype=np.float64)
    position -= centres[0]
    position *= 1.0 / step
    return np.clip(position, 0.0, n - 1.0, out=position)


@functools.lru_cache(maxsize=32)
def _even_step(centres: tuple) -> float | None:
    """The spacing of evenly spaced ``centres`` (to 1e-9 of it), else None."""
    steps = np.diff(np.asarray(centres, dtype=np.float64))
    if steps.size and np.allclose(steps, steps[0], rtol=1e-9, atol=0.0):
        return float(steps[0])
    return None


@functools.lru_cache(maxsize=8)
def _table_coefficients(table: tuple) -> tuple[np.ndarray, int]:
    """The keep table as bilinear coefficients per cell, float32, read-only: ``(4, cells)``
    rows ``T[i, j]``, ``T[i, j+1] - T[i, j]``, ``T[i+1, j] - T[i, j]`` and ``T[i+1, j+1] -
    T[i+1, j] - T[i, j+1] + T[i, j]`` (a single row or column repeated first, so every axis
    has two centres to lie between; the last row and column repeated too, never read), and
    the row length."""
    array = np.asarray(table, dtype=np.float64)
    if array.shape[0] == 1:
        array = np.repeat(array, 2, axis=0)
    if array.shape[1] == 1:
        array = np.repeat(array, 2, axis=1)
    padded = np.pad(array, ((0, 1), (0, 1)), mode="edge")
    t00, t01 = padded[:-1, :-1], padded[:-1, 1:]
    t10, t11 = padded[1:, :-1], padded[1:, 1:]
    out = np.stack([t00, t01 - t00, t10 - t00, t11 - t10 - t01 + t00]).reshape(4, -1)
    out = out.astype(np.float32)
    out.flags.writeable = False
    return out, array.shape[1]


def _axis_weights(values: np.ndarray, centres: tuple, scale: float = 1.0
                  ) -> tuple[np.ndarray, np.ndarray]:
    """``(low index (intp), upper weight (float32))`` of ``values * scale`` between the
    increasing ``centres`` (constant beyond the outermost; a single centre: index 0, weight
    0)."""
    n = len(centres)
    if n == 1:
        return np.zeros(values.shape, dtype=np.intp), np.zeros(values.shape, dtype=np.float32)
    step = _even_step(tuple(centres))
    if step is None:
        position = _table_position(values * scale, tuple(centres)).astype(np.float32)
    else:
        position = np.multiply(values, scale / step, dtype=np.float32)
        position -= np.float32(centres[0] / step)
        np.clip(position, 0.0, n - 1.0, out=position)
    low = position.astype(np.intp)
    np.minimum(low, n - 2, out=low)
    np.subtract(position, low, out=position, casting="unsafe")
    return low, position


def table_keep_probability(model: "GradualDropout", incidence_deg: np.ndarray,
                           z: np.ndarray, *, incidence_scale: float = 1.0) -> np.ndarray:
    """The keep chance of :class:`GradualDropout`'s table at incidence angles
    ``incidence_deg * incidence_scale`` (degrees; ``180 / pi`` for radians) and depths ``z``
    (metres), broadcast, float32 (to about 1e-7): bilinear between the table's centres
    (``table_incidence_deg`` x ``table_range_m``), constant beyond the outermost ones;
    neither the base rate nor the corners. float32 and precomputed per-cell coefficients
    (:func:`_table_coefficients`): on a 640x480 frame about 4x faster than float64."""
    incidence_deg, z = np.broadcast_arrays(np.asarray(incidence_deg, dtype=np.float64),
                                           np.asarray(z, dtype=np.float64))
    shape = incidence_deg.shape
    incidence_deg, z = incidence_deg.reshape(-1), z.reshape(-1)   # 0-d inputs too
    coefficients, columns = _table_coefficients(model.table_keep)
    row, ti = _axis_weights(incidence_deg, model.table_incidence_deg, incidence_scale)
    column, tj = _axis_weights(z, model.table_range_m)
    row *= columns
    row += column
    # T + dT_j tj + ti (dT_i + dT_ij tj)
    keep = coefficients[3][row]
    keep *= tj
    keep += coefficients[2][row]
    keep *= ti
    tj *= coefficients[1][row]
    keep += tj
    keep += coefficients[0][row]
    return keep.reshape(shape)


def image_radius2(spec: KinectSpec) -> np.ndarray:
    """Squared distance of every pixel from the principal point, 1 at the image's corners:
    ``((u - cx)^2 + (v - cy)^2) / ((W/2)^2 + (H/2)^2)``, (H, W) float64 (the corner term of
    :class:`GradualDropout`; the same normalisation as :class:`FixedPattern`'s bowl)."""
    return _image_radius2(spec.width, spec.height, float(spec.cx), float(spec.cy))


@functools.lru_cache(maxsize=8)
def _image_radius2(width: int, height: int, cx: float, cy: float) -> np.ndarray:
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    out = ((u - cx) ** 2 + (v - cy) ** 2) / ((width / 2.0) ** 2 + (height / 2.0) ** 2)
    out.setflags(write=False)
    return out


def fixed_pattern_px(pattern: "FixedPattern", spec: KinectSpec) -> np.ndarray:
    """The disparity offset of every pixel (pixels), (H, W) float64, read-only.

    ``offset_px + bowl_px * rho^2 + band_px * b(u)``: ``rho^2 = ((u - cx)^2 + (v - cy)^2) /
    ((W/2)^2 + (H/2)^2)`` (about 1 in the corners), ``b`` a zero-mean, unit-sd profile along
    the columns (white noise of ``default_rng(device_seed)`` smoothed by a Gaussian of
    ``band_width_px``), the same in every row: vertical bands.
    """
    return _fixed_pattern(pattern, spec.width, spec.height, spec.cx, spec.cy)


def _wrapped_gaussian(values: np.ndarray, sigma: float) -> np.ndarray:
    """``scipy.ndimage.gaussian_filter1d(values, sigma, mode="wrap")`` to the bit (the same
    kernel, truncated at 4 sigma, and the same order of sums), (n,) float64, without importing
    ``scipy.ndimage`` (about 0.3 s) for one profile."""
    radius = int(4.0 * float(sigma) + 0.5)
    offsets = np.arange(-radius, radius + 1)
    weights = np.exp(-0.5 / (sigma * sigma) * offsets ** 2)
    weights = weights / weights.sum()
    values = np.asarray(values, dtype=np.float64)
    out = values * weights[radius]
    for j in range(radius, 0, -1):                       # the farthest pair first, as ndimage
        out += (np.roll(values, j) + np.roll(values, -j)) * weights[radius + j]
    return out


@functools.lru_cache(maxsize=8)
def _fixed_pattern(pattern, width, height, cx, cy) -> np.ndarray:
    u = np.arange(width, dtype=np.float64)
    v = np.arange(height, dtype=np.float64)
    rho2 = ((u[None, :] - cx) ** 2 + (v[:, None] - cy) ** 2) / ((width / 2) ** 2
                                                                 + (height / 2) ** 2)
    out = pattern.offset_px + pattern.bowl_px * rho2
    if pattern.band_px > 0:
        white = np.random.default_rng(pattern.device_seed).standard_normal(width)
        bands = _wrapped_gaussian(white, pattern.band_width_px) \
            if pattern.band_width_px > 0 else white
        bands -= bands.mean()
        bands /= bands.std()
        out = out + pattern.band_px * bands[None, :]
    out = np.ascontiguousarray(np.broadcast_to(out, (height, width)), dtype=np.float64)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class FixedPattern(NoiseModel):
    """A device's fixed distortion of the disparity: the same in every frame of a capture.

    Real Kinects read a fixed, smooth error into the disparity (the projector's and the
    camera's lens distortion and the reference pattern's calibration; Smisek et al. 2011,
    Herrera et al. 2012): a bowl over the image and vertical bands. This model adds
    :func:`fixed_pattern_px` to the disparity ``f b / z``; the pattern depends on the
    parameters and ``device_seed`` only, not on ``rng``, so it stays put from frame to frame
    (one device). Deterministic.

    Parameters
    ----------
    offset_px : float, pixels
        Disparity offset at the image centre (a depth-scale bias: ``dz = -z^2 dd / (f b)``).
    bowl_px : float, pixels
        Extra offset towards the corners (``rho^2 = 1``).
    band_px : float, pixels, >= 0
        Standard deviation of the vertical bands.
    band_width_px : float, pixels, >= 0
        Gaussian smoothing of the band profile along the row.
    device_seed : int
        Which device: its bands.
    focal_px, baseline_m : float, optional
        ``f`` and ``b``; the spec's by default.
    """

    name: ClassVar[str] = "pattern"
    offset_px: float = 0.0
    bowl_px: float = 0.0
    band_px: float = 0.0
    band_width_px: float = 6.0
    device_seed: int = 0
    focal_px: float | None = None
    baseline_m: float | None = None

    def __post_init__(self) -> None:
        for name in ("offset_px", "bowl_px"):
            _check_number(name, getattr(self, name), low=-math.inf)
        _check_number("band_px", self.band_px)
        _check_number("band_width_px", self.band_width_px)
        if isinstance(self.device_seed, bool) or not isinstance(self.device_seed, int) \
                or self.device_seed < 0:
            raise ValueError(f"device_seed must be an integer >= 0, got {self.device_seed!r}")
        _check_fb_overrides(self)

    def fb(self, spec: KinectSpec) -> float:
        """``f * b`` in pixel-metres."""
        return _focal_times_baseline(spec, self.focal_px, self.baseline_m)

    def _perturb(self, depth, valid, rng, frame):
        fb = self.fb(frame.spec)
        if depth.shape != (frame.spec.height, frame.spec.width):
            raise ValueError(f"depth must have shape ({frame.spec.height}, {frame.spec.width}) "
                             f"for noise {self.name!r}, got {depth.shape}")
        # in one array: d = fb / z + pattern, z = fb / d where a reading with d > 0, else 0
        disparity = np.where(valid, depth, 1.0)
        np.divide(fb, disparity, out=disparity)
        disparity += fixed_pattern_px(self, frame.spec)
        return _depth_from_disparity(fb, disparity, valid)


@functools.lru_cache(maxsize=8)
def _image_xy(width: int, height: int, cx: float, cy: float) -> tuple[np.ndarray, np.ndarray]:
    """``x = (u - cx) / (W / 2)`` (1, W) and ``y = (v - cy) / (H / 2)`` (H, 1), read-only:
    about -1 to 1 across the image."""
    x = ((np.arange(width, dtype=np.float64) - cx) / (width / 2.0))[None, :]
    y = ((np.arange(height, dtype=np.float64) - cy) / (height / 2.0))[:, None]
    x.flags.writeable = False
    y.flags.writeable = False
    return x, y


#: :class:`FrameTilt`'s correlations of its three draws (session 7).
_TILT_CORRELATIONS = ("offset_tilt_x_corr", "offset_tilt_y_corr", "tilt_x_tilt_y_corr")


@dataclass(frozen=True)
class FrameTilt(NoiseModel):
    """A disparity offset and tilt that change from frame to frame (issue 18).

    Real frames' floor, measured against motion capture, is not off by the same small
    rotation in every frame: fitted per frame, the disparity residual of the TUM sample's floor
    (``d - f b / z_true``, against the floor the pose puts there) is a plane over the image
    whose tilt has a mean of (0.11, 0.27) px and a frame-to-frame sd of 0.13-0.14 px at the
    image's edge, and whose offset varies by 0.25 px, nearly independently from one keyframe to
    the next (lag-1 correlation 0.0-0.2; ``floorbench calibrate``, session 5). A constant
    :class:`FixedPattern` cannot give that spread. Part of it may be the ground truth's, not the sensor's: a constant tilt is what an error of
    the motion capture's camera calibration gives too, and a per-frame one what a time offset
    between the capture and the camera does on a handheld sensor; within one sequence they
    cannot be told apart from a sensor's tilt (README, issue 18). One sign that much of the
    real spread is the pose's: on the TUM sample the per-frame offset and ``tilt_y`` are
    correlated (-0.74) the way a turn of the floor about the camera is (the height stays: sd
    0.58 cm over the frames), where this model draws them independently (0.92 cm).

    Each frame adds ``offset + tilt_x * x + tilt_y * y`` to the disparity ``f b / z``, with
    ``x = (u - cx) / (W / 2)``, ``y = (v - cy) / (H / 2)`` (about -1 to 1 across the image) and
    ``(offset, tilt_x, tilt_y) = (offset_sd_px n0, tilt_x_px + tilt_x_sd_px n1, tilt_y_px +
    tilt_y_sd_px n2)``, ``n`` three standard normal draws from the frame's ``rng`` (always
    three, whatever the scene or the parameters). The same seed gives the same frame; frames
    drawn with their own seeds (``default_rng([seed, k])``) get independent tilts.

    Parameters
    ----------
    offset_sd_px : float, pixels, >= 0
        sd of the per-frame disparity offset (a depth-scale change: ``dz = -z^2 dd / (f b)``).
    tilt_x_px, tilt_y_px : float, pixels
        Mean disparity change at the image's right (bottom) edge relative to its centre.
    tilt_x_sd_px, tilt_y_sd_px : float, pixels, >= 0
        Their frame-to-frame sd.
    focal_px, baseline_m : float, optional
        ``f`` and ``b``; the spec's by default.
    offset_tilt_x_corr, offset_tilt_y_corr, tilt_x_tilt_y_corr : float in [-1, 1]
        The correlations of the three draws (session 7): ``(n0, n1, n2)`` are then ``L m``,
        ``m`` three standard normals and ``L`` the Cholesky factor of the correlation matrix
        (positive definite, else refused). On the TUM sample the offset and ``tilt_y`` go
        together at -0.74: a turn of the floor about the camera, which moves the normal and
        barely the height (frame-to-frame sd 0.58 cm), where independent draws of the same
        spreads move the height by 0.95 cm (and the worst frame by 3.8 cm against 2.7).
        All 0 (the default): independent draws, the bytes they gave, left out of
        ``to_dict``.
    """

    name: ClassVar[str] = "frame-tilt"
    offset_sd_px: float = 0.0
    tilt_x_px: float = 0.0
    tilt_y_px: float = 0.0
    tilt_x_sd_px: float = 0.0
    tilt_y_sd_px: float = 0.0
    focal_px: float | None = None
    baseline_m: float | None = None
    offset_tilt_x_corr: float = 0.0
    offset_tilt_y_corr: float = 0.0
    tilt_x_tilt_y_corr: float = 0.0

    def __post_init__(self) -> None:
        for name in ("offset_sd_px", "tilt_x_sd_px", "tilt_y_sd_px"):
            _check_number(name, getattr(self, name))
        for name in ("tilt_x_px", "tilt_y_px"):
            _check_number(name, getattr(self, name), low=-math.inf)
        for name in _TILT_CORRELATIONS:
            _check_number(name, getattr(self, name), low=-1.0, high=1.0)
        _check_fb_overrides(self)
        if self.correlated and self.cholesky() is None:
            raise ValueError(f"offset_tilt_x_corr, offset_tilt_y_corr and tilt_x_tilt_y_corr "
                             f"({self.offset_tilt_x_corr:g}, {self.offset_tilt_y_corr:g}, "
                             f"{self.tilt_x_tilt_y_corr:g}) must make a positive definite "
                             "correlation matrix")

    @property
    def correlated(self) -> bool:
        """Whether any of the three correlations is set."""
        return any(getattr(self, name) for name in _TILT_CORRELATIONS)

    def correlation(self) -> np.ndarray:
        """The (3, 3) correlation matrix of ``(offset, tilt_x, tilt_y)``."""
        a, b, c = (float(getattr(self, name)) for name in _TILT_CORRELATIONS)
        return np.array([[1.0, a, b], [a, 1.0, c], [b, c, 1.0]])

    def cholesky(self) -> np.ndarray | None:
        """The lower Cholesky factor of :meth:`correlation`, (3, 3), or None if it is not
        positive definite."""
        try:
            return np.linalg.cholesky(self.correlation())
        except np.linalg.LinAlgError:
            return None

    def draw(self, rng) -> tuple[float, float, float]:
        """``(offset, tilt_x, tilt_y)`` of one frame, pixels (three normal draws)."""
        n = np.random.default_rng(rng).standard_normal(3)
        if self.correlated:
            n = self.cholesky() @ n
        return (self.offset_sd_px * float(n[0]),
                self.tilt_x_px + self.tilt_x_sd_px * float(n[1]),
                self.tilt_y_px + self.tilt_y_sd_px * float(n[2]))

    def to_dict(self) -> dict:
        # no correlations (the default, and every preset before session 7): not written, so
        # capture.json and the preset files stay as they were
        data = super().to_dict()
        for name in _TILT_CORRELATIONS:
            if not data[name]:
                del data[name]
        return data

    def _perturb(self, depth, valid, rng, frame):
        spec = frame.spec
        if depth.shape != (spec.height, spec.width):
            raise ValueError(f"depth must have shape ({spec.height}, {spec.width}) for noise "
                             f"{self.name!r}, got {depth.shape}")
        offset, tilt_x, tilt_y = self.draw(rng)
        fb = _focal_times_baseline(spec, self.focal_px, self.baseline_m)
        x, y = _image_xy(spec.width, spec.height, float(spec.cx), float(spec.cy))
        disparity = np.divide(fb, depth, out=np.ones_like(depth), where=valid)
        disparity += tilt_x * x
        disparity += tilt_y * y + offset
        return _depth_from_disparity(fb, disparity, valid)


@dataclass(frozen=True)
class RegistrationBorder(NoiseModel):
    """The band along the image edges that never has a reading (depth-to-colour registration
    and the correlation window's margin crop it). Deterministic.

    Parameters
    ----------
    left_px, right_px, top_px, bottom_px : int, >= 0
        Width of the always-invalid band on each side, pixels of a
        ``reference_width x reference_height`` image; other image sizes get the same share
        (widths scaled and rounded).
    reference_width, reference_height : int, > 0
        The image size the widths were measured at (640 x 480).
    """

    name: ClassVar[str] = "border"
    left_px: int = 0
    right_px: int = 0
    top_px: int = 0
    bottom_px: int = 0
    reference_width: int = 640
    reference_height: int = 480

    def __post_init__(self) -> None:
        for name in ("left_px", "right_px", "top_px", "bottom_px"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
        for name in ("reference_width", "reference_height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")

    def mask(self, shape: tuple[int, int]) -> np.ndarray:
        """``True`` inside the band, (H, W) bool."""
        height, width = shape
        sx, sy = width / self.reference_width, height / self.reference_height
        left, right = (int(round(v * sx)) for v in (self.left_px, self.right_px))
        top, bottom = (int(round(v * sy)) for v in (self.top_px, self.bottom_px))
        band = np.zeros(shape, dtype=bool)
        band[:min(top, height)] = True
        band[max(height - bottom, 0):] = True
        band[:, :min(left, width)] = True
        band[:, max(width - right, 0):] = True
        return band

    def share(self, shape: tuple[int, int]) -> float:
        """Share of the image in the band."""
        return float(self.mask(shape).mean())

    def _perturb(self, depth, valid, rng, frame):
        return np.where(self.mask(depth.shape), 0.0, depth)


# --------------------------------------------------------------------------------------------
# Composition


@dataclass(frozen=True)
class ComposedNoise(NoiseModel):
    """Models applied one after the other, in order, all drawing from the same ``rng``.

    Parameters
    ----------
    steps : tuple of NoiseModel
    """

    name: ClassVar[str] = "composed"
    steps: tuple = ()

    def __post_init__(self) -> None:
        steps = tuple(self.steps)
        for i, step in enumerate(steps):
            if not isinstance(step, NoiseModel):
                raise ValueError(f"steps[{i}] must be a NoiseModel, got {step!r}")
        object.__setattr__(self, "steps", steps)

    def required_inputs(self) -> frozenset[str]:
        return frozenset().union(*(s.required_inputs() for s in self.steps))

    def _perturb(self, depth, valid, rng, frame):
        for step in self.steps:
            depth = step._perturb(depth, valid, rng, frame)
            valid = depth > 0
        return depth

    def to_dict(self) -> dict:
        return {"name": self.name, "steps": [s.to_dict() for s in self.steps]}


@dataclass(frozen=True)
class KinectNoise(NoiseModel):
    """The Kinect v1: shadow, lateral noise, dropout, axial noise, fixed pattern, per-frame tilt,
    quantisation, registration border, in that order.

    The order follows the measurement: the projector's shadow and the decoded pattern's
    position come first, then missing readings, then the depth error and the device's fixed
    disparity distortion; quantisation of the disparity comes after them and the always-invalid
    border last. Any part can be switched off with ``None``. The ``kinect`` preset
    (``KinectNoise()``) has no pattern and no border (as before issue 18); the calibrated
    ``kinect-v1-real`` preset (:data:`NOISE_PRESETS`) uses every part, with the issue-18
    variants :class:`EdgeLateralNoise`, :class:`GradualDropout` and
    :class:`CorrelatedAxialNoise`.

    Parameters
    ----------
    shadow : ProjectorShadow or None
    lateral : LateralNoise (or EdgeLateralNoise) or None
    dropout : Dropout (or GradualDropout) or None
    axial : AxialNoise (or CorrelatedAxialNoise) or None
    quantisation : DisparityQuantisation or None
    pattern : FixedPattern or None
    border : RegistrationBorder or None
    tilt : FrameTilt or None
        The per-frame disparity offset and tilt (session 5; off in the ``kinect`` preset).
    """

    name: ClassVar[str] = "kinect"
    shadow: ProjectorShadow | None = ProjectorShadow()
    lateral: LateralNoise | None = LateralNoise()
    dropout: Dropout | None = Dropout()
    axial: AxialNoise | None = AxialNoise()
    quantisation: DisparityQuantisation | None = DisparityQuantisation()
    pattern: FixedPattern | None = None
    border: RegistrationBorder | None = None
    tilt: FrameTilt | None = None

    _PARTS: ClassVar[dict] = {}  # filled below: field -> class
    #: Parts added by issue 18; off (None) in the ``kinect`` preset and then left out of
    #: ``to_dict`` (so the old preset's capture.json is unchanged).
    _OPTIONAL: ClassVar[tuple[str, ...]] = ("pattern", "border", "tilt")

    def __post_init__(self) -> None:
        for name, cls in self._PARTS.items():
            value = getattr(self, name)
            if isinstance(value, dict):
                value = noise_from_dict({"name": cls.name, **value})
                object.__setattr__(self, name, value)
            if value is not None and not isinstance(value, cls):
                raise ValueError(f"{name} must be a {cls.__name__} or None, got {value!r}")

    def steps(self) -> tuple[NoiseModel, ...]:
        """The parts switched on, in the order they are applied."""
        return tuple(p for p in (getattr(self, n) for n in self._PARTS) if p is not None)

    def required_inputs(self) -> frozenset[str]:
        return frozenset().union(*(s.required_inputs() for s in self.steps()))

    def _perturb(self, depth, valid, rng, frame):
        return ComposedNoise(self.steps())._perturb(depth, valid, rng, frame)

    def to_dict(self) -> dict:
        return {"name": self.name,
                **{n: (None if getattr(self, n) is None else getattr(self, n).to_dict())
                   for n in self._PARTS
                   if not (n in self._OPTIONAL and getattr(self, n) is None)}}


# the order parts are applied in: the pattern acts on the decoded disparity before it is
# quantised; the border is cut last
KinectNoise._PARTS.update(shadow=ProjectorShadow, lateral=LateralNoise, dropout=Dropout,
                          axial=AxialNoise, pattern=FixedPattern, tilt=FrameTilt,
                          quantisation=DisparityQuantisation, border=RegistrationBorder)


#: Registered models by name.
NOISE_MODELS: dict[str, type[NoiseModel]] = {
    cls.name: cls for cls in (NoNoise, GaussianNoise, KinectNoise, AxialNoise, LateralNoise,
                              DisparityQuantisation, ProjectorShadow, Dropout, ComposedNoise,
                              CorrelatedAxialNoise, EdgeLateralNoise, GradualDropout,
                              FixedPattern, RegistrationBorder, FilledShadow, FrameTilt)}


def noise_from_name(name: str, **params) -> NoiseModel:
    """Build a noise model from its name and parameters (the inverse of ``to_dict``).

    Parameters
    ----------
    name : {"none", "gaussian", "kinect", "axial", "lateral", "quantisation", "shadow", \
"dropout", "composed", ...}, a preset of :data:`NOISE_PRESETS` ("kinect-v1-real") or the
        path of a preset file (``*.toml``, as ``floorbench calibrate`` writes)
    **params
        The model's fields, e.g. ``sigma_m=0.004`` for ``"gaussian"``, ``quantisation=None``
        for ``"kinect"``. Nested models may be given as their ``to_dict()``.
    """
    if isinstance(name, str) and (name in NOISE_PRESETS or name.endswith(".toml")):
        if params:
            raise ValueError(f"noise preset {name!r} takes no parameters, got "
                             f"{sorted(params)}")
        # a shipped preset, or a preset file of its own (``floorbench calibrate --out``)
        return noise_from_toml(noise_preset_path(name) if name in NOISE_PRESETS else name)
    try:
        cls = NOISE_MODELS[name]
    except (KeyError, TypeError):
        raise ValueError(f"name must be one of {sorted(NOISE_MODELS)} or a preset "
                         f"{sorted(NOISE_PRESETS)}, got {name!r}") from None
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(f"noise {name!r} has no parameter {unknown[0]!r} "
                         f"(parameters: {sorted(known) or 'none'})")
    if cls is ComposedNoise and "steps" in params:
        params["steps"] = tuple(s if isinstance(s, NoiseModel) else noise_from_dict(s)
                                for s in params["steps"])
    return cls(**params)


def noise_from_dict(data: dict) -> NoiseModel:
    """Rebuild a model from its ``to_dict()`` (as capture.json's ``"noise"`` holds it)."""
    if not isinstance(data, dict) or "name" not in data:
        raise ValueError(f"data must be a dict with a 'name', got {data!r:.80}")
    params = {k: v for k, v in data.items() if k != "name"}
    return noise_from_name(data["name"], **params)



# --------------------------------------------------------------------------------------------
# Presets stored as TOML files (package data, kinect_model/presets/)

#: Noise presets shipped as TOML files: name -> file in ``kinect_model/presets``.
NOISE_PRESETS: dict[str, str] = {"kinect-v1-real": "kinect-v1-real.toml"}


def noise_label(noise: dict) -> str:
    """How a report names a capture's noise model (its ``capture.json`` ``"noise"``).

    A model equal to a shipped preset's (:data:`NOISE_PRESETS`) is named by the preset
    (``kinect-v1-real``: its ``to_dict`` says only ``kinect``, the model class); a ``kinect``
    model with parts of its own (a preset file, issue 18's parts) says so; any other model is
    its ``name``.
    """
    for preset in NOISE_PRESETS:
        if noise_from_toml(noise_preset_path(preset)).to_dict() == noise:
            return preset
    name = str(noise.get("name"))
    if name == "kinect" and noise_from_name("kinect").to_dict() != noise:
        return "kinect with parts of its own (a preset file)"
    return name


def noise_preset_path(name: str):
    """The TOML file of a noise preset (:data:`NOISE_PRESETS`), a ``pathlib.Path``."""
    from pathlib import Path

    try:
        return Path(__file__).resolve().parent / "presets" / NOISE_PRESETS[name]
    except (KeyError, TypeError):
        raise ValueError(f"name must be one of {sorted(NOISE_PRESETS)}, got {name!r}") from None


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ValueError(f"cannot write {value!r} to TOML")


def noise_to_toml(model: NoiseModel, *, header: str = "", extra: dict | None = None) -> str:
    """A :class:`KinectNoise` (or any model) as TOML text that :func:`noise_from_toml` reads.

    Parameters
    ----------
    model : NoiseModel
    header : str
        Comment lines put first (each prefixed with ``# ``).
    extra : dict of str -> dict, optional
        Further tables (e.g. ``{"calibration": {...}}``: flat values, or one level of
        sub-tables), written after ``[noise]``.

    Returns
    -------
    text : str
        ``[noise]`` with ``name`` and ``off`` (the parts switched off), one ``[noise.<part>]``
        table per part that is on; parameters that are ``None`` are left out (their default).
    """
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    data = model.to_dict()
    parts = {k: v for k, v in data.items() if isinstance(v, dict)}
    off = [k for k, v in data.items() if v is None and k != "name"]
    lines += ["", "[noise]", f"name = {_toml_value(data['name'])}"]
    for key, value in data.items():
        if key != "name" and value is not None and not isinstance(value, dict):
            lines.append(f"{key} = {_toml_value(value)}")
    if isinstance(model, KinectNoise):
        lines.append(f"off = {_toml_value(off)}")
    for part, values in parts.items():
        lines += ["", f"[noise.{part}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in values.items() if v is not None]
    for table, values in (extra or {}).items():
        lines += ["", f"[{table}]"]
        subs = {k: v for k, v in values.items() if isinstance(v, dict)}
        lines += [f"{k} = {_toml_value(v)}" for k, v in values.items()
                  if not isinstance(v, dict) and v is not None]
        for sub, sub_values in subs.items():
            lines += ["", f"[{table}.{sub}]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in sub_values.items() if v is not None]
    return "\n".join(lines).lstrip("\n") + "\n"


def noise_from_toml(path) -> NoiseModel:
    """The noise model of a TOML file written by :func:`noise_to_toml` (its ``[noise]`` table).

    Raises
    ------
    ValueError
        Unreadable TOML, no ``[noise]`` table, or a bad parameter (the message names the file).
    """
    import tomllib
    from pathlib import Path

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"{path}: not a readable TOML noise file: {exc}") from None
    table = data.get("noise")
    if not isinstance(table, dict) or "name" not in table:
        raise ValueError(f"{path}: no [noise] table with a name")
    table = dict(table)
    off = table.pop("off", [])
    if not isinstance(off, list):
        raise ValueError(f"{path}: noise.off must be a list of part names, got {off!r}")
    for part in off:
        table[part] = None
    try:
        return noise_from_dict(table)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{path}: {exc}") from None
