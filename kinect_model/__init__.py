"""The Kinect v1 sensor model: spec, noise, depth -> points -> mesh -> PLY. Pure numpy.

This package never imports ``sim``, ``mapping``, ``scenes`` or ``eval``; it also holds the
project's exception hierarchy (:mod:`kinect_model.errors`), being the lowest layer.
"""

from kinect_model.errors import (CaptureError, FloorbenchError, NoFloorFound, PlyFormatError,
                                 SceneError)
from kinect_model.mesh import depth_to_points, face_normals, organized_mesh
from kinect_model.noise import NOISE_MODELS, GaussianNoise, NoiseModel, NoNoise, noise_from_name
from kinect_model.ply import PlyMesh, read_ply, write_ply
from kinect_model.spec import KINECT_V1, TILT_LIMIT_DEG, KinectSpec

__all__ = [
    "KinectSpec", "KINECT_V1", "TILT_LIMIT_DEG",
    "FloorbenchError", "PlyFormatError", "SceneError", "CaptureError", "NoFloorFound",
    "PlyMesh", "read_ply", "write_ply",
    "depth_to_points", "organized_mesh", "face_normals",
    "NoiseModel", "NoNoise", "GaussianNoise", "noise_from_name", "NOISE_MODELS",
]
