"""The mapped-floor gymnasium environments: API conformance, determinism, motion, rewards."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import shapely
from gymnasium.utils.env_checker import check_env

from kinect_model.errors import SceneError
from scenes.builtin import get_scene
from sim.envs import ENV_IDS, EXPLORE_ID, NAV_ID, NAV_ID_V0, register_envs
from sim.envs.episodes import Episode, episodes_path, load_episodes, sample_episode
from sim.envs.floor_grid import WorldGrid
from sim.envs.mapped_floor import (
    FLOOR,
    FORWARD,
    NOT_FLOOR,
    STOP,
    TURN_LEFT,
    TURN_RIGHT,
    MappedFloorExploreEnv,
    MappedFloorNavEnv,
    POSE_BOUND_M,
    V0_KWARGS,
    OdometryNoise,
)

register_envs()

# classroom-v1: 5.1 x 5.0 m; (1.2, 0.88) facing +x is the thesis's first pose, open floor ahead
OPEN = Episode((1.2, 0.88, 0.0), (3.2, 0.88), 2.0)


@pytest.fixture(scope="module")
def nav():
    return MappedFloorNavEnv("classroom", render_mode="rgb_array")


def _make(env_id, **kwargs):
    """``gym.make``; a v0 id warns that v1 exists (Gymnasium's out-of-date deprecation)."""
    if env_id.endswith("-v0"):
        with pytest.warns(DeprecationWarning, match="out of date"):
            return gym.make(env_id, **kwargs)
    return gym.make(env_id, **kwargs)


def test_register_is_idempotent_and_ids_make_envs():
    register_envs()
    register_envs()
    assert ENV_IDS == ("floorbench/MappedFloorNav-v1", "floorbench/MappedFloorExplore-v1",
                       "floorbench/MappedFloorNav-v0", "floorbench/MappedFloorExplore-v0")
    for env_id in ENV_IDS:
        assert env_id in gym.registry
        env = _make(env_id, scene="classroom")
        assert env.spec.max_episode_steps == 500
        env.close()
    # the registry's v0 options (written out in sim.envs so registering imports no MuJoCo)
    assert gym.registry[NAV_ID_V0].kwargs == V0_KWARGS
    assert gym.registry[NAV_ID].kwargs == {}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_passes_with_render(env_id):
    env = _make(env_id, scene="office", render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


@pytest.mark.parametrize("env_id", [NAV_ID, EXPLORE_ID])
def test_stable_baselines3_check_env_passes(env_id):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id, scene="classroom", resolution=(80, 60))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_checker.check_env(env.unwrapped, warn=True)
    # only its advice on images that are not uint8 in [0, 255] (use normalize_images=False)
    assert all("is an image" in str(w.message) for w in caught), [str(w.message) for w in caught]
    env.close()


def test_image_observations_have_a_channel_axis():
    env = MappedFloorNavEnv("classroom", resolution=(80, 60))
    obs, _ = env.reset(seed=0, options={"episode": OPEN})
    assert obs["depth"].shape == (1, 60, 80) and obs["depth"].dtype == np.float32
    assert obs["map"].shape == (1, 64, 64) and obs["map"].dtype == np.uint8
    assert env.observation_space["depth"].shape == (1, 60, 80)
    np.testing.assert_array_equal(obs["last_move"], [0, 0])
    as_uint8 = MappedFloorNavEnv("classroom", resolution=(80, 60), depth_dtype="uint8")
    obs8, _ = as_uint8.reset(seed=0, options={"episode": OPEN})
    assert obs8["depth"].dtype == np.uint8 and as_uint8.observation_space["depth"].high.max() == 255
    # steps of max_range / 255 = 3.5 / 255 m (the Kinect v1 card), rounded; 0 stays 0
    expected = np.rint(obs["depth"].astype(np.float64) * (255 / 3.5)).astype(np.uint8)
    np.testing.assert_array_equal(obs8["depth"], expected)
    assert np.count_nonzero(obs8["depth"]) == np.count_nonzero(obs["depth"])
    old = MappedFloorNavEnv("classroom", resolution=(80, 60), **V0_KWARGS)
    obs0, _ = old.reset(seed=0, options={"episode": OPEN})
    assert obs0["depth"].shape == (60, 80) and obs0["map"].shape == (64, 64)
    assert "last_move" not in obs0
    np.testing.assert_array_equal(obs0["depth"], obs["depth"][0])


def test_spaces_are_equal_across_scenes_in_v1_only():
    office = MappedFloorNavEnv("office", resolution=(80, 60))
    classroom = MappedFloorNavEnv("classroom", resolution=(80, 60))
    assert office.observation_space == classroom.observation_space
    np.testing.assert_array_equal(office.observation_space["pose"].high,
                                  np.float32([POSE_BOUND_M, POSE_BOUND_M, math.pi]))
    assert office.observation_space["pointgoal"].high[0] == 2 * POSE_BOUND_M
    assert (MappedFloorNavEnv("office", resolution=(80, 60), **V0_KWARGS).observation_space
            != MappedFloorNavEnv("classroom", resolution=(80, 60),
                                 **V0_KWARGS).observation_space)
    # so a vector env may mix the scenes
    envs = gym.vector.SyncVectorEnv([lambda: MappedFloorNavEnv("office", resolution=(80, 60)),
                                     lambda: MappedFloorNavEnv("classroom",
                                                               resolution=(80, 60))])
    obs, _ = envs.reset(seed=[0, 1])
    assert obs["depth"].shape == (2, 1, 60, 80)
    envs.close()


def test_make_without_importing_sim_in_a_fresh_interpreter():
    code = ("import sys, gymnasium as gym\n"
            "env = gym.make('sim:floorbench/MappedFloorNav-v1', scene='classroom', "
            "resolution=(80, 60))\n"
            "obs, _ = env.reset(seed=0)\n"
            "print(obs['depth'].shape, 'sim' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip() == "(1, 60, 80) True"


def _rollout(env_id, seed, n=50, **kwargs):
    env = gym.make(env_id, scene="classroom", noise="gaussian",
                   odometry_noise=OdometryNoise(0.02, 0.02, 0.01), **kwargs)
    obs, _ = env.reset(seed=seed)
    actions = np.random.default_rng(99).choice([FORWARD, TURN_LEFT, TURN_RIGHT], size=n)
    trace = [obs]
    rewards = []
    for a in actions:
        obs, reward, terminated, _truncated, info = env.step(int(a))
        trace.append(obs)
        rewards.append((reward, info["coverage"], info["collisions"]))
        assert not terminated
    env.close()
    return trace, rewards


@pytest.mark.parametrize("env_id", [NAV_ID, EXPLORE_ID])
def test_same_seed_same_50_step_rollout(env_id):
    trace_a, rewards_a = _rollout(env_id, 7)
    trace_b, rewards_b = _rollout(env_id, 7)
    assert rewards_a == rewards_b
    for a, b in zip(trace_a, trace_b):
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
    trace_c, _ = _rollout(env_id, 8, n=1)
    assert not np.array_equal(trace_a[0]["depth"], trace_c[0]["depth"])


def test_make_vec_async_two_envs():
    envs = gym.make_vec(NAV_ID, num_envs=2, vectorization_mode="async", scene="classroom")
    try:
        obs, infos = envs.reset(seed=[1, 2])
        assert obs["depth"].shape == (2, 1, 120, 160)
        assert obs["map"].dtype == np.uint8
        obs, rewards, _terminated, _truncated, infos = envs.step(np.array([FORWARD, TURN_LEFT]))
        assert rewards.shape == (2,)
        assert infos["coverage"].shape == (2,)
    finally:
        envs.close()


def test_forward_and_turn_are_exact_and_pose_is_odometry(nav):
    obs, _info = nav.reset(seed=0, options={"episode": OPEN})
    np.testing.assert_array_equal(obs["pose"], [0.0, 0.0, 0.0])
    obs, *_ = nav.step(FORWARD)
    np.testing.assert_allclose(nav.sim.pose, [1.45, 0.88, 0.0], atol=1e-12)
    # the map frame's forward is -x (thesis 2.5)
    np.testing.assert_allclose(obs["pose"], [-0.25, 0.0, 0.0], atol=1e-6)
    obs, *_ = nav.step(TURN_LEFT)
    assert nav.sim.pose[2] == pytest.approx(math.radians(10.0), abs=1e-12)
    assert obs["pose"][2] == pytest.approx(math.radians(10.0), abs=1e-6)
    nav.step(TURN_RIGHT)
    assert nav.sim.pose[2] == pytest.approx(0.0, abs=1e-12)


def test_pointgoal_is_distance_and_angle_from_heading(nav):
    obs, _ = nav.reset(seed=0, options={"episode": OPEN})
    np.testing.assert_allclose(obs["pointgoal"], [2.0, 0.0], atol=1e-6)
    left = Episode((1.2, 0.88, -90.0), (3.2, 0.88), 2.0)     # goal on the robot's left
    obs, _ = nav.reset(seed=0, options={"episode": left})
    np.testing.assert_allclose(obs["pointgoal"], [2.0, math.pi / 2], atol=1e-6)


def test_wall_stops_robot_and_counts_a_collision():
    env = MappedFloorNavEnv("classroom", mapped_floor_only=False, collision_penalty=0.5)
    # 0.6 m from the wall x = 0, facing it: the second step (to 0.1 m) hits it
    env.reset(seed=0, options={"episode": Episode((0.6, 2.5, 180.0), (3.0, 2.5), 2.4)})
    _, _, _, _, info = env.step(FORWARD)
    assert not info["collided"] and env.sim.pose[0] == pytest.approx(0.35, abs=1e-12)
    _, _reward, _, _, info = env.step(FORWARD)
    assert info["collided"] and info["collisions"] >= 1
    assert info["reward_collision"] == -0.5
    # the disc (radius 0.175) rests against the wall's face
    assert env.sim.pose[0] == pytest.approx(0.175, abs=0.005)


def test_mapped_floor_only_refuses_moves_onto_unknown():
    # told nothing at the start, the robot's first step lies in the sensor's blind zone
    env = MappedFloorNavEnv("classroom", start_known_radius_m=0.0)
    env.reset(seed=0, options={"episode": OPEN})
    _, _, _, _, info = env.step(FORWARD)
    assert info["refused"] and info["refused_moves"] == 1
    np.testing.assert_array_equal(env.sim.pose, [1.2, 0.88, 0.0])
    free = MappedFloorNavEnv("classroom", start_known_radius_m=0.0, mapped_floor_only=False)
    free.reset(seed=0, options={"episode": OPEN})
    _, _, _, _, info = free.step(FORWARD)
    assert not info["refused"] and free.sim.pose[0] == pytest.approx(1.45)


def test_first_frame_maps_true_floor_in_the_map_frame(nav):
    obs, info = nav.reset(seed=0, options={"episode": OPEN})
    # nearly every mapped cell is on the free floor (the frames agree), and the map crop shows
    # floor ahead of the robot (rows above the centre) and nothing behind it
    assert info["mapped_floor_m2"] > 2.0
    assert info["false_floor_m2"] < 0.05 * info["mapped_floor_m2"]
    assert "iou" not in info and nav.episode_iou() > 0.5
    crop = obs["map"][0]
    assert (crop[:20] == FLOOR).sum() > 200
    assert (crop[40:] == FLOOR).sum() == 0
    assert set(np.unique(crop)) <= {0, FLOOR, NOT_FLOOR}


def test_nav_rewards_spl_and_success_on_a_straight_run():
    env = MappedFloorNavEnv("classroom", success_bonus=2.5, slack=-0.01)
    env.reset(seed=0, options={"episode": Episode((1.2, 0.88, 0.0), (2.2, 0.88), 1.0)})
    progress = 0.0
    start_geodesic = env._geodesic
    for _ in range(4):
        _, _, terminated, _, info = env.step(FORWARD)
        progress += info["reward_progress"]
        assert info["reward_slack"] == -0.01 and not terminated
    assert progress == pytest.approx(start_geodesic - info["distance_to_goal_m"])
    _, _reward, terminated, _, info = env.step(STOP)
    assert terminated and info["success"] and info["reward_success"] == 2.5
    assert info["path_length_m"] == pytest.approx(1.0)
    assert info["spl"] == pytest.approx(min(1.0, 1.0 / 1.0))
    # stopping far from the goal is a failure with SPL 0
    env.reset(seed=0, options={"episode": OPEN})
    _, _, terminated, _, info = env.step(STOP)
    assert terminated and not info["success"] and info["spl"] == 0.0


def test_explore_reward_is_newly_mapped_true_floor():
    env = MappedFloorExploreEnv("classroom", false_floor_penalty=2.0)
    _, info0 = env.reset(seed=0, options={"episode": OPEN})
    total_new = total_false = 0.0
    for a in [FORWARD, FORWARD, TURN_LEFT, TURN_LEFT, FORWARD, TURN_RIGHT]:
        _, reward, _, _, info = env.step(a)
        total_new += info["reward_new_floor"]
        total_false += info["reward_false_floor"]
        terms = [k for k in info if k.startswith("reward_")]
        assert sorted(terms) == ["reward_collision", "reward_failed_stop", "reward_false_floor",
                                 "reward_new_floor", "reward_refused"]
        assert reward == pytest.approx(sum(info[k] for k in terms))
    true_gain = (info["mapped_floor_m2"] - info["false_floor_m2"]) \
        - (info0["mapped_floor_m2"] - info0["false_floor_m2"])
    assert total_new == pytest.approx(true_gain)
    assert total_false == pytest.approx(-2.0 * (info["false_floor_m2"] - info0["false_floor_m2"]))
    assert info["coverage"] > info0["coverage"]


def test_continuous_action_moves_by_v_times_period():
    env = MappedFloorNavEnv("classroom", action_type="continuous", max_speed_m_s=0.5,
                            control_period_s=0.5)
    assert isinstance(env.action_space, gym.spaces.Box)
    env.reset(seed=0, options={"episode": OPEN})
    env.step(np.array([1.0, 0.0], dtype=np.float32))
    np.testing.assert_allclose(env.sim.pose, [1.45, 0.88, 0.0], atol=1e-9)
    env.step(np.array([0.0, 0.5], dtype=np.float32))           # 0.5 rad/s for 0.5 s
    assert env.sim.pose[2] == pytest.approx(0.25, abs=1e-9)


def test_render_is_a_top_down_rgb_image(nav):
    nav.reset(seed=0, options={"episode": OPEN})
    image = nav.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    assert image.shape[0] >= 256
    # the robot (blue) and the goal (orange) are drawn
    assert np.any(np.all(image == (40, 70, 210), axis=-1))
    assert np.any(np.all(image == (255, 150, 0), axis=-1))


def test_fixed_episodes_are_navigable_and_in_range():
    for name in ("office-v1", "classroom-v1"):
        episodes = load_episodes(episodes_path(name), scene_name=name)
        assert len(episodes) == 20
        grid = WorldGrid(get_scene(name))
        for e in episodes[:5]:
            assert grid.navigable[grid.cell_of(e.start)]
            field = grid.geodesic_field(e.start)
            assert grid.lookup(field, e.goal) == pytest.approx(e.geodesic_m)
            assert 1.0 <= e.geodesic_m <= 6.0


def test_sampled_episode_depends_on_seed_only():
    grid = WorldGrid(get_scene("classroom"))
    a, b = sample_episode(grid, 5), sample_episode(grid, 5)
    assert a == b
    assert 1.0 <= a.geodesic_m <= 6.0
    with pytest.raises(SceneError, match="no start with a goal"):
        sample_episode(grid, 0, min_geodesic_m=50.0, max_geodesic_m=60.0, max_tries=3)


def test_bad_episode_file_names_the_field(tmp_path):
    path = tmp_path / "x.json"
    path.write_text(json.dumps({"format": "floorbench-episodes", "version": 1,
                                "scene": "classroom-v1", "episodes": [{"start": [1, 2]}]}))
    with pytest.raises(SceneError, match=r"episodes\[0\]"):
        load_episodes(path)
    with pytest.raises(SceneError, match="scene must be 'office-v1'"):
        load_episodes(path, scene_name="office-v1")


@pytest.mark.parametrize("kwargs, match", [
    ({"action_type": "joystick"}, "action_type"),
    ({"forward_step_m": 0.0}, "forward_step_m"),
    ({"geodesic_range_m": (3.0, 1.0)}, "geodesic_range_m"),
    ({"render_mode": "human"}, "render_mode"),
    ({"noise": "bogus"}, "name must be one of"),
    ({"depth_dtype": "float16"}, "depth_dtype"),
    ({"renderer": "vulkan"}, "renderer"),
    ({"refused_penalty": -1.0}, "refused_penalty"),
    ({"pose_bound_m": 0.0}, "pose_bound_m"),
])
def test_bad_parameters_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MappedFloorNavEnv("classroom", **kwargs)


def test_bad_episode_option_and_step_before_reset():
    env = MappedFloorNavEnv("classroom")
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        env.step(FORWARD)
    with pytest.raises(ValueError, match="options\\['episode'\\]"):
        env.reset(options={"episode": 99})


def test_nav_reward_terms_on_a_scripted_episode():
    """Each term's default weight, on moves whose outcome is known."""
    # told nothing at the start: the first forward lies in the blind zone and is refused
    env = MappedFloorNavEnv("classroom", resolution=(80, 60), start_known_radius_m=0.0)
    env.reset(seed=0, options={"episode": OPEN})
    obs, reward, terminated, _, info = env.step(FORWARD)
    assert info["refused"] and not terminated
    assert info["reward_refused"] == -0.05 and info["reward_slack"] == -0.01
    assert info["reward_progress"] == 0.0 and reward == pytest.approx(-0.06)
    np.testing.assert_array_equal(obs["last_move"], [1, 0])
    obs, *_ = env.step(TURN_LEFT)                        # a turn is never refused
    np.testing.assert_array_equal(obs["last_move"], [0, 0])
    # a stop 2 m from the goal: the episode ends as a failure and costs 2.5
    _, reward, terminated, _, info = env.step(STOP)
    assert terminated and not info["success"]
    assert info["reward_failed_stop"] == -2.5 and reward == pytest.approx(-2.51)
    # a contact: 0.6 m from the wall x = 0, facing it, free to move; the second step hits it
    wall = MappedFloorNavEnv("classroom", resolution=(80, 60), mapped_floor_only=False)
    wall.reset(seed=0, options={"episode": Episode((0.6, 2.5, 180.0), (3.0, 2.5), 2.4)})
    wall.step(FORWARD)
    obs, reward, _, _, info = wall.step(FORWARD)
    assert info["collided"] and info["reward_collision"] == -0.1
    np.testing.assert_array_equal(obs["last_move"], [0, 1])
    # the stop within 0.3 m of the goal after a straight 1 m: +2.5, no failure cost
    run = MappedFloorNavEnv("classroom", resolution=(80, 60))
    run.reset(seed=0, options={"episode": Episode((1.2, 0.88, 0.0), (2.2, 0.88), 1.0)})
    total = 0.0
    for _ in range(4):
        total += run.step(FORWARD)[1]
    _, reward, terminated, _, info = run.step(STOP)
    total += reward
    assert terminated and info["success"]
    assert info["reward_success"] == 2.5 and info["reward_failed_stop"] == 0.0
    # 5 steps of slack, the success, and the geodesic progress (1 m on the grid, to a cell)
    assert total == pytest.approx(2.5 - 5 * 0.01 + 1.0, abs=0.05)
    # v0 charged nothing for either
    old = MappedFloorNavEnv("classroom", resolution=(80, 60), start_known_radius_m=0.0,
                            **V0_KWARGS)
    old.reset(seed=0, options={"episode": OPEN})
    assert old.step(FORWARD)[1] == pytest.approx(-0.01)
    assert old.step(STOP)[1] == pytest.approx(-0.01)


def test_explore_premature_stop_costs():
    env = MappedFloorExploreEnv("classroom", resolution=(80, 60))
    env.reset(seed=0, options={"episode": OPEN})
    _, reward, terminated, _, info = env.step(STOP)
    assert terminated and not info["success"] and info["reward_failed_stop"] == -2.5
    assert reward == pytest.approx(-2.5)


def test_episode_iou_equals_the_per_step_iou():
    actions = [FORWARD, FORWARD, TURN_LEFT, TURN_LEFT, FORWARD, TURN_RIGHT, FORWARD]
    every = MappedFloorNavEnv("classroom", resolution=(80, 60), iou_every_step=True)
    lazy = MappedFloorNavEnv("classroom", resolution=(80, 60))
    every.reset(seed=3, options={"episode": OPEN})
    lazy.reset(seed=3, options={"episode": OPEN})
    for a in actions:
        _, _, _, _, info = every.step(a)
        lazy.step(a)
    assert "iou" not in lazy._info()
    assert 0.3 < info["iou"] < 1.0
    assert lazy.episode_iou() == info["iou"]
    assert lazy.episode_iou() == info["iou"]      # asking again rasterises nothing twice


def test_robot_fits_the_notch_of_the_l_shaped_desk():
    """MuJoCo collides a mesh as its convex hull; the robot's world uses convex pieces."""
    from kinect_model.spec import KINECT_V1
    from sim.envs.robot import RobotSim, rectilinear_boxes
    from sim.render import DepthRenderer

    office = get_scene("office")
    desk = office.obstacles[4]
    assert desk.name == "corner-desk"
    assert rectilinear_boxes(desk.footprint()) == [(6.3, 4.0, 7.9, 4.6), (7.3, 4.6, 7.9, 5.2)]
    robot = RobotSim(office, KINECT_V1.with_resolution(80, 60))
    grid = WorldGrid(office)
    # every cell around the notch (x 6.3-7.3, y 4.6-5.2) whose centre lies on the free floor
    # 1 cm more than the robot's radius from its edge is free in physics
    xs, ys = grid.centres()
    box = (xs > 5.8) & (xs < 7.3) & (ys > 4.4) & (ys < 5.4)
    x, y = xs[box], ys[box]
    clear = shapely.contains_xy(grid.floor, x, y) & (
        shapely.distance(grid.floor.boundary, shapely.points(x, y)) > 0.175 + 0.01)
    assert clear.sum() > 20
    assert np.any((x[clear] > 6.4) & (x[clear] < 7.2) & (y[clear] > 4.7) & (y[clear] < 5.1))
    assert all(robot.free_at(a, b) for a, b in zip(x[clear], y[clear]))
    assert not robot.free_at(7.0, 4.3)                    # on the desk
    # and the Kinect sees the same surfaces as in the scene's own model (the desk's mesh)
    renderer = DepthRenderer(office, KINECT_V1.with_resolution(80, 60), workers=1)
    for x, y, yaw in [(6.8, 4.95, 0.0), (7.0, 3.3, 90.0), (5.5, 4.8, 0.0)]:
        robot.set_pose(x, y, math.radians(yaw))
        pose = robot.sensor_pose()
        ours, _, _ = robot.cast(pose)
        theirs = renderer.render(pose)
        np.testing.assert_array_equal(ours > 0, theirs > 0)
        np.testing.assert_allclose(ours, theirs, atol=1e-5)
