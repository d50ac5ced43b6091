"""A simulated Kinect: depth images of a scene by ray casting with ``mujoco.mj_multiRay``.

No OpenGL is needed. One ray goes through every pixel centre (``KinectSpec.pixel_rays``); the
distance to the first surface is turned into depth along the optical axis, and readings outside
the sensor's range become 0, as the Kinect reports them.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from kinect_model.spec import KINECT_V1, TILT_LIMIT_DEG, KinectSpec
from scenes.model import Pose, Scene
from sim.mjcf import scene_to_mjcf

__all__ = ["DepthRenderer"]


class DepthRenderer:
    """Render ideal depth images of one scene.

    The MuJoCo model is compiled once here; each render only casts rays.

    Parameters
    ----------
    scene : Scene
    spec : KinectSpec
        Resolution, field of view and depth range of the simulated sensor.

    Attributes
    ----------
    model : mujoco.MjModel
        The compiled scene (geoms named as in :func:`sim.mjcf.scene_to_mjcf`).
    data : mujoco.MjData
    """

    def __init__(self, scene: Scene, spec: KinectSpec = KINECT_V1) -> None:
        if not isinstance(spec, KinectSpec):
            raise TypeError(f"spec must be a KinectSpec, got {type(spec).__name__}")
        self.scene = scene
        self.spec = spec
        self.model = mujoco.MjModel.from_xml_string(scene_to_mjcf(scene))
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)  # places the static geoms

        rays = spec.pixel_rays().reshape(-1, 3)             # depth-1 rays, camera frame
        self._ray_length = np.linalg.norm(rays, axis=1)      # metres along a ray per metre of depth
        self._unit_rays = rays / self._ray_length[:, None]
        # nothing beyond the farthest in-range reading (at the image corner) matters
        self._cutoff = float(spec.max_range_m * self._ray_length.max() * 1.01)
        n = rays.shape[0]
        self._geomid = np.empty(n, dtype=np.int32)
        self._dist = np.empty(n, dtype=np.float64)
        self._normal = np.empty(3 * n, dtype=np.float64)

    def render(self, pose: Pose) -> np.ndarray:
        """Depth image seen from ``pose``.

        Parameters
        ----------
        pose : Pose
            Sensor position and heading in the world; ``|tilt_deg| <= 27`` (the motor's range).

        Returns
        -------
        depth : (H, W) float32, metres along the optical axis, 0 = no reading
            No surface hit, or a reading outside ``[spec.min_range_m, spec.max_range_m]``.
        """
        return self._cast(pose, with_normals=False)[0]

    def render_with_normals(self, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """Depth image and the surface normal at every reading.

        Returns
        -------
        depth : (H, W) float32, metres, 0 = no reading
        normals : (H, W, 3) float64, unit vectors in the camera frame
            Outward normal of the surface hit (pointing back at the sensor for the walls, floor
            and boxes it sees); zero where ``depth == 0``.
        """
        return self._cast(pose, with_normals=True)

    def _cast(self, pose: Pose, *, with_normals: bool):
        _check_pose(pose)
        rotation = pose.camera_to_world()
        vec = np.ascontiguousarray(self._unit_rays @ rotation.T).reshape(-1)
        n = self._dist.shape[0]
        mujoco.mj_multiRay(self.model, self.data, pose.position, vec, None, 1, -1,
                           self._geomid, self._dist, self._normal if with_normals else None, n,
                           self._cutoff)
        depth = self._dist / self._ray_length
        valid = ((self._geomid >= 0) & (depth >= self.spec.min_range_m)
                 & (depth <= self.spec.max_range_m))
        shape = (self.spec.height, self.spec.width)
        depth = np.where(valid, depth, 0.0).astype(np.float32).reshape(shape)
        if not with_normals:
            return depth, None
        normals = self._normal.reshape(-1, 3) @ rotation   # world -> camera: R.T @ n per row
        normals[~valid] = 0.0
        return depth, normals.reshape(*shape, 3)


def _check_pose(pose: Pose) -> None:
    values = {"x": pose.x, "y": pose.y, "yaw_deg": pose.yaw_deg, "height_m": pose.height_m,
              "tilt_deg": pose.tilt_deg}
    for name, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f"pose.{name} must be finite, got {value!r}")
    if abs(pose.tilt_deg) > TILT_LIMIT_DEG:
        raise ValueError(f"pose.tilt_deg must be within +-{TILT_LIMIT_DEG:g} degrees (the "
                         f"Kinect motor's range), got {pose.tilt_deg!r}")
    if pose.height_m <= 0:
        raise ValueError(f"pose.height_m must be > 0 (above the floor), got {pose.height_m!r}")
