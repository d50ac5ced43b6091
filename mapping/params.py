"""Parameters of the floor-mapping pipeline, named after the thesis steps they control.

Every class is a frozen dataclass checked in ``__post_init__``: a bad value raises ``ValueError``
naming the class, the field and the value. :class:`PipelineParams` bundles the others and
round-trips through plain dicts (``to_dict`` / ``from_dict``) and TOML files (``from_toml``).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

__all__ = ["DecimationParams", "RansacParams", "RegionGrowingParams", "RasterParams",
           "PipelineParams"]

RasterFill = Literal["triangles", "points"]
RotationSource = Literal["odometry", "planes"]


def _fail(cls: object, name: str, requirement: str, value: object) -> None:
    raise ValueError(f"{type(cls).__name__}.{name} must be {requirement}, got {value!r}")


def _check_positive(obj: object, name: str) -> None:
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value <= 0:
        _fail(obj, name, "a finite number > 0", value)


def _check_int(obj: object, name: str, minimum: int) -> None:
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        _fail(obj, name, f"an integer >= {minimum}", value)


@dataclass(frozen=True)
class DecimationParams:
    """Triangle decimation of each frame's mesh (thesis 2.2, MatLab's ``reducepatch``).

    Parameters
    ----------
    target_faces : int
        Number of faces wanted after decimation. A mesh with no more faces is left unchanged.
    enabled : bool
        ``False`` skips decimation (every face of the frame goes on to RANSAC and region growing).
    """

    target_faces: int = 6000
    enabled: bool = True

    def __post_init__(self) -> None:
        _check_int(self, "target_faces", 4)
        if not isinstance(self.enabled, bool):
            _fail(self, "enabled", "a bool", self.enabled)


@dataclass(frozen=True)
class RansacParams:
    """RANSAC plane extraction (thesis 2.3.1 and 2.3.2).

    Parameters
    ----------
    distance_threshold_m : float, metres
        A point belongs to a plane's consensus set when its distance to the plane is below this.
    min_consensus_fraction : float in (0, 1]
        A plane is accepted ("considerably high" consensus, step 3) when its consensus set holds
        at least this fraction of the points of the whole frame.
    max_planes : int
        At most this many planes are extracted per frame (step 7's "predefined value").
    max_iterations : int
        Random three-point samples tried per plane (step 1).
    max_refits : int
        Least-squares refits on the consensus set (steps 4 and 5) before giving up on convergence.
    """

    distance_threshold_m: float = 0.015
    min_consensus_fraction: float = 0.12
    max_planes: int = 6
    max_iterations: int = 500
    max_refits: int = 20

    def __post_init__(self) -> None:
        _check_positive(self, "distance_threshold_m")
        _check_positive(self, "min_consensus_fraction")
        if self.min_consensus_fraction > 1:
            _fail(self, "min_consensus_fraction", "in (0, 1]", self.min_consensus_fraction)
        _check_int(self, "max_planes", 1)
        _check_int(self, "max_iterations", 1)
        _check_int(self, "max_refits", 1)


@dataclass(frozen=True)
class RegionGrowingParams:
    """Region growing over triangles seeded on the floor plane (thesis 2.4 and 2.4.1).

    Parameters
    ----------
    normal_threshold : float in (0, 1]
        A neighbouring face joins the region when ``1 - |cos|`` of the angle between its normal
        and the region's mean normal is below this (0.3 allows about 45.6 degrees).
    max_plane_distance_m : float, metres
        A face whose centroid is further than this from the floor plane is not floor (it keeps
        the region off raised surfaces that happen to be parallel or gently sloped).
    seed_box_m : float, metres
        The thesis's *value* (2.4.1): the seed face's centroid is preferably within this distance
        of the floor inliers' centroid along both in-plane axes.
    """

    normal_threshold: float = 0.3
    max_plane_distance_m: float = 0.05
    seed_box_m: float = 0.10

    def __post_init__(self) -> None:
        _check_positive(self, "normal_threshold")
        if self.normal_threshold > 1:
            _fail(self, "normal_threshold", "in (0, 1]", self.normal_threshold)
        _check_positive(self, "max_plane_distance_m")
        _check_positive(self, "seed_box_m")


@dataclass(frozen=True)
class RasterParams:
    """Embedding the merged floor in a binary image (thesis 2.6).

    Parameters
    ----------
    pixel_size_m : float, metres
        Side of one square pixel.
    fill : {"triangles", "points"}
        ``"triangles"`` marks every pixel whose centre lies in a floor triangle (plus the pixel of
        each triangle's centroid, so that no triangle vanishes); ``"points"`` marks the pixels
        holding a floor vertex, as the thesis does.
    """

    pixel_size_m: float = 0.05
    fill: RasterFill = "triangles"

    def __post_init__(self) -> None:
        _check_positive(self, "pixel_size_m")
        if self.fill not in ("triangles", "points"):
            _fail(self, "fill", "'triangles' or 'points'", self.fill)


@dataclass(frozen=True)
class PipelineParams:
    """Everything :func:`mapping.pipeline.map_capture` needs besides the capture.

    Parameters
    ----------
    decimation, ransac, region_growing, raster
        Parameters of the thesis steps 2.2, 2.3, 2.4 and 2.6.
    rotation_source : {"odometry", "planes"}
        Where each frame's rotation about z comes from (thesis 2.5): the odometry, or the
        previous frame's rotation plus the angle between matching walls of the two frames.
    seed : int
        Seed of RANSAC's random sampling; frame ``k`` uses ``np.random.default_rng([seed, k])``.
    """

    decimation: DecimationParams = field(default_factory=DecimationParams)
    ransac: RansacParams = field(default_factory=RansacParams)
    region_growing: RegionGrowingParams = field(default_factory=RegionGrowingParams)
    raster: RasterParams = field(default_factory=RasterParams)
    rotation_source: RotationSource = "odometry"
    seed: int = 0

    _SECTIONS = {"decimation": DecimationParams, "ransac": RansacParams,
                 "region_growing": RegionGrowingParams, "raster": RasterParams}

    def __post_init__(self) -> None:
        for name, cls in self._SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                _fail(self, name, f"a {cls.__name__}", getattr(self, name))
        if self.rotation_source not in ("odometry", "planes"):
            _fail(self, "rotation_source", "'odometry' or 'planes'", self.rotation_source)
        _check_int(self, "seed", 0)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (JSON/TOML ready)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "PipelineParams":
        """Build from a (possibly partial) nested dict; missing fields take their defaults.

        Raises
        ------
        ValueError
            For an unknown key or a bad value; the message names it.
        """
        if not isinstance(data, dict):
            raise ValueError(f"PipelineParams data must be a dict, got {type(data).__name__}")
        top_fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - top_fields)
        if unknown:
            raise ValueError(f"PipelineParams: unknown key {unknown[0]!r}")
        kwargs: dict[str, Any] = {}
        for name, value in data.items():
            section = cls._SECTIONS.get(name)
            if section is None:
                kwargs[name] = value
                continue
            if not isinstance(value, dict):
                raise ValueError(f"PipelineParams.{name} must be a dict, got {value!r}")
            known = {f.name for f in dataclasses.fields(section)}
            bad = sorted(set(value) - known)
            if bad:
                raise ValueError(f"PipelineParams.{name}: unknown key {bad[0]!r}")
            kwargs[name] = section(**value)
        return cls(**kwargs)

    @classmethod
    def from_toml(cls, path: str | Path) -> "PipelineParams":
        """Read a TOML file with optional tables ``[decimation]``, ``[ransac]``, ... ."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise ValueError(f"{path}: cannot read parameters: {exc}") from exc
        try:
            return cls.from_dict(data)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc
