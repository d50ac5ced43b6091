"""The Kinect v1 depth camera: intrinsics from the field of view, range, and ray geometry.

Camera frame (thesis 1.3.1, and MuJoCo's camera frame): origin at the sensor, x to the right,
y up, points in front of the sensor have negative z. Depth is measured along the optical axis
(``depth = -z``), in metres; 0 means no reading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["KinectSpec", "KINECT_V1", "TILT_LIMIT_DEG"]

#: The motor's vertical tilt range of the Kinect for Windows (thesis Table 1).
TILT_LIMIT_DEG = 27.0


@dataclass(frozen=True)
class KinectSpec:
    """Geometry of a pinhole depth camera.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    hfov_deg, vfov_deg : float
        Full horizontal and vertical fields of view, degrees. Since 57/640 != 43/480 the focal
        lengths ``fx`` and ``fy`` differ.
    min_range_m, max_range_m : float
        Depth readings outside ``[min_range_m, max_range_m]`` are reported as 0.
    """

    width: int = 640
    height: int = 480
    hfov_deg: float = 57.0
    vfov_deg: float = 43.0
    min_range_m: float = 0.8
    max_range_m: float = 3.5

    def __post_init__(self) -> None:
        if int(self.width) != self.width or self.width < 2:
            raise ValueError(f"width must be an integer >= 2, got {self.width!r}")
        if int(self.height) != self.height or self.height < 2:
            raise ValueError(f"height must be an integer >= 2, got {self.height!r}")
        for name in ("hfov_deg", "vfov_deg"):
            value = getattr(self, name)
            if not 0.0 < value < 180.0:
                raise ValueError(f"{name} must be in (0, 180) degrees, got {value!r}")
        if not 0.0 <= self.min_range_m < self.max_range_m:
            raise ValueError(
                "need 0 <= min_range_m < max_range_m, got "
                f"{self.min_range_m!r} and {self.max_range_m!r}"
            )

    @property
    def fx(self) -> float:
        """Horizontal focal length, pixels."""
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def fy(self) -> float:
        """Vertical focal length, pixels."""
        return (self.height / 2.0) / math.tan(math.radians(self.vfov_deg) / 2.0)

    @property
    def cx(self) -> float:
        """Principal point column, pixels (pixel centres at integer + 0.5 from the edge)."""
        return self.width / 2.0 - 0.5

    @property
    def cy(self) -> float:
        """Principal point row, pixels."""
        return self.height / 2.0 - 0.5

    def with_resolution(self, width: int, height: int) -> "KinectSpec":
        """The same optics at another image size (the field of view is kept)."""
        return KinectSpec(width, height, self.hfov_deg, self.vfov_deg,
                          self.min_range_m, self.max_range_m)

    def pixel_rays(self) -> np.ndarray:
        """Ray directions through every pixel centre, camera frame, scaled to depth 1.

        Returns
        -------
        rays : (height, width, 3) float64
            ``rays[v, u] = ((u - cx) / fx, -(v - cy) / fy, -1)``: a point at depth ``d`` along
            the pixel is ``d * rays[v, u]``. Row 0 is the top of the image.
        """
        u = np.arange(self.width, dtype=np.float64)
        v = np.arange(self.height, dtype=np.float64)
        uu, vv = np.meshgrid(u, v)
        rays = np.empty((self.height, self.width, 3), dtype=np.float64)
        rays[..., 0] = (uu - self.cx) / self.fx
        rays[..., 1] = -(vv - self.cy) / self.fy
        rays[..., 2] = -1.0
        return rays

    def to_dict(self) -> dict:
        return {
            "width": self.width, "height": self.height,
            "hfov_deg": self.hfov_deg, "vfov_deg": self.vfov_deg,
            "min_range_m": self.min_range_m, "max_range_m": self.max_range_m,
        }

    @classmethod
    def from_dict(cls, data: dict) -> "KinectSpec":
        return cls(**{k: data[k] for k in cls().to_dict() if k in data})


#: The design card of the Kinect for Windows v1 (thesis 1.3.1).
KINECT_V1 = KinectSpec()
