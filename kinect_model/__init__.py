"""The Kinect v1 sensor model: spec, noise, depth -> mesh (grid or TSDF) -> PLY, real-depth
import. Pure numpy (plus scikit-image for marching cubes and Pillow for PNG, imported lazily).

This package never imports ``sim``, ``mapping``, ``scenes`` or ``eval``; it also holds the
project's exception hierarchy (:mod:`kinect_model.errors`), being the lowest layer.
"""

from kinect_model.errors import (CaptureError, FloorbenchError, NoFloorFound, PlyFormatError,
                                 SceneError)
from kinect_model.mesh import depth_to_points, face_normals, organized_mesh
from kinect_model.fusion import FusionParams, fusion_mesh
from kinect_model.noise import (NOISE_MODELS, AxialNoise, ComposedNoise, DisparityQuantisation,
                                Dropout, GaussianNoise, KinectNoise, LateralNoise, NoiseModel,
                                NoNoise, ProjectorShadow, noise_from_dict, noise_from_name)
from kinect_model.ply import PlyMesh, read_ply, write_ply
from kinect_model.spec import (KINECT_V1, SENSOR_PRESETS, TILT_LIMIT_DEG, KinectSpec,
                               spec_from_preset)

__all__ = [
    "KinectSpec", "KINECT_V1", "TILT_LIMIT_DEG", "SENSOR_PRESETS", "spec_from_preset",
    "FloorbenchError", "PlyFormatError", "SceneError", "CaptureError", "NoFloorFound",
    "PlyMesh", "read_ply", "write_ply",
    "depth_to_points", "organized_mesh", "face_normals",
    "NoiseModel", "NoNoise", "GaussianNoise", "noise_from_name", "NOISE_MODELS",
    "KinectNoise", "AxialNoise", "LateralNoise", "DisparityQuantisation", "ProjectorShadow",
    "Dropout", "ComposedNoise", "noise_from_dict", "FusionParams", "fusion_mesh",
]
