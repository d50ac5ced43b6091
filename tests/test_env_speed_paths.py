"""The environment's cheaper paths give what the reference code gives (issue 20).

- :class:`sim.envs.raycast.PrimitiveRayCaster` against ``mujoco.mj_multiRay``
  (:class:`sim.render.RayCaster`) on poses of scenes with boxes, cylinders and walls;
- :class:`sim.envs.observed_truth.ObservedFloorTest`, as the env's ground-truth observed cells,
  against ``shapely.contains_xy`` of :func:`scenes.ground_truth.observed_floor` per frame.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import shapely

from kinect_model.spec import KINECT_V1
from scenes.builtin import get_scene
from scenes.ground_truth import observed_floor
from scenes.model import Pose
from sim.envs.mapped_floor import FORWARD, TURN_LEFT, TURN_RIGHT, MappedFloorNavEnv
from sim.envs.raycast import primitive_caster_for
from sim.envs.robot import RobotSim
from sim.render import RayCaster


def _poses(scene, n, seed):
    """Sensor poses on the scene's free floor: random position, heading and tilt."""
    from scenes.ground_truth import free_floor

    floor = free_floor(scene)
    x0, y0, x1, y1 = floor.bounds
    rng = np.random.default_rng(seed)
    poses = []
    while len(poses) < n:
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        if not shapely.contains_xy(floor, x, y):
            continue
        poses.append(Pose(float(x), float(y), float(rng.uniform(-180, 180)),
                          float(rng.uniform(0.3, 1.2)), float(rng.uniform(-27, 27))))
    return poses


@pytest.mark.parametrize("scene_name", ["office", "classroom", "two_rooms", "corridor"])
def test_primitive_caster_gives_mj_multirays_depth(scene_name):
    spec = KINECT_V1.with_resolution(80, 60)
    sim = RobotSim(get_scene(scene_name), spec)
    caster = primitive_caster_for(sim.model, sim.data, spec, exclude_body=sim.body_id)
    assert caster is not None
    reference = RayCaster(sim.model, sim.data, spec, exclude_body=sim.body_id)
    readings = 0
    for pose in _poses(sim.scene, 12, seed=len(scene_name)):
        want, _, want_geom = reference.cast(pose)
        got, normals, got_geom = caster.cast(pose)
        assert normals is None and got.dtype == np.float32 and got.shape == (60, 80)
        np.testing.assert_array_equal(got > 0, want > 0)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
        both = want > 0
        # the same geom, except where two touch (the L-desk's parts, a box on the floor)
        assert np.count_nonzero(got_geom[both] != want_geom[both]) <= 0.01 * both.sum()
        readings += int(both.sum())
    assert readings > 12 * 80 * 60 * 0.3


def test_primitive_caster_declines_a_mesh_world_and_robot_sim_falls_back():
    spec = KINECT_V1.with_resolution(40, 30)
    sim = RobotSim(get_scene("l_room"), spec)      # a triangular prism (mesh geom)
    assert int(mujoco.mjtGeom.mjGEOM_MESH) in set(sim.model.geom_type.tolist())
    assert primitive_caster_for(sim.model, sim.data, spec, exclude_body=sim.body_id) is None
    assert sim._primitive_caster is None
    depth, _, _ = sim.cast(sim.sensor_pose())
    reference = RayCaster(sim.model, sim.data, spec, exclude_body=sim.body_id)
    np.testing.assert_array_equal(depth, reference.cast(sim.sensor_pose())[0])


def test_primitive_caster_skips_the_robot_and_sees_the_floor_below():
    spec = KINECT_V1.with_resolution(40, 30)
    sim = RobotSim(get_scene("classroom"), spec)
    sim.set_pose(1.2, 0.88, 0.0)
    pose = Pose(1.2, 0.88, 0.0, 0.64, -27.0)       # looking down past its own body
    depth, _, geomid = sim._primitive_caster.cast(pose)
    assert not np.any(geomid == sim.geom_id)
    # the bottom row looks 48.5 deg down from 0.64 m: the floor at 0.64 / sin(48.5 deg) along
    # the centre ray, i.e. a depth of 0.64 cos(21.5 deg) / sin(48.5 deg) on the optical axis
    centre = depth[-1, 20]
    vfov = math.radians(KINECT_V1.vfov_deg) * (29 / 30)   # pixel centres, not the edge
    half = vfov / 2
    expected = 0.64 / math.sin(math.radians(27.0) + half) * math.cos(half)
    assert centre == pytest.approx(expected, rel=0.02)
    assert np.all(geomid[-1] == sim.floor_id)


def _reference_observed(env, poses):
    seen = np.zeros(env._shape, dtype=bool)
    for pose in poses:
        floor = observed_floor(env.scene, pose, env.kinect_spec)
        if not floor.is_empty:
            seen |= shapely.contains_xy(floor, env._cell_wx, env._cell_wy)
    return seen


@pytest.mark.parametrize("scene_name", ["office", "classroom"])
def test_observed_cells_are_observed_floors_cells(scene_name):
    env = MappedFloorNavEnv(scene_name, resolution=(40, 30))
    actions = [FORWARD, TURN_LEFT, FORWARD, TURN_LEFT, TURN_LEFT, FORWARD, TURN_RIGHT] * 4
    for episode in range(3):
        env.reset(seed=episode, options={"episode": episode})
        for action in actions:
            env.step(action)
        iou = env.episode_iou()
        want = _reference_observed(env, env._sensor_poses)
        assert want.sum() > 200
        np.testing.assert_array_equal(env._gt_observed, want)
        inter = np.count_nonzero(env._floor & want)
        union = np.count_nonzero(env._floor | want)
        assert iou == inter / union


def test_observed_cells_under_an_overhang_and_behind_a_pillar():
    """Random poses (heights 0.3-1.2 m, any tilt) in the office: its desk tops are above some
    sensors and below others, and the pillar is taller than all."""
    env = MappedFloorNavEnv("office", resolution=(40, 30))
    env.reset(seed=0, options={"episode": 0})
    poses = _poses(env.scene, 25, seed=3)
    for pose in poses:
        env._rasterise_observed_truth(pose)
    np.testing.assert_array_equal(env._gt_observed, _reference_observed(env, poses))


def test_observed_cells_are_the_cells_of_every_reading():
    """``_observed`` (the map observation's NOT_FLOOR source) holds exactly the cells of every
    frame's readings: camera point -> world by the odometry pose -> map frame -> cell."""
    env = MappedFloorNavEnv("office", resolution=(40, 30))
    env.reset(seed=1, options={"episode": 1})
    p = env.pixel_m
    want = np.zeros(env._shape, dtype=bool)

    def add_frame():
        depth = env._depth.astype(np.float64)
        valid = depth > 0
        points = env.kinect_spec.pixel_rays()[valid] * depth[valid][:, None]   # camera
        pose = env.sim.sensor_pose(env._est)
        world = points @ pose.camera_to_world().T + pose.position
        cells = np.floor(env._world_to_map(world[:, :2]) / p).astype(np.int64) - env._lo
        want[cells[:, 0], cells[:, 1]] = True

    add_frame()
    for action in [FORWARD, TURN_LEFT, FORWARD, FORWARD, TURN_RIGHT, TURN_RIGHT, FORWARD]:
        env.step(action)
        add_frame()
    assert want.sum() > 100
    np.testing.assert_array_equal(env._observed, want)
