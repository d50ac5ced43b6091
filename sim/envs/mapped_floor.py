"""Gymnasium environments whose robot moves on the floor it has mapped itself.

A disc robot (:mod:`sim.envs.robot`) carries a simulated Kinect through a scene. Every step it
renders a depth frame, maps it with the fast mapper (:func:`mapping.fast.map_frame_fast`) into
the thesis's common map frame (origin at the episode's start sensor, forward -x, left -y) using
its odometry, and ORs the frame's floor into its map. With ``mapped_floor_only=True`` it may only
move where its own map says there is floor: false floor then shows up as collisions, missed
floor as refused moves.

Environments (registered by :func:`sim.envs.register_envs`, which ``import sim`` runs; with no
import, ``gymnasium.make("sim:floorbench/MappedFloorNav-v1")``):

- ``floorbench/MappedFloorNav-v1`` (:class:`MappedFloorNavEnv`): reach a point goal (PointNav,
  Anderson et al. 2018) and call ``stop`` within ``success_distance_m`` of it.
- ``floorbench/MappedFloorExplore-v1`` (:class:`MappedFloorExploreEnv`): map as much of the
  free floor as possible.
- ``-v0`` of both: the first version (see the history).

Version history
---------------
v1
    Observations for image policies: ``depth`` (1, H, W) (float32 metres, or uint8 with
    ``depth_dtype="uint8"``) and ``map`` (1, S, S) with a leading channel axis; ``pose`` and
    ``pointgoal`` bounded by :data:`POSE_BOUND_M` whatever the scene (so office and classroom
    envs share one observation space); a new ``last_move`` ``MultiBinary(2)`` (refused,
    collided). The reward teaches: a refused move costs ``refused_penalty`` (0.05), a
    ``stop`` that is not a success ends the episode as a failure and costs
    ``failed_stop_penalty`` (2.5). The exact observed floor behind ``info["iou"]`` is no
    longer computed every step (``iou_every_step=False``; :meth:`MappedFloorEnv.episode_iou`
    gives it on demand, the same number). Optional OpenGL depth (``renderer="gl"``). The
    robot's world builds non-convex obstacles from convex pieces (MuJoCo collided the
    office's L-desk as its convex hull; :mod:`sim.envs.robot`), so v0 ids changed there too.
v0
    First version: Discrete(stop, forward 0.25 m, turn left 10 deg, turn right 10 deg) or a
    normalised Box (v, omega); 160x120 depth; fast mapping at 5 cm; egocentric 64x64 map crop
    at 10 cm; 500 steps per episode. Still registered; it is v1's class with the v0 options
    (:data:`V0_KWARGS`).

Spaces (v1)
-----------
Observation ``Dict``:

- ``depth``: (1, H, W) float32, metres along the optical axis, 0 = no reading; with
  ``depth_dtype="uint8"`` the depth in steps of ``max_range / 255`` (rounded; 0 = no reading).
- ``map``: (1, S, S) uint8 egocentric crop of the robot's map, centred on the robot, its
  heading up (row 0 is ahead, column 0 on its left): 0 unknown, 1 mapped floor, 2 observed,
  not floor (a depth reading fell in the cell, none of the floor).
- ``pose``: (3,) float32 ``(x, y, theta)`` from odometry in the map frame: metres (clipped to
  ``+-POSE_BOUND_M``) and radians (counter-clockwise, in ``[-pi, pi)``); the start is
  ``(0, 0, 0)``; forward is -x.
- ``last_move``: (2,) int8 ``MultiBinary``: the last action's move was refused (it would have
  left the traversable cells) / a contact stopped it; ``(0, 0)`` after reset.
- ``pointgoal`` (Nav only): (2,) float32 ``(distance_m, angle_rad)`` of the goal from the
  robot's odometry pose (distance clipped to ``2 POSE_BOUND_M``), the angle
  counter-clockwise from its heading, in ``[-pi, pi)``.

v0 had ``depth`` (H, W), ``map`` (S, S), no ``last_move``, and ``pose``/``pointgoal`` bounds
from the scene's diagonal plus 10 m.

Starting the map: a Kinect sees no floor closer than about 0.9 m (its 0.8 m minimum range and
the tilt), so at reset the robot is told the free floor within ``start_known_radius_m`` of its
start (as a person placing it would know), and the cells it has stood on count as floor. Both
let it move (they are "traversable"); neither counts as mapped floor in the metrics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import shapely
from gymnasium import spaces

from kinect_model.errors import NoFloorFound
from kinect_model.mesh import organized_mesh
from kinect_model.noise import NoiseModel, NoNoise, noise_from_name
from kinect_model.spec import KINECT_V1, KinectSpec, spec_from_preset
from mapping.fast import FastParams, map_frame_fast
from scenes.builtin import get_scene
from scenes.model import Pose, Scene
from sim.envs.episodes import Episode, episodes_path, load_episodes, sample_episode
from sim.envs.floor_grid import WorldGrid
from sim.envs.observed_truth import ObservedFloorTest
from sim.envs.robot import RobotParams, RobotSim

__all__ = [
    "FLOOR",
    "FORWARD",
    "NOT_FLOOR",
    "STOP",
    "TURN_LEFT",
    "TURN_RIGHT",
    "UNKNOWN",
    "MapState",
    "MappedFloorEnv",
    "MappedFloorExploreEnv",
    "MappedFloorNavEnv",
    "OdometryNoise",
    "POSE_BOUND_M",
    "V0_KWARGS",
]

#: Discrete actions (Habitat's PointNav order).
STOP, FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3
#: Values of the ``map`` observation.
UNKNOWN, FLOOR, NOT_FLOOR = 0, 1, 2
#: Fast-mapper settings for the environment: fewer RANSAC samples than a capture's default, as
#: a 160x120 frame has fewer points (measured: same floor, 3x faster).
ENV_FAST_PARAMS = FastParams(subsample=1000, hypotheses=100, pixel_size_m=0.05)
#: Bound of the ``pose`` observation's x and y (metres, either sign) in v1, whatever the scene;
#: ``pointgoal``'s distance is bounded by twice this.
POSE_BOUND_M = 50.0
#: The options that make v1's class behave as v0 (registered as ``-v0``).
V0_KWARGS = {"channel_axis": False, "last_move_observation": False, "pose_bound_m": None,
             "refused_penalty": 0.0, "failed_stop_penalty": 0.0, "iou_every_step": True}


@dataclass(frozen=True)
class OdometryNoise:
    """Gaussian odometry error per step, proportional to the motion.

    Parameters
    ----------
    translation_per_m : float
        Standard deviation of each translation component, metres per metre travelled.
    rotation_per_rad : float
        Standard deviation of the heading, radians per radian turned.
    rotation_per_m : float
        Standard deviation of the heading, radians per metre travelled.
    """

    translation_per_m: float = 0.0
    rotation_per_rad: float = 0.0
    rotation_per_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("translation_per_m", "rotation_per_rad", "rotation_per_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"OdometryNoise.{name} must be a number >= 0, got {value!r}")

    @property
    def is_zero(self) -> bool:
        return self.translation_per_m == self.rotation_per_rad == self.rotation_per_m == 0


@dataclass(frozen=True)
class MapState:
    """The robot's own map, allocentric (what a planner on board would use).

    Attributes
    ----------
    labels : (nx, ny) uint8
        :data:`UNKNOWN` / :data:`FLOOR` / :data:`NOT_FLOOR` per map cell, indexed
        ``[ix - lo[0], iy - lo[1]]``; cell ``(ix, iy)`` covers ``x in [ix p, (ix + 1) p)``
        of the map frame.
    traversable : (nx, ny) bool
        Where the robot may move with ``mapped_floor_only``: mapped floor, the floor it was
        told at the start, and the cells it has stood on.
    lo : (2,) int
    pixel_size_m : float
    pose : (3,) float
        ``(x, y, theta)`` odometry pose in the map frame (metres, radians).
    goal : (2,) float or None
        The goal in the map frame, from the start (Nav only).
    """

    labels: np.ndarray
    traversable: np.ndarray
    lo: np.ndarray
    pixel_size_m: float
    pose: np.ndarray
    goal: np.ndarray | None

    def cell_of(self, xy) -> tuple[int, int]:
        """Array index ``(i, j)`` of the cell holding map-frame point ``xy`` (may be outside)."""
        ij = np.floor(np.asarray(xy, dtype=np.float64) / self.pixel_size_m).astype(np.int64)
        return int(ij[0] - self.lo[0]), int(ij[1] - self.lo[1])

    def centre_of(self, ij) -> np.ndarray:
        """Map-frame ``(x, y)`` of array cell ``ij``."""
        return (np.asarray(ij, dtype=np.float64) + self.lo + 0.5) * self.pixel_size_m


def _wrap(angle: float) -> float:
    return float((angle + math.pi) % (2 * math.pi) - math.pi)


def _resolve_scene(scene) -> Scene:
    if isinstance(scene, Scene):
        return scene
    if isinstance(scene, str):
        return get_scene(scene)
    raise TypeError(f"scene must be a scene id or a Scene, got {type(scene).__name__}")


def _resolve_spec(spec, resolution) -> KinectSpec:
    if spec is None:
        spec = KINECT_V1
    elif isinstance(spec, str):
        spec = spec_from_preset(spec)
    elif not isinstance(spec, KinectSpec):
        raise TypeError(f"spec must be a KinectSpec, a preset name or None, got "
                        f"{type(spec).__name__}")
    if resolution is not None:
        try:
            width, height = (int(v) for v in resolution)
        except (TypeError, ValueError):
            raise ValueError(f"resolution must be (width, height), got {resolution!r}") from None
        spec = spec.with_resolution(width, height)
    return spec


def _resolve_noise(noise, noise_params) -> NoiseModel:
    if isinstance(noise, NoiseModel):
        return noise
    if isinstance(noise, str):
        return noise_from_name(noise, **dict(noise_params or {}))
    raise TypeError(f"noise must be a noise name or a NoiseModel, got {type(noise).__name__}")


class MappedFloorEnv(gym.Env):
    """Base of the environments: robot, sensor, mapping, metrics and rendering.

    Parameters
    ----------
    scene : str or Scene
        A built-in scene id or alias (``"classroom"``, ``"office"``) or a Scene.
    render_mode : {None, "rgb_array"}
        ``"rgb_array"``: a top-down image (H, W, 3) uint8 of the scene (free floor light,
        obstacles and walls dark), the mapped floor (green where true, red where false), the
        robot (blue, a line for its heading) and the goal (orange).
    spec : KinectSpec, preset name or None
        The sensor (default the Kinect v1 design card) ...
    resolution : (width, height) or None
        ... at this resolution (default 160x120; None keeps the spec's).
    noise : str or NoiseModel
        Depth noise (``"none"``, ``"gaussian"``, ``"kinect"``, ...), drawn from the env's
        ``np_random``.
    noise_params : dict, optional
        Parameters of a named noise model.
    robot : RobotParams
        Body, sensor height (0.64 m) and tilt (-15 deg) of the thesis's classroom experiment.
    action_type : {"discrete", "continuous"}
        ``Discrete(4)``: stop, forward ``forward_step_m``, turn left / right ``turn_deg``.
        ``Box([-1, 1]^2)``: ``(v, omega)`` as shares of ``max_speed_m_s`` and
        ``max_turn_rad_s``, held for ``control_period_s``.
    forward_step_m, turn_deg : float
    max_speed_m_s, max_turn_rad_s, control_period_s : float
        The continuous action's scale and duration.
    mapped_floor_only : bool
        Refuse a move whose path (the robot's centre, sampled every map cell) leaves the
        traversable cells (see :class:`MapState`).
    start_known_radius_m : float
        Radius of the free floor the robot is told at the start.
    odometry_noise : OdometryNoise
    mapping_params : FastParams
        The fast mapper's settings; its ``pixel_size_m`` is the map's cell.
    map_size : int
        Side of the egocentric ``map`` observation, cells.
    map_cell_m : float
        Cell of the ``map`` observation, metres (sampled from the map, nearest cell).
    episodes : {"sampled", "fixed"}
        ``reset(seed=...)`` samples an episode from the env's ``np_random`` (start and goal on
        navigable floor, geodesic distance in ``geodesic_range_m``), or draws one of the
        scene's fixed episodes (``sim/episodes/<scene-id>.json``). ``reset(options={"episode":
        i})`` always runs fixed episode ``i``.
    geodesic_range_m : (float, float)
    collision_penalty : float
        Subtracted from the reward on a step that a contact stopped (default 0.1).
    refused_penalty : float
        Subtracted on a refused move (default 0.05; v0: 0).
    failed_stop_penalty : float
        Subtracted when ``stop`` ends the episode without success (default 2.5, the success
        bonus: with a discount of 0.99 the slack of walking on costs at most 1, so stopping
        early never pays; v0: 0).
    depth_dtype : {"float32", "uint8"}
        ``depth`` in metres, or in uint8 steps of ``max_range / 255`` (0 = no reading).
    channel_axis : bool
        ``depth`` and ``map`` as (1, H, W) and (1, S, S) images (v1), or without the channel
        axis (v0).
    last_move_observation : bool
        Add the ``last_move`` observation (v1).
    pose_bound_m : float or None
        Bound of ``pose``'s x, y (and half the bound of ``pointgoal``'s distance), metres;
        None: the scene's diagonal plus 10 m (v0, so the space depends on the scene).
    iou_every_step : bool
        Rasterise the exact observed floor of every frame during the step so ``info["iou"]``
        is current (about 0.8 ms a step in the office at 160x120, an eighth of a step); False
        (default) leaves it to :meth:`episode_iou`, which gives the same number when asked.
    renderer : {"raycast", "gl"}
        Depth by ray casting (default: :class:`sim.envs.raycast.PrimitiveRayCaster` where the
        world is boxes, upright cylinders and the floor, else ``mujoco.mj_multiRay``; the same
        depth) or by MuJoCo's OpenGL depth
        (:class:`sim.render_gl.GLRenderer`, needs EGL or OSMesa; the same depth within 1 mm,
        3.5x faster than ``mj_multiRay`` at 160x120).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, scene="office", *, render_mode: str | None = None,
                 spec=None, resolution=(160, 120), noise="none", noise_params=None,
                 robot: RobotParams = RobotParams(), action_type: str = "discrete",
                 forward_step_m: float = 0.25, turn_deg: float = 10.0,
                 max_speed_m_s: float = 0.5, max_turn_rad_s: float = 1.0,
                 control_period_s: float = 0.5, mapped_floor_only: bool = True,
                 start_known_radius_m: float = 1.0,
                 odometry_noise: OdometryNoise = OdometryNoise(),
                 mapping_params: FastParams = ENV_FAST_PARAMS, map_size: int = 64,
                 map_cell_m: float = 0.1, episodes: str = "sampled",
                 geodesic_range_m=(1.0, 6.0), collision_penalty: float = 0.1,
                 refused_penalty: float = 0.05, failed_stop_penalty: float = 2.5,
                 depth_dtype: str = "float32", channel_axis: bool = True,
                 last_move_observation: bool = True, pose_bound_m: float | None = POSE_BOUND_M,
                 iou_every_step: bool = False, renderer: str = "raycast"):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of "
                             f"{self.metadata['render_modes']}, got {render_mode!r}")
        if action_type not in ("discrete", "continuous"):
            raise ValueError(f"action_type must be 'discrete' or 'continuous', got "
                             f"{action_type!r}")
        if episodes not in ("sampled", "fixed"):
            raise ValueError(f"episodes must be 'sampled' or 'fixed', got {episodes!r}")
        if depth_dtype not in ("float32", "uint8"):
            raise ValueError(f"depth_dtype must be 'float32' or 'uint8', got {depth_dtype!r}")
        if renderer not in ("raycast", "gl"):
            raise ValueError(f"renderer must be 'raycast' or 'gl', got {renderer!r}")
        penalties = {"collision_penalty": collision_penalty, "refused_penalty": refused_penalty,
                     "failed_stop_penalty": failed_stop_penalty}
        for name, value in penalties.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a number >= 0, got {value!r}")
        if pose_bound_m is not None and not (isinstance(pose_bound_m, (int, float))
                                             and math.isfinite(pose_bound_m)
                                             and pose_bound_m > 0):
            raise ValueError(f"pose_bound_m must be a number > 0 or None, got {pose_bound_m!r}")
        positive = {"forward_step_m": forward_step_m, "turn_deg": turn_deg,
                    "max_speed_m_s": max_speed_m_s, "max_turn_rad_s": max_turn_rad_s,
                    "control_period_s": control_period_s, "map_cell_m": map_cell_m}
        for name, value in positive.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a number > 0, got {value!r}")
        if not (isinstance(map_size, (int, np.integer)) and map_size >= 4):
            raise ValueError(f"map_size must be an integer >= 4, got {map_size!r}")
        if not (math.isfinite(start_known_radius_m) and start_known_radius_m >= 0):
            raise ValueError(f"start_known_radius_m must be >= 0, got {start_known_radius_m!r}")
        low_high = tuple(float(v) for v in geodesic_range_m)
        if len(low_high) != 2 or not 0 <= low_high[0] < low_high[1]:
            raise ValueError(f"geodesic_range_m must be (min, max) with 0 <= min < max, got "
                             f"{geodesic_range_m!r}")
        if not isinstance(robot, RobotParams):
            raise TypeError(f"robot must be RobotParams, got {type(robot).__name__}")
        if not isinstance(odometry_noise, OdometryNoise):
            raise TypeError(f"odometry_noise must be OdometryNoise, got "
                            f"{type(odometry_noise).__name__}")
        if not isinstance(mapping_params, FastParams):
            raise TypeError(f"mapping_params must be FastParams, got "
                            f"{type(mapping_params).__name__}")

        self.render_mode = render_mode
        self.scene = _resolve_scene(scene)
        self.kinect_spec = _resolve_spec(spec, resolution)
        self.noise = _resolve_noise(noise, noise_params)
        self.robot_params = robot
        self.action_type = action_type
        self.forward_step_m, self.turn_rad = float(forward_step_m), math.radians(turn_deg)
        self.max_speed_m_s, self.max_turn_rad_s = float(max_speed_m_s), float(max_turn_rad_s)
        self.control_period_s = float(control_period_s)
        self.mapped_floor_only = bool(mapped_floor_only)
        self.start_known_radius_m = float(start_known_radius_m)
        self.odometry_noise = odometry_noise
        self.mapping_params = mapping_params
        self.pixel_m = mapping_params.pixel_size_m
        self.map_size, self.map_cell_m = int(map_size), float(map_cell_m)
        self.episode_mode = episodes
        self.geodesic_range_m = low_high
        self.collision_penalty, self.refused_penalty = float(collision_penalty), \
            float(refused_penalty)
        self.failed_stop_penalty = float(failed_stop_penalty)
        self.depth_dtype, self.channel_axis = depth_dtype, bool(channel_axis)
        self.last_move_observation = bool(last_move_observation)
        self.iou_every_step, self.renderer = bool(iou_every_step), renderer

        self.sim = RobotSim(self.scene, self.kinect_spec, robot)
        self._gl = None
        if renderer == "gl":
            # the scene alone: the robot's body lies below the sensor's view (the lowest ray
            # is 36 degrees down, 0.4 m above the body at its rim)
            from sim.render_gl import GLRenderer

            self._gl = GLRenderer(self.scene, self.kinect_spec)
        self.grid = WorldGrid(self.scene, self.pixel_m, robot.radius_m)
        self._truth_test = ObservedFloorTest(self.scene, self.kinect_spec)
        self._needs = self.noise.required_inputs()
        self._fixed: tuple[Episode, ...] | None = None
        self._rays = self.kinect_spec.pixel_rays().reshape(-1, 3)
        self._rays_t = np.ascontiguousarray(self._rays.T)             # (3, H W)

        if action_type == "discrete":
            self.action_space = spaces.Discrete(4)
        else:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        outline = np.asarray(self.scene.outline, dtype=np.float64)
        if pose_bound_m is None:
            # v0: the scene's diagonal plus room for odometry drift
            self._reach_m = float(np.hypot(*(outline.max(axis=0) - outline.min(axis=0)))) + 10.0
        else:
            self._reach_m = float(pose_bound_m)
        reach = self._reach_m
        image = (1,) if self.channel_axis else ()
        depth_shape = image + (self.kinect_spec.height, self.kinect_spec.width)
        if depth_dtype == "uint8":
            depth_space = spaces.Box(0, 255, shape=depth_shape, dtype=np.uint8)
        else:
            depth_space = spaces.Box(0.0, float(self.kinect_spec.max_range_m),
                                     shape=depth_shape, dtype=np.float32)
        obs = {
            "depth": depth_space,
            "map": spaces.Box(0, 2, shape=image + (self.map_size, self.map_size),
                              dtype=np.uint8),
            "pose": spaces.Box(np.array([-reach, -reach, -math.pi], dtype=np.float32),
                               np.array([reach, reach, math.pi], dtype=np.float32),
                               dtype=np.float32),
        }
        if self.last_move_observation:
            obs["last_move"] = spaces.MultiBinary(2)
        obs.update(self._extra_observation_spaces())
        self.observation_space = spaces.Dict(obs)

        half = self.map_size / 2
        k = (np.arange(self.map_size) + 0.5 - half) * self.map_cell_m
        self._crop_ahead = np.repeat(-k[:, None], self.map_size, axis=1)   # row 0 ahead
        self._crop_left = np.repeat(-k[None, :], self.map_size, axis=0)    # column 0 left
        r = math.ceil(robot.radius_m / self.pixel_m)
        di, dj = np.mgrid[-r:r + 1, -r:r + 1]
        disc = (di ** 2 + dj ** 2) * self.pixel_m ** 2 <= robot.radius_m ** 2
        self._footprint = np.column_stack([di[disc], dj[disc]])
        self.episode: Episode | None = None

    # ------------------------------------------------------------------ hooks

    def _extra_observation_spaces(self) -> dict:
        return {}

    def _extra_observation(self) -> dict:
        return {}

    def _task_reward(self, action, moved: dict) -> tuple[dict, bool]:
        """The task's reward terms and whether the episode terminated."""
        raise NotImplementedError

    def _task_info(self) -> dict:
        return {}

    # ------------------------------------------------------------------ episodes

    def fixed_episodes(self) -> tuple[Episode, ...]:
        """The scene's fixed episode list (``sim/episodes/<scene-id>.json``).

        Raises
        ------
        SceneError
            The scene has no such file or it is malformed.
        """
        if self._fixed is None:
            self._fixed = load_episodes(episodes_path(self.scene.name),
                                        scene_name=self.scene.name)
        return self._fixed

    def _choose_episode(self, options) -> Episode:
        options = dict(options or {})
        if "episode" in options:
            chosen = options["episode"]
            if isinstance(chosen, Episode):
                return chosen
            fixed = self.fixed_episodes()
            if isinstance(chosen, bool) or not isinstance(chosen, (int, np.integer)) \
                    or not 0 <= chosen < len(fixed):
                raise ValueError(f"options['episode'] must be an Episode or an index in "
                                 f"[0, {len(fixed)}), got {chosen!r}")
            return fixed[int(chosen)]
        if self.episode_mode == "fixed":
            fixed = self.fixed_episodes()
            return fixed[int(self.np_random.integers(len(fixed)))]
        return sample_episode(self.grid, self.np_random, min_geodesic_m=self.geodesic_range_m[0],
                              max_geodesic_m=self.geodesic_range_m[1])

    # ------------------------------------------------------------------ gymnasium API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        episode = self._choose_episode(options)
        self.episode = episode
        x0, y0, yaw0_deg = episode.start
        yaw0 = math.radians(yaw0_deg)
        self._start = np.array([x0, y0], dtype=np.float64)
        self._f0 = np.array([math.cos(yaw0), math.sin(yaw0)])
        self._l0 = np.array([-math.sin(yaw0), math.cos(yaw0)])
        self._yaw0 = yaw0
        self.sim.set_pose(x0, y0, yaw0)
        self._est = np.array([x0, y0, yaw0], dtype=np.float64)
        self._goal_world = np.asarray(episode.goal, dtype=np.float64)
        self._goal_field = self.grid.geodesic_field(self._goal_world)

        self._build_map_grid()
        self.steps = 0
        self.collisions = 0
        self.refused_moves = 0
        self.path_length_m = 0.0
        self.success = False
        self.no_floor_frames = 0
        self._trail = [self.sim.pose[:2].copy()]
        self._mark_visited()
        self._last_new = (0, 0)
        self._last_move = np.zeros(2, dtype=np.int8)
        self._sensor_poses: list[Pose] = []   # true sensor poses, for the exact observed floor
        self._poses_rasterised = 0
        self._sense()
        self._geodesic = self.grid.lookup(self._goal_field, self.sim.pose[:2])
        return self._observation(), self._info()

    def step(self, action):
        if self.episode is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        moved = self._act(action)
        self.steps += 1
        self._sense()
        terms, terminated = self._task_reward(action, moved)
        reward = float(sum(terms.values()))
        info = self._info()
        info.update(terms)
        info.update(collided=moved["collided"], refused=moved["refused"])
        self._last_move = np.array([moved["refused"], moved["collided"]], dtype=np.int8)
        return self._observation(), reward, terminated, False, info

    def episode_iou(self) -> float:
        """IoU of the robot's mapped floor with the floor its frames truly saw, so far.

        The exact observed floor (:func:`scenes.ground_truth.observed_floor` of every frame's
        true sensor pose) is rasterised on the map grid for the frames not yet done; with
        ``iou_every_step`` this is ``info["iou"]``.
        """
        if self.episode is None:
            raise gym.error.ResetNeeded("call reset() before episode_iou()")
        self._rasterise_pending_truth()
        inter = int(np.count_nonzero(self._floor & self._gt_observed))
        union = int(np.count_nonzero(self._floor | self._gt_observed))
        return inter / union if union else 0.0

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self._render_top_down()

    def map_state(self) -> MapState:
        """The robot's own map and odometry pose (for on-board planners such as the agents)."""
        labels = np.where(self._floor, FLOOR, np.where(self._observed, NOT_FLOOR, UNKNOWN))
        goal = None
        if self._has_goal():
            goal = self._world_to_map(self._goal_world[None])[0]
        return MapState(labels.astype(np.uint8), self._traversable | self._floor, self._lo.copy(),
                        self.pixel_m, self._pose_map(), goal)

    def _has_goal(self) -> bool:
        return False

    # ------------------------------------------------------------------ frames

    def _world_to_map(self, xy: np.ndarray) -> np.ndarray:
        d = np.asarray(xy, dtype=np.float64) - self._start
        return np.column_stack([-(d @ self._f0), -(d @ self._l0)])

    def _map_to_world(self, mx: np.ndarray, my: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        wx = self._start[0] - mx * self._f0[0] - my * self._l0[0]
        wy = self._start[1] - mx * self._f0[1] - my * self._l0[1]
        return wx, wy

    def _pose_map(self) -> np.ndarray:
        xy = self._world_to_map(self._est[None, :2])[0]
        return np.array([xy[0], xy[1], _wrap(self._est[2] - self._yaw0)])

    def _pose_observation(self) -> np.ndarray:
        pose = self._pose_map()
        pose[:2] = np.clip(pose[:2], -self._reach_m, self._reach_m)
        return pose.astype(np.float32)

    def _build_map_grid(self) -> None:
        """The episode's map grid: the scene's bounds in the map frame plus the sensor's reach."""
        outline = np.asarray(self.scene.outline, dtype=np.float64)
        corners = self._world_to_map(outline)
        margin = self.kinect_spec.max_range_m + 1.0
        lo = np.floor((corners.min(axis=0) - margin) / self.pixel_m).astype(np.int64)
        hi = np.ceil((corners.max(axis=0) + margin) / self.pixel_m).astype(np.int64)
        shape = tuple(int(v) for v in hi - lo)
        self._lo = lo
        self._shape = shape
        ix, iy = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
        mx, my = (ix + lo[0] + 0.5) * self.pixel_m, (iy + lo[1] + 0.5) * self.pixel_m
        self._cell_wx, self._cell_wy = self._map_to_world(mx, my)
        self._gt_free = shapely.contains_xy(self.grid.floor, self._cell_wx, self._cell_wy)
        self._gt_free_count = int(self._gt_free.sum())
        self._gt_observed = np.zeros(shape, dtype=bool)
        self._floor = np.zeros(shape, dtype=bool)
        self._observed = np.zeros(shape, dtype=bool)
        self._outside_cells = 0   # mapped cells off the grid (far outside the scene): false
        # floor the robot is told at the start: free floor within the radius
        near = (mx ** 2 + my ** 2) <= self.start_known_radius_m ** 2
        self._traversable = near & self._gt_free
        # world-grid pixel -> map cell, for rendering
        gx, gy = self.grid.centres()
        cells = self._world_to_map(np.column_stack([gx.ravel(), gy.ravel()]))
        idx = np.floor(cells / self.pixel_m).astype(np.int64) - lo
        inside = np.all((idx >= 0) & (idx < np.array(shape)), axis=1)
        self._render_idx = (idx, inside)

    def _cells_index(self, cells: np.ndarray):
        """Array indices of map cells ``(c, 2)`` and which of them lie on the grid."""
        idx = np.asarray(cells, dtype=np.int64) - self._lo
        inside = np.all((idx >= 0) & (idx < np.array(self._shape)), axis=1)
        return idx, inside

    def _mark_visited(self) -> None:
        centre = np.floor(self._pose_map()[:2] / self.pixel_m).astype(np.int64)
        idx, inside = self._cells_index(centre + self._footprint)
        self._traversable[idx[inside, 0], idx[inside, 1]] = True

    # ------------------------------------------------------------------ sensing and mapping

    def _sense(self) -> None:
        """Render a frame from the true pose and map it with the odometry pose."""
        true_pose = self.sim.sensor_pose()
        normals = None
        source = self._gl if self._gl is not None else self.sim
        if self._gl is not None:
            if "normals" in self._needs:
                depth, normals = self._gl.render_with_normals(true_pose)
            else:
                depth = self._gl.render(true_pose)
        elif "normals" in self._needs:
            depth, normals, _ = self.sim.cast(true_pose, with_normals=True)
        else:
            depth, _, _ = self.sim.cast(true_pose)
        visible = None
        if "projector_visible" in self._needs:
            visible = source.projector_visibility(true_pose, depth)
        if not isinstance(self.noise, NoNoise):
            depth = self.noise.apply(depth, self.np_random, spec=self.kinect_spec, normals=normals,
                                     projector_visible=visible)
        self._depth = depth.astype(np.float32, copy=False)

        self._sensor_poses.append(true_pose)
        if self.iou_every_step:
            self._rasterise_pending_truth()

        self._mark_observed(depth)

        new_true = new_false = 0
        vertices, faces = organized_mesh(depth, self.kinect_spec)
        odometry = self._pose_map()
        try:
            result = map_frame_fast(vertices, faces, odometry[:2], math.degrees(odometry[2]),
                                    self.mapping_params, self.np_random)
        except NoFloorFound:
            self.no_floor_frames += 1
        else:
            idx, inside = self._cells_index(result.cells)
            outside = int((~inside).sum())
            idx = idx[inside]
            new = ~self._floor[idx[:, 0], idx[:, 1]]
            idx = idx[new]
            truth = self._gt_free[idx[:, 0], idx[:, 1]]
            new_true, new_false = int(truth.sum()), int((~truth).sum()) + outside
            self._floor[idx[:, 0], idx[:, 1]] = True
            self._outside_cells += outside
        self._last_new = (new_true, new_false)

    def _map_affine(self) -> tuple[np.ndarray, np.ndarray]:
        """``(M, b)``: world ``xy`` to map ``xy`` is ``M @ xy + b`` (see :meth:`_world_to_map`)."""
        m = -np.vstack([self._f0, self._l0])
        return m, -(m @ self._start)

    def _mark_observed(self, depth: np.ndarray) -> None:
        """Mark the map cells that hold a depth reading (as the odometry pose places them)."""
        flat_depth = depth.reshape(-1)
        index = np.flatnonzero(flat_depth)
        if index.size == 0:
            return
        est_pose = self.sim.sensor_pose(self._est)
        m, b = self._map_affine()
        # camera -> map cells in one affine map, in cell units, applied to the unit-depth ray
        # of every pixel (one small product) and then scaled by each reading's depth (float64:
        # float32 moves a few boundary cells, and the frontier agent's path with them)
        a = (m @ est_pose.camera_to_world()[:2]) / self.pixel_m
        offset = (m @ est_pose.position[:2] + b) / self.pixel_m - self._lo
        along = a @ self._rays_t                                   # (2, H W)
        d = flat_depth.take(index).astype(np.float64)
        cells = np.empty((index.size, 2), dtype=np.int64)
        for k in (0, 1):
            value = along[k].take(index)
            value *= d
            value += offset[k]
            cells[:, k] = np.floor(value, out=value)
        nx, ny = self._shape
        low, high = cells.min(axis=0), cells.max(axis=0)
        if low[0] < 0 or low[1] < 0 or high[0] >= nx or high[1] >= ny:   # off the grid
            inside = (cells[:, 0] >= 0) & (cells[:, 0] < nx) & (cells[:, 1] >= 0) \
                & (cells[:, 1] < ny)
            cells = cells[inside]
        flat = cells[:, 0] * ny
        flat += cells[:, 1]
        self._observed.reshape(-1)[flat] = True

    def _rasterise_pending_truth(self) -> None:
        """The exact observed floor of the frames not yet rasterised, on the map grid."""
        for pose in self._sensor_poses[self._poses_rasterised:]:
            self._rasterise_observed_truth(pose)
        self._poses_rasterised = len(self._sensor_poses)

    def _rasterise_observed_truth(self, pose: Pose) -> None:
        """Mark the map cells whose centre lies in the frame's exact observed floor.

        Only the cells not yet marked, on the free floor and in the footprint's bounding box
        are tested, point by point (:class:`sim.envs.observed_truth.ObservedFloorTest`: the
        cells of :func:`scenes.ground_truth.observed_floor` without building its polygon).
        """
        footprint = self._truth_test.footprint(pose)
        if footprint.is_empty:
            return
        x0, y0, x1, y1 = footprint.bounds
        corners = self._world_to_map(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))
        lo = np.floor(corners.min(axis=0) / self.pixel_m).astype(np.int64) - self._lo
        hi = np.ceil(corners.max(axis=0) / self.pixel_m).astype(np.int64) - self._lo + 1
        lo = np.clip(lo, 0, self._shape)
        hi = np.clip(hi, 0, self._shape)
        window = (slice(lo[0], hi[0]), slice(lo[1], hi[1]))
        observed = self._gt_observed[window]
        todo = np.flatnonzero(self._gt_free[window] & ~observed)
        if todo.size == 0:
            return
        seen = self._truth_test.seen(pose, footprint, self._cell_wx[window].reshape(-1)[todo],
                                     self._cell_wy[window].reshape(-1)[todo])
        rows, cols = np.unravel_index(todo[seen], observed.shape)
        observed[rows, cols] = True

    # ------------------------------------------------------------------ acting

    def _act(self, action) -> dict:
        """Carry out an action; returns what happened."""
        x, y, yaw = self.sim.pose
        stop = False
        if self.action_type == "discrete":
            if not self.action_space.contains(action) and not (
                    isinstance(action, (int, np.integer)) and 0 <= int(action) < 4):
                raise ValueError(f"action must be 0 (stop), 1 (forward), 2 (left) or 3 (right), "
                                 f"got {action!r}")
            action = int(action)
            distance, turn = 0.0, 0.0
            if action == FORWARD:
                distance = self.forward_step_m
            elif action == TURN_LEFT:
                turn = self.turn_rad
            elif action == TURN_RIGHT:
                turn = -self.turn_rad
            else:
                stop = True
            max_time = 2.0 * max(distance / self.robot_params.max_speed_m_s,
                                 abs(turn) / self.robot_params.max_turn_rad_s) + 0.3
            # a straight move, then the turn (one of the two is zero)
            offsets = np.array([distance * math.cos(yaw), distance * math.sin(yaw), turn])
            local = (distance, 0.0, turn)
        else:
            a = np.asarray(action, dtype=np.float64).reshape(-1)
            if a.shape != (2,) or not np.all(np.isfinite(a)):
                raise ValueError(f"action must be a finite (v, omega) pair, got {action!r}")
            a = np.clip(a, -1.0, 1.0)
            v, omega = a[0] * self.max_speed_m_s, a[1] * self.max_turn_rad_s
            t = self.control_period_s
            turn = omega * t
            # exact unicycle arc in the robot's frame
            if abs(turn) > 1e-9:
                fx, fy = v / omega * math.sin(turn), v / omega * (1 - math.cos(turn))
            else:
                fx, fy = v * t, 0.0
            c, s = math.cos(yaw), math.sin(yaw)
            offsets = np.array([c * fx - s * fy, s * fx + c * fy, turn])
            local = (fx, fy, turn)
            max_time = 2.0 * t + 0.3
            distance = math.hypot(fx, fy)
        result = {"collided": False, "refused": False, "stop": stop, "distance_m": 0.0}
        if stop or (distance == 0 and offsets[2] == 0):
            return result
        if self.mapped_floor_only and distance > 0 and not self._path_allowed(local):
            self.refused_moves += 1
            result["refused"] = True
            return result
        target = np.array([x, y, yaw]) + offsets
        motion = self.sim.move_to(target, max_time_s=max_time)
        new = motion.pose
        travelled = float(math.hypot(new[0] - x, new[1] - y))
        self.path_length_m += travelled
        self.collisions += int(motion.collided)
        self._update_odometry(np.array([x, y, yaw]), new)
        self._trail.append(new[:2].copy())
        self._mark_visited()
        result.update(collided=motion.collided, distance_m=travelled)
        return result

    def _path_allowed(self, local) -> bool:
        """Whether a move to ``local`` (robot frame) stays on traversable cells.

        The centre's straight path (sampled every half cell) and the robot's footprint at the
        end must lie on traversable cells, as the odometry pose places them.
        """
        fx, fy, _ = local
        length = math.hypot(fx, fy)
        n = max(2, math.ceil(length / (self.pixel_m / 2)) + 1)
        t = np.linspace(0.0, 1.0, n)[1:]
        x, y, yaw = self._est
        c, s = math.cos(yaw), math.sin(yaw)
        world = np.column_stack([x + t * (c * fx - s * fy), y + t * (s * fx + c * fy)])
        cells = np.floor(self._world_to_map(world) / self.pixel_m).astype(np.int64)
        cells = np.vstack([cells, cells[-1] + self._footprint])
        idx, inside = self._cells_index(cells)
        if not inside.all():
            return False
        ok = self._traversable[idx[:, 0], idx[:, 1]] | self._floor[idx[:, 0], idx[:, 1]]
        return bool(ok.all())

    def _update_odometry(self, before: np.ndarray, after: np.ndarray) -> None:
        noise = self.odometry_noise
        if noise.is_zero:
            self._est = after.copy()
            return
        c, s = math.cos(before[2]), math.sin(before[2])
        d = after[:2] - before[:2]
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
        dtheta = after[2] - before[2]
        dist = float(np.hypot(*local))
        rng = self.np_random
        local = local + rng.normal(0.0, 1.0, 2) * noise.translation_per_m * dist
        dtheta = dtheta + rng.normal() * (noise.rotation_per_rad * abs(dtheta)
                                          + noise.rotation_per_m * dist)
        ce, se = math.cos(self._est[2]), math.sin(self._est[2])
        self._est = self._est + np.array([ce * local[0] - se * local[1],
                                          se * local[0] + ce * local[1], dtheta])

    # ------------------------------------------------------------------ observation and info

    def _observation(self) -> dict:
        depth, crop = self._depth, self._egocentric_map()
        if self.depth_dtype == "uint8":
            scale = 255.0 / self.kinect_spec.max_range_m
            depth = np.minimum(np.rint(depth * scale), 255).astype(np.uint8)
        if self.channel_axis:
            depth, crop = depth[None], crop[None]
        obs = {"depth": depth, "map": crop, "pose": self._pose_observation()}
        if self.last_move_observation:
            obs["last_move"] = self._last_move.copy()
        obs.update(self._extra_observation())
        return obs

    def _egocentric_map(self) -> np.ndarray:
        x, y, yaw = self._est
        m, b = self._map_affine()
        # the crop's sample points, world (robot + ahead f + left l), taken to map cells
        ahead = (m @ np.array([math.cos(yaw), math.sin(yaw)])) / self.pixel_m
        left = (m @ np.array([-math.sin(yaw), math.cos(yaw)])) / self.pixel_m
        origin = (m @ np.array([x, y]) + b) / self.pixel_m - self._lo
        ci = np.floor(origin[0] + self._crop_ahead * ahead[0]
                      + self._crop_left * left[0]).astype(np.int64).ravel()
        cj = np.floor(origin[1] + self._crop_ahead * ahead[1]
                      + self._crop_left * left[1]).astype(np.int64).ravel()
        nx, ny = self._shape
        inside = (ci >= 0) & (ci < nx) & (cj >= 0) & (cj < ny)
        flat = ci[inside] * ny + cj[inside]
        out = np.zeros(ci.shape, dtype=np.uint8)
        out[inside] = np.where(self._floor.reshape(-1)[flat], FLOOR,
                               np.where(self._observed.reshape(-1)[flat], NOT_FLOOR, UNKNOWN))
        return out.reshape(self.map_size, self.map_size)

    def _info(self) -> dict:
        p2 = self.pixel_m ** 2
        n_floor = int(np.count_nonzero(self._floor))
        n_true = int(np.count_nonzero(self._floor & self._gt_free))
        info = {
            "steps": self.steps,
            "collisions": self.collisions,
            "refused_moves": self.refused_moves,
            "path_length_m": self.path_length_m,
            "mapped_floor_m2": n_floor * p2,
            "false_floor_m2": (n_floor - n_true + self._outside_cells) * p2,
            "coverage": n_true / self._gt_free_count if self._gt_free_count else 0.0,
            "no_floor_frames": self.no_floor_frames,
        }
        if self.iou_every_step:
            info["iou"] = self.episode_iou()
        info.update(self._task_info())
        return info

    # ------------------------------------------------------------------ rendering

    def _render_top_down(self) -> np.ndarray:
        g = self.grid
        image = np.where(g.free, 205, 60).astype(np.uint8)
        rgb = np.repeat(image[..., None], 3, axis=2).reshape(-1, 3)
        idx, inside = self._render_idx
        i, j = idx[inside, 0], idx[inside, 1]
        mapped = np.zeros(len(rgb), dtype=bool)
        mapped[inside] = self._floor[i, j]
        free = g.free.reshape(-1)
        rgb[mapped & free] = (90, 185, 90)
        rgb[mapped & ~free] = (220, 50, 50)
        rgb = rgb.reshape(*g.shape, 3)
        xs, ys = g.centres()

        def disc(centre, radius, colour):
            mask = (xs - centre[0]) ** 2 + (ys - centre[1]) ** 2 <= radius ** 2
            rgb[mask] = colour

        trail = np.asarray(self._trail)
        for point in trail:
            rgb[g.cell_of(point)] = (40, 90, 200)
        if self._has_goal():
            disc(self._goal_world, max(0.12, g.cell_m), (255, 150, 0))
        x, y, yaw = self.sim.pose
        disc((x, y), self.robot_params.radius_m, (40, 70, 210))
        for t in np.linspace(0.0, self.robot_params.radius_m * 1.6, 12):
            rgb[g.cell_of((x + t * math.cos(yaw), y + t * math.sin(yaw)))] = (250, 250, 250)
        # rows: y descending (north up); columns: x
        out = np.ascontiguousarray(np.transpose(rgb, (1, 0, 2))[::-1])
        scale = max(1, math.ceil(256 / max(out.shape[:2])))
        return np.repeat(np.repeat(out, scale, axis=0), scale, axis=1)


class MappedFloorNavEnv(MappedFloorEnv):
    """``floorbench/MappedFloorNav-v1``: reach a point goal on the floor the robot maps.

    Reward per step, each term in ``info`` (defaults in brackets):

    - ``reward_progress``: the decrease of the geodesic distance to the goal, metres, on the
      free floor eroded by the robot's radius (weight 1);
    - ``reward_slack``: ``slack`` every step (-0.01);
    - ``reward_success``: ``success_bonus`` when the robot stops within
      ``success_distance_m`` of the goal (+2.5, 0.3 m);
    - ``reward_failed_stop``: ``-failed_stop_penalty`` when it stops anywhere else, which ends
      the episode as a failure (-2.5; v0: 0);
    - ``reward_collision``: ``-collision_penalty`` on a step a contact stopped (-0.1);
    - ``reward_refused``: ``-refused_penalty`` on a refused move (-0.05; v0: 0).

    The episode terminates on ``stop`` (discrete) or, with continuous actions, as soon as the
    robot is within ``success_distance_m``.

    ``info`` adds ``success``, ``spl`` (``success * l / max(p, l)``, ``l`` the start's geodesic
    distance, ``p`` the path travelled; Anderson et al. 2018), ``distance_to_goal_m`` (geodesic)
    and ``episode_geodesic_m``. Other parameters: :class:`MappedFloorEnv`.
    """

    def __init__(self, scene="office", *, success_distance_m: float = 0.3,
                 success_bonus: float = 2.5, slack: float = -0.01, **kwargs):
        super().__init__(scene, **kwargs)
        if not (math.isfinite(success_distance_m) and success_distance_m > 0):
            raise ValueError(f"success_distance_m must be > 0, got {success_distance_m!r}")
        self.success_distance_m = float(success_distance_m)
        self.success_bonus, self.slack = float(success_bonus), float(slack)

    def _has_goal(self) -> bool:
        return True

    def _extra_observation_spaces(self) -> dict:
        return {"pointgoal": spaces.Box(np.array([0.0, -math.pi], dtype=np.float32),
                                        np.array([2 * self._reach_m, math.pi],
                                                 dtype=np.float32),
                                        dtype=np.float32)}

    def _extra_observation(self) -> dict:
        x, y, yaw = self._est
        d = self._goal_world - np.array([x, y])
        angle = _wrap(math.atan2(d[1], d[0]) - yaw)
        angle = min(max(angle, -math.pi), math.pi)
        distance = min(math.hypot(*d), 2 * self._reach_m)
        return {"pointgoal": np.array([distance, angle], dtype=np.float32)}

    def _euclidean_to_goal(self) -> float:
        return float(np.hypot(*(self._goal_world - self.sim.pose[:2])))

    def _task_reward(self, action, moved: dict) -> tuple[dict, bool]:
        geodesic = self.grid.lookup(self._goal_field, self.sim.pose[:2])
        progress = self._geodesic - geodesic
        self._geodesic = geodesic
        near = self._euclidean_to_goal() <= self.success_distance_m
        terminated = moved["stop"] or (self.action_type == "continuous" and near)
        self.success = bool(terminated and near)
        terms = {"reward_progress": float(progress) if math.isfinite(progress) else 0.0,
                 "reward_slack": self.slack,
                 "reward_success": self.success_bonus if self.success else 0.0,
                 "reward_failed_stop": (-self.failed_stop_penalty
                                        if moved["stop"] and not self.success else 0.0),
                 "reward_collision": -self.collision_penalty if moved["collided"] else 0.0,
                 "reward_refused": -self.refused_penalty if moved["refused"] else 0.0}
        return terms, terminated

    def _task_info(self) -> dict:
        l_ = self.episode.geodesic_m
        spl = l_ / max(self.path_length_m, l_) if self.success else 0.0
        return {"success": self.success, "spl": float(spl),
                "distance_to_goal_m": float(self._geodesic),
                "episode_geodesic_m": float(l_)}


class MappedFloorExploreEnv(MappedFloorEnv):
    """``floorbench/MappedFloorExplore-v1``: map as much of the free floor as possible.

    Reward per step, each term in ``info`` (defaults in brackets): ``reward_new_floor`` (the
    true floor newly mapped this step, m^2, weight 1) + ``reward_false_floor``
    (``-false_floor_penalty`` times the false floor newly mapped, m^2; 2) +
    ``reward_failed_stop`` (``-failed_stop_penalty`` on a ``stop`` before the coverage reached
    ``coverage_goal``; -2.5, v0: 0) + ``reward_collision`` (-0.1) + ``reward_refused``
    (-0.05, v0: 0). ``stop`` terminates the episode (the agent declares the room explored).
    ``info["success"]``: coverage reached ``coverage_goal``. The
    episode's goal is not used (``info["spl"]`` is absent). Other parameters:
    :class:`MappedFloorEnv`.
    """

    def __init__(self, scene="office", *, false_floor_penalty: float = 2.0,
                 coverage_goal: float = 0.8, **kwargs):
        super().__init__(scene, **kwargs)
        if not (math.isfinite(false_floor_penalty) and false_floor_penalty >= 0):
            raise ValueError(f"false_floor_penalty must be >= 0, got {false_floor_penalty!r}")
        if not 0 < coverage_goal <= 1:
            raise ValueError(f"coverage_goal must be in (0, 1], got {coverage_goal!r}")
        self.false_floor_penalty, self.coverage_goal = float(false_floor_penalty), \
            float(coverage_goal)

    def _task_reward(self, action, moved: dict) -> tuple[dict, bool]:
        new_true, new_false = self._last_new
        p2 = self.pixel_m ** 2
        covered = self._coverage() >= self.coverage_goal
        terms = {"reward_new_floor": new_true * p2,
                 "reward_false_floor": -self.false_floor_penalty * new_false * p2,
                 "reward_failed_stop": (-self.failed_stop_penalty
                                        if moved["stop"] and not covered else 0.0),
                 "reward_collision": -self.collision_penalty if moved["collided"] else 0.0,
                 "reward_refused": -self.refused_penalty if moved["refused"] else 0.0}
        return terms, bool(moved["stop"])

    def _coverage(self) -> float:
        n_true = int(np.count_nonzero(self._floor & self._gt_free))
        return n_true / self._gt_free_count if self._gt_free_count else 0.0

    def _task_info(self) -> dict:
        return {"success": bool(self._coverage() >= self.coverage_goal)}
