"""The Kinect v1 sensor model: spec, depth -> points -> mesh -> PLY. Pure numpy.

This package never imports ``sim``, ``mapping``, ``scenes`` or ``eval``.
"""

from kinect_model.errors import (CaptureError, FloorbenchError, NoFloorFound, PlyFormatError,
                                 SceneError)
from kinect_model.spec import KINECT_V1, TILT_LIMIT_DEG, KinectSpec

__all__ = ["KinectSpec", "KINECT_V1", "TILT_LIMIT_DEG", "FloorbenchError", "PlyFormatError",
           "SceneError", "CaptureError", "NoFloorFound"]
