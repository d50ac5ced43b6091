"""A disc robot carrying the Kinect, in the MuJoCo world of a scene.

The robot is a body ``robot`` with two slide joints (world x, y) and a hinge about z, each driven
by a velocity actuator, and one cylinder geom ``robot_base`` whose bottom stays
``RobotParams.clearance_m`` above the floor plane (so it never touches the floor; every contact
it makes is a collision with a wall or an obstacle). The Kinect is not a MuJoCo camera: depth is
ray cast from the sensor's pose on the robot, excluding the robot's own body, with the rays of
:meth:`KinectSpec.pixel_rays` (as :class:`sim.render.DepthRenderer`): by
:class:`sim.envs.raycast.PrimitiveRayCaster` when the world is boxes, upright cylinders and the
floor (every built-in scene but the L-room), else by ``mujoco.mj_multiRay``; the same depth.

MuJoCo collides a mesh geom as its convex hull, so a non-convex obstacle (the office's L-shaped
desk) would stop the robot in its notch, where the navigation ground truth
(:mod:`sim.envs.floor_grid`) has free floor. The robot's world therefore builds each non-convex
polygon obstacle from convex pieces: boxes where its edges are axis-aligned in its own frame
(cheaper to ray cast than the mesh, too: at 160x120 the L-desk's mesh was a fifth to a third
of the office's ray cast), else its constrained Delaunay triangles as prisms. The surface the
Kinect sees is the same.

A motion is a target pose (x, y, yaw) reached by a velocity command proportional to the
remaining error (capped at ``max_speed_m_s`` / ``max_turn_rad_s``), integrated by MuJoCo. When
the target is reached the pose is set to the target exactly (so a discrete 0.25 m step is 0.25 m
bit for bit); when a contact stops the robot short of it, the pose MuJoCo reached is kept and the
motion counts as a collision.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np
import shapely

from kinect_model.spec import TILT_LIMIT_DEG, KinectSpec
from scenes.model import PolygonObstacle, Pose, Scene
from sim.mjcf import prism_mesh, scene_to_mjcf
from sim.envs.raycast import primitive_caster_for
from sim.render import RayCaster

__all__ = ["MotionResult", "RobotParams", "RobotSim", "robot_mjcf"]


@dataclass(frozen=True)
class RobotParams:
    """The robot's body and its sensor mount.

    Parameters
    ----------
    radius_m : float
        Radius of the disc base (0.175 m: a 0.35 m robot, a TurtleBot-sized base).
    body_height_m : float
        Height of the cylinder geom.
    clearance_m : float
        Gap between the floor and the bottom of the geom.
    mass_kg : float
    sensor_height_m : float
        Height of the Kinect's optical centre above the floor.
    sensor_tilt_deg : float
        The Kinect motor's tilt (positive up), within +-27 degrees.
    max_speed_m_s, max_turn_rad_s : float
        Caps of the velocity command.
    timestep_s : float
        MuJoCo's integration step.
    """

    radius_m: float = 0.175
    body_height_m: float = 0.2
    clearance_m: float = 0.02
    mass_kg: float = 5.0
    sensor_height_m: float = 0.64
    sensor_tilt_deg: float = -15.0
    max_speed_m_s: float = 1.0
    max_turn_rad_s: float = 3.0
    timestep_s: float = 0.01

    def __post_init__(self) -> None:
        for name in ("radius_m", "body_height_m", "clearance_m", "mass_kg", "sensor_height_m",
                     "max_speed_m_s", "max_turn_rad_s", "timestep_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"RobotParams.{name} must be a number > 0, got {value!r}")
        if not abs(self.sensor_tilt_deg) <= TILT_LIMIT_DEG:
            raise ValueError(f"RobotParams.sensor_tilt_deg must be within +-{TILT_LIMIT_DEG:g}, "
                             f"got {self.sensor_tilt_deg!r}")


def robot_mjcf(scene: Scene, params: RobotParams = RobotParams()) -> str:
    """The scene's MJCF (:func:`sim.mjcf.scene_to_mjcf`) with the robot added.

    Returns
    -------
    xml : str
        The scene's model plus a body ``robot`` (joints ``robot_x``, ``robot_y``,
        ``robot_yaw``; geom ``robot_base``) appended to the worldbody, three velocity
        actuators, and the ``implicitfast`` integrator (stable with stiff velocity servos).
    """
    root = ET.fromstring(scene_to_mjcf(scene))
    option = root.find("option")
    if option is None:
        option = ET.SubElement(root, "option")
    option.set("timestep", f"{params.timestep_s:.9g}")
    option.set("integrator", "implicitfast")
    world = root.find("worldbody")
    if world is None:
        raise ValueError("the scene's MJCF has no <worldbody>")
    _convex_pieces(root, world, scene)
    body = ET.SubElement(world, "body", name="robot", pos="0 0 0")
    ET.SubElement(body, "joint", name="robot_x", type="slide", axis="1 0 0", damping="0")
    ET.SubElement(body, "joint", name="robot_y", type="slide", axis="0 1 0", damping="0")
    ET.SubElement(body, "joint", name="robot_yaw", type="hinge", axis="0 0 1", damping="0")
    half = params.body_height_m / 2
    ET.SubElement(body, "geom", name="robot_base", type="cylinder",
                  size=f"{params.radius_m:.9g} {half:.9g}",
                  pos=f"0 0 {params.clearance_m + half:.9g}", mass=f"{params.mass_kg:.9g}",
                  condim="1", rgba="0.2 0.35 0.8 1")   # frictionless: a bump does not spin it
    actuators = ET.SubElement(root, "actuator")
    # kv sets the servo's time constant mass / kv = 25 ms
    kv = params.mass_kg / 0.025
    inertia = 0.5 * params.mass_kg * params.radius_m ** 2
    for joint, gain in (("robot_x", kv), ("robot_y", kv), ("robot_yaw", inertia / 0.025)):
        ET.SubElement(actuators, "velocity", name=f"{joint}_vel", joint=joint,
                      kv=f"{gain:.9g}", ctrllimited="false")
    return ET.tostring(root, encoding="unicode")


def _fmt(*values: float) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def rectilinear_boxes(polygon) -> list[tuple[float, float, float, float]] | None:
    """Axis-aligned boxes ``(x0, y0, x1, y1)`` whose union is ``polygon``, or None.

    The grid of the vertices' distinct x and y cuts the polygon into cells; the cells inside
    are merged along each row of the grid. None when an edge is not axis-aligned.
    """
    xy = np.asarray(polygon.exterior.coords)
    d = np.diff(xy, axis=0)
    if not np.all((np.abs(d[:, 0]) < 1e-9) | (np.abs(d[:, 1]) < 1e-9)):
        return None
    xs, ys = np.unique(np.round(xy[:, 0], 9)), np.unique(np.round(xy[:, 1], 9))
    boxes = []
    for y0, y1 in zip(ys[:-1], ys[1:]):
        centres = (xs[:-1] + xs[1:]) / 2
        inside = shapely.contains_xy(polygon, centres, np.full(len(centres), (y0 + y1) / 2))
        k = 0
        while k < len(inside):
            if not inside[k]:
                k += 1
                continue
            start = k
            while k < len(inside) and inside[k]:
                k += 1
            boxes.append((float(xs[start]), float(y0), float(xs[k]), float(y1)))
    return boxes


def _convex_pieces(root: ET.Element, world: ET.Element, scene: Scene) -> None:
    """Replace each non-convex polygon obstacle's mesh geom by convex pieces (in place)."""
    asset = root.find("asset")
    for i, obstacle in enumerate(scene.obstacles):
        if not isinstance(obstacle, PolygonObstacle):
            continue
        footprint = obstacle.footprint()
        if footprint.convex_hull.area - footprint.area <= 1e-9 * footprint.area:
            continue                                     # convex: the mesh's hull is itself
        name = f"obstacle_{i}"
        geom = world.find(f"geom[@name='{name}']")
        if geom is None:
            raise ValueError(f"the scene's MJCF has no geom {name!r}")
        rgba = geom.get("rgba")
        world.remove(geom)
        z0, z1 = float(obstacle.z0_m), float(obstacle.height_m)
        boxes = rectilinear_boxes(footprint)
        if boxes is not None:
            for k, (x0, y0, x1, y1) in enumerate(boxes):
                ET.SubElement(world, "geom", name=f"{name}_part{k}", type="box",
                              pos=_fmt((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2),
                              size=_fmt((x1 - x0) / 2, (y1 - y0) / 2, (z1 - z0) / 2),
                              rgba=rgba)
            continue
        triangles = shapely.constrained_delaunay_triangles(footprint).geoms
        for k, triangle in enumerate(triangles):
            vertices, faces = prism_mesh(triangle, z1, z0=z0)
            ET.SubElement(asset, "mesh", name=f"{name}_part{k}_mesh",
                          vertex=" ".join(_fmt(*v) for v in vertices),
                          face=" ".join(f"{a} {b} {c}" for a, b, c in faces))
            ET.SubElement(world, "geom", name=f"{name}_part{k}", type="mesh",
                          mesh=f"{name}_part{k}_mesh", rgba=rgba)


@dataclass(frozen=True)
class MotionResult:
    """What one motion did.

    Attributes
    ----------
    collided : bool
        A contact stopped the robot short of its target.
    reached : bool
        The target was reached (and the pose set to it exactly).
    pose : (3,) float
        ``(x, y, yaw_rad)`` after the motion, world frame.
    """

    collided: bool
    reached: bool
    pose: np.ndarray


class RobotSim:
    """The MuJoCo world of a scene with the robot in it: motion and depth from the robot.

    Parameters
    ----------
    scene : Scene
    spec : KinectSpec
    params : RobotParams
    """

    #: A motion stops when the robot is this close to its target (metres, radians).
    REACH_TOLERANCE = (1e-3, 1e-3)
    #: Gain of the velocity command (1/s): command = gain * remaining error, capped.
    GAIN = 15.0

    def __init__(self, scene: Scene, spec: KinectSpec, params: RobotParams = RobotParams()):
        if not isinstance(spec, KinectSpec):
            raise TypeError(f"spec must be a KinectSpec, got {type(spec).__name__}")
        self.scene, self.spec, self.params = scene, spec, params
        self.model = mujoco.MjModel.from_xml_string(robot_mjcf(scene, params))
        self.data = mujoco.MjData(self.model)
        self.body_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "robot")
        self.geom_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "robot_base")
        self.floor_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._caster = RayCaster(self.model, self.data, spec, exclude_body=self.body_id)
        self.set_pose(0.0, 0.0, 0.0)
        # the same depth, cheaper, where the world is boxes, upright cylinders and the floor
        # (None otherwise; normals and the projector always come from mj_multiRay); reads the
        # static geoms' poses, so after the forward pass of set_pose
        self._primitive_caster = primitive_caster_for(self.model, self.data, spec,
                                                      exclude_body=self.body_id)

    # ------------------------------------------------------------------ state

    def set_pose(self, x: float, y: float, yaw_rad: float) -> None:
        """Place the robot at rest at ``(x, y)`` world metres, heading ``yaw_rad``."""
        self.data.qpos[:3] = (x, y, yaw_rad)
        self.data.qvel[:] = 0.0
        self.data.ctrl[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    @property
    def pose(self) -> np.ndarray:
        """``(x, y, yaw_rad)``, world frame (yaw unwrapped)."""
        return self.data.qpos[:3].copy()

    def sensor_pose(self, pose: np.ndarray | None = None) -> Pose:
        """The Kinect's :class:`Pose` for a robot pose (default: the current one)."""
        x, y, yaw = self.pose if pose is None else pose
        return Pose(float(x), float(y), math.degrees(float(yaw)), self.params.sensor_height_m,
                    self.params.sensor_tilt_deg)

    def in_contact(self) -> bool:
        """Whether the robot's geom touches anything now."""
        if self.data.ncon == 0:
            return False
        return bool(np.any(self.data.contact.geom == self.geom_id))

    # ------------------------------------------------------------------ motion

    def move_to(self, target: np.ndarray, *, max_time_s: float) -> MotionResult:
        """Drive towards ``target`` ``(x, y, yaw_rad)`` for at most ``max_time_s`` seconds.

        Parameters
        ----------
        target : (3,) float, world frame
        max_time_s : float, > 0

        Returns
        -------
        MotionResult
        """
        target = np.asarray(target, dtype=np.float64)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise ValueError(f"target must be a finite (3,) pose, got {target!r}")
        if not max_time_s > 0:
            raise ValueError(f"max_time_s must be > 0, got {max_time_s!r}")
        p = self.params
        touched = False
        reached = False
        n_steps = max(1, math.ceil(max_time_s / p.timestep_s))
        # plain floats in the loop (the same float64 arithmetic, without numpy's overhead)
        tx, ty, tyaw = (float(v) for v in target)
        qpos, ctrl = self.data.qpos, self.data.ctrl
        gain, vmax, wmax = self.GAIN, p.max_speed_m_s, p.max_turn_rad_s
        for _ in range(n_steps):
            ex, ey, eyaw = tx - float(qpos[0]), ty - float(qpos[1]), tyaw - float(qpos[2])
            if (math.hypot(ex, ey) < self.REACH_TOLERANCE[0]
                    and abs(eyaw) < self.REACH_TOLERANCE[1]):
                reached = True
                break
            vx, vy = ex * gain, ey * gain
            speed = math.hypot(vx, vy)
            if speed > vmax:
                scale = vmax / speed
                vx, vy = vx * scale, vy * scale
            ctrl[0], ctrl[1] = vx, vy
            ctrl[2] = min(max(eyaw * gain, -wmax), wmax)
            mujoco.mj_step(self.model, self.data)
            touched = touched or self.in_contact()
        else:
            error = target - self.data.qpos[:3]
            reached = (math.hypot(error[0], error[1]) < 0.01 and abs(error[2]) < 0.01)
        if reached and not touched:
            self.set_pose(*target)
        else:
            self.data.qvel[:] = 0.0
            self.data.ctrl[:] = 0.0
            mujoco.mj_forward(self.model, self.data)
        return MotionResult(collided=touched and not reached, reached=reached, pose=self.pose)

    def free_at(self, x: float, y: float, yaw_rad: float = 0.0) -> bool:
        """Whether the robot placed at ``(x, y)`` touches nothing (the current pose is kept)."""
        saved = self.pose
        self.set_pose(x, y, yaw_rad)
        free = not self.in_contact()
        self.set_pose(*saved)
        return free

    # ------------------------------------------------------------------ sensing

    def cast(self, pose: Pose, *, with_normals: bool = False):
        """Ray cast the Kinect's depth from ``pose``, the robot's own body excluded.

        Without normals, a world of boxes, upright cylinders and the floor is cast by
        :class:`sim.envs.raycast.PrimitiveRayCaster` (the same depth as ``mj_multiRay``, 2-3.5x
        cheaper); otherwise by :class:`sim.render.RayCaster`.

        Returns
        -------
        depth : (H, W) float32, metres along the optical axis, 0 = no reading
        normals : (H, W, 3) float64 camera frame, or None
        hit_floor : (H, W) bool
            Readings on the floor geom.
        """
        caster = self._caster
        if self._primitive_caster is not None and not with_normals:
            caster = self._primitive_caster
        depth, normals, geomid = caster.cast(pose, with_normals=with_normals)
        hit_floor = geomid == self.floor_id
        return depth, normals, hit_floor

    def projector_visibility(self, pose: Pose, depth: np.ndarray,
                             tolerance_m: float = 1e-3) -> np.ndarray:
        """Which readings the IR projector lights (as ``DepthRenderer.projector_visibility``)."""
        return self._caster.projector_visibility(pose, depth, tolerance_m)
