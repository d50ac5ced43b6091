"""The Kinect v1 depth camera: intrinsics, range, baseline, ray geometry, and named presets.

Camera frame (thesis 1.3.1, and MuJoCo's camera frame): origin at the sensor, x to the right,
y up, points in front of the sensor have negative z. Depth is measured along the optical axis
(``depth = -z``), in metres; 0 means no reading.

Presets (:data:`SENSOR_PRESETS`, :func:`spec_from_preset`), all with the 57° x 43° optics:

- ``kinect-v1``: 640x480, 0.8-3.5 m, the design card (thesis 1.3.1);
- ``kinect-v1-near``: 640x480, 0.4-3.0 m, the Kinect for Windows near mode;
- ``kinect-v1-fusion``: 640x480, 0.35-8 m, Kinect Fusion Explorer's depth threshold (1.3.3);
- ``320x240``, ``80x60``: the lower depth resolutions, 0.8-3.5 m;
- ``kinect-v1-square``: 640x480, 0.8-3.5 m, square pixels: 57° horizontal and, with the same
  focal length (589.4 px), 44.3° vertical (:data:`SQUARE_VFOV_DEG`). Kinect IR cameras have
  square pixels (calibrated fx ~ fy ~ 580); 57° x 43° with a 4:3 image gives fx 589.4 and
  fy 609.3, 3 % apart;
- ``kinect-v1-real``: the square-pixel optics with the range real frames keep, 0.5-8 m
  (readings beyond 3.5 m are kept, as the Kinect reports them; issue 18), for the calibrated
  ``kinect-v1-real`` noise, whose dropout rises with the range.

The default (``kinect-v1``) keeps 57° x 43° and so non-square pixels (fx 589.4, fy 609.3), on
purpose (issue 18 asked for square pixels by default or a documented reason not to):

- the thesis gives the optics only as a field of view, "43° vertical by 57° horizontal field of
  view" (its Table 1, Kinect for Windows specifications), never a focal length, and DESIGN.md
  specifies 57 x 43; the default reproduces what the thesis used, not what a calibrated IR
  camera measures;
- every thesis experiment, Table 8 cell, regression baseline (``tests/regress``) and stored
  capture was made with it: square pixels change every ray's vertical angle by up to 3 % (the
  view 44.3° instead of 43° high), so every capture's bytes and every score;
- what it costs the pipeline is small: a capture's frames are meshes in metres, made with the
  capture's own intrinsics (recorded in ``capture.json``'s ``sensor``), so the mapping does not
  depend on the pixel shape; only the image's vertical reach (1.3° less) and the pixel
  footprint's aspect differ from a calibrated Kinect.

Square pixels are one flag away: ``--sensor kinect-v1-square`` (0.8-3.5 m) or ``kinect-v1-real``
(0.5-8 m, with the calibrated noise), 57° horizontal and 44.3° vertical at fx = fy = 589.4.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["KinectSpec", "KINECT_V1", "TILT_LIMIT_DEG", "HANDHELD_TILT_LIMIT_DEG",
           "SQUARE_VFOV_DEG", "SENSOR_PRESETS", "spec_from_preset"]

#: The motor's vertical tilt range of the Kinect for Windows (thesis Table 1).
TILT_LIMIT_DEG = 27.0

#: The tilt a hand-held or rig-mounted sensor may have (the TUM fr3 sequences look 40-50°
#: down): anything short of straight up or down, where the heading is undefined.
HANDHELD_TILT_LIMIT_DEG = 89.0

#: Vertical field of view of a 640x480 sensor with 57° horizontally and square pixels.
SQUARE_VFOV_DEG = math.degrees(2.0 * math.atan(240.0 / (320.0 / math.tan(math.radians(28.5)))))


def _is_number(value) -> bool:
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, bool) and math.isfinite(value))


@dataclass(frozen=True)
class KinectSpec:
    """Geometry of a pinhole depth camera with a structured-light projector beside it.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    hfov_deg, vfov_deg : float
        Full horizontal and vertical fields of view, degrees. Since 57/640 != 43/480 the focal
        lengths ``fx`` and ``fy`` differ.
    min_range_m, max_range_m : float
        Depth readings outside ``[min_range_m, max_range_m]`` are reported as 0.
    baseline_m : float, metres, > 0
        Distance from the depth camera to the IR projector, along the camera's +x (to the
        sensor's right, as the Kinect v1's emitter seen from behind the device). Sets the
        disparity (``fx * baseline_m / depth`` pixels) and the projector shadow.
    intrinsics : (fx, fy, cx, cy) tuple of float, pixels, optional
        Explicit pinhole intrinsics (for real images, e.g. a calibrated TUM camera). ``None``
        (the default) derives them from the field of view with the principal point at the
        image centre. With explicit intrinsics, ``hfov_deg``/``vfov_deg`` should describe the
        same camera; :meth:`from_intrinsics` sets them so.
    """

    width: int = 640
    height: int = 480
    hfov_deg: float = 57.0
    vfov_deg: float = 43.0
    min_range_m: float = 0.8
    max_range_m: float = 3.5
    baseline_m: float = 0.075
    intrinsics: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        if int(self.width) != self.width or self.width < 2:
            raise ValueError(f"width must be an integer >= 2, got {self.width!r}")
        if int(self.height) != self.height or self.height < 2:
            raise ValueError(f"height must be an integer >= 2, got {self.height!r}")
        for name in ("hfov_deg", "vfov_deg"):
            value = getattr(self, name)
            if not (_is_number(value) and 0.0 < value < 180.0):
                raise ValueError(f"{name} must be in (0, 180) degrees, got {value!r}")
        if not (_is_number(self.min_range_m) and _is_number(self.max_range_m)
                and 0.0 <= self.min_range_m < self.max_range_m):
            raise ValueError(
                "need 0 <= min_range_m < max_range_m, got "
                f"{self.min_range_m!r} and {self.max_range_m!r}"
            )
        if not (_is_number(self.baseline_m) and self.baseline_m > 0):
            raise ValueError(f"baseline_m must be a number > 0, got {self.baseline_m!r}")
        if self.intrinsics is not None:
            values = tuple(self.intrinsics) if isinstance(self.intrinsics, (tuple, list)) else ()
            if (len(values) != 4 or not all(_is_number(v) for v in values)
                    or values[0] <= 0 or values[1] <= 0):
                raise ValueError("intrinsics must be (fx, fy, cx, cy) finite numbers with "
                                 f"fx, fy > 0, got {self.intrinsics!r}")
            object.__setattr__(self, "intrinsics", tuple(float(v) for v in values))

    @classmethod
    def from_intrinsics(cls, width: int, height: int, fx: float, fy: float, cx: float,
                        cy: float, **kwargs) -> "KinectSpec":
        """A spec with explicit intrinsics; the fields of view follow from them.

        Parameters
        ----------
        width, height : int, pixels
        fx, fy, cx, cy : float, pixels
            Focal lengths and principal point (pixel centres at integer coordinates).
        **kwargs
            Other fields (``min_range_m``, ``max_range_m``, ``baseline_m``).
        """
        for name, value in (("fx", fx), ("fy", fy)):
            if not (_is_number(value) and value > 0):
                raise ValueError(f"{name} must be a number > 0, got {value!r}")
        hfov = math.degrees(2.0 * math.atan(width / 2.0 / fx))
        vfov = math.degrees(2.0 * math.atan(height / 2.0 / fy))
        return cls(width, height, hfov, vfov, intrinsics=(fx, fy, cx, cy), **kwargs)

    @property
    def fx(self) -> float:
        """Horizontal focal length, pixels."""
        if self.intrinsics is not None:
            return self.intrinsics[0]
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def fy(self) -> float:
        """Vertical focal length, pixels."""
        if self.intrinsics is not None:
            return self.intrinsics[1]
        return (self.height / 2.0) / math.tan(math.radians(self.vfov_deg) / 2.0)

    @property
    def cx(self) -> float:
        """Principal point column, pixels (pixel centres at integer + 0.5 from the edge)."""
        if self.intrinsics is not None:
            return self.intrinsics[2]
        return self.width / 2.0 - 0.5

    @property
    def cy(self) -> float:
        """Principal point row, pixels."""
        if self.intrinsics is not None:
            return self.intrinsics[3]
        return self.height / 2.0 - 0.5

    def with_resolution(self, width: int, height: int) -> "KinectSpec":
        """The same optics at another image size (the field of view is kept).

        Explicit intrinsics are scaled with the image (pixel-centre convention kept).
        """
        intrinsics = None
        if self.intrinsics is not None:
            sx, sy = width / self.width, height / self.height
            fx, fy, cx, cy = self.intrinsics
            intrinsics = (fx * sx, fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5)
        return KinectSpec(width, height, self.hfov_deg, self.vfov_deg,
                          self.min_range_m, self.max_range_m, self.baseline_m, intrinsics)

    def pixel_rays(self) -> np.ndarray:
        """Ray directions through every pixel centre, camera frame, scaled to depth 1.

        Computed once per camera geometry and cached: the array is read-only (copy it to
        change it).

        Returns
        -------
        rays : (height, width, 3) float64, read-only
            ``rays[v, u] = ((u - cx) / fx, -(v - cy) / fy, -1)``: a point at depth ``d`` along
            the pixel is ``d * rays[v, u]``. Row 0 is the top of the image.
        """
        return _pixel_rays(self.width, self.height, self.fx, self.fy, self.cx, self.cy)

    def to_dict(self) -> dict:
        """JSON-ready fields; ``intrinsics`` is ``null`` or ``{"fx", "fy", "cx", "cy"}``."""
        intrinsics = None
        if self.intrinsics is not None:
            intrinsics = dict(zip(("fx", "fy", "cx", "cy"), self.intrinsics))
        return {
            "width": self.width, "height": self.height,
            "hfov_deg": self.hfov_deg, "vfov_deg": self.vfov_deg,
            "min_range_m": self.min_range_m, "max_range_m": self.max_range_m,
            "baseline_m": self.baseline_m, "intrinsics": intrinsics,
        }

    @classmethod
    def from_dict(cls, data: dict) -> "KinectSpec":
        """Inverse of :meth:`to_dict`; missing fields take their defaults (older manifests)."""
        if not isinstance(data, dict):
            raise ValueError(f"data must be a dict, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        kwargs = {k: v for k, v in data.items() if k in known}
        intrinsics = kwargs.get("intrinsics")
        if isinstance(intrinsics, dict):
            try:
                kwargs["intrinsics"] = tuple(intrinsics[k] for k in ("fx", "fy", "cx", "cy"))
            except KeyError as exc:
                raise ValueError(f"intrinsics needs fx, fy, cx and cy, missing {exc}") from None
        return cls(**kwargs)


@functools.lru_cache(maxsize=8)
def _pixel_rays(width: int, height: int, fx: float, fy: float, cx: float,
                cy: float) -> np.ndarray:
    u = np.arange(width, dtype=np.float64)
    v = np.arange(height, dtype=np.float64)
    uu, vv = np.meshgrid(u, v)
    rays = np.empty((height, width, 3), dtype=np.float64)
    rays[..., 0] = (uu - cx) / fx
    rays[..., 1] = -(vv - cy) / fy
    rays[..., 2] = -1.0
    rays.flags.writeable = False
    return rays


#: The design card of the Kinect for Windows v1 (thesis 1.3.1).
KINECT_V1 = KinectSpec()

#: Named sensor presets (see the module docstring).
SENSOR_PRESETS: dict[str, KinectSpec] = {
    "kinect-v1": KINECT_V1,
    "kinect-v1-near": KinectSpec(min_range_m=0.4, max_range_m=3.0),
    "kinect-v1-fusion": KinectSpec(min_range_m=0.35, max_range_m=8.0),
    "320x240": KINECT_V1.with_resolution(320, 240),
    "80x60": KINECT_V1.with_resolution(80, 60),
    "kinect-v1-square": KinectSpec(vfov_deg=SQUARE_VFOV_DEG),
    "kinect-v1-real": KinectSpec(vfov_deg=SQUARE_VFOV_DEG, min_range_m=0.5, max_range_m=8.0),
}


def spec_from_preset(name: str) -> KinectSpec:
    """The :class:`KinectSpec` of a named preset.

    Parameters
    ----------
    name : str
        One of :data:`SENSOR_PRESETS` (``kinect-v1``, ``kinect-v1-near``, ``kinect-v1-fusion``,
        ``320x240``, ``80x60``, ``kinect-v1-square``, ``kinect-v1-real``).
    """
    try:
        return SENSOR_PRESETS[name]
    except (KeyError, TypeError):
        raise ValueError(f"name must be one of {sorted(SENSOR_PRESETS)}, got {name!r}") from None
