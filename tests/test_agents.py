"""Baseline agents and ``floorbench nav-eval``."""

from __future__ import annotations

import json

import pytest

from eval.agents import FrontierAgent, RandomAgent, make_agent
from eval.cli import main
from eval.commands.nav_eval import evaluate
from sim.envs.episodes import Episode
from sim.envs.mapped_floor import (
    FORWARD,
    STOP,
    TURN_LEFT,
    TURN_RIGHT,
    MappedFloorExploreEnv,
    MappedFloorNavEnv,
)

OPEN = Episode((1.2, 0.88, 0.0), (3.2, 0.88), 2.0)


def _explore(agent_name, steps, seed=0):
    env = MappedFloorExploreEnv("classroom")
    agent = make_agent(agent_name, env, rng=seed)
    obs, info = env.reset(seed=seed, options={"episode": OPEN})
    for _ in range(steps):
        obs, _, terminated, _, info = env.step(agent.act(obs))
        if terminated:
            break
    return info


def test_random_agent_never_stops_and_is_seeded():
    env = MappedFloorNavEnv("classroom")
    a, b = RandomAgent(env.action_space, 3), RandomAgent(env.action_space, 3)
    actions = [a.act(None) for _ in range(200)]
    assert actions == [b.act(None) for _ in range(200)]
    assert set(actions) == {FORWARD, TURN_LEFT, TURN_RIGHT}
    box = MappedFloorNavEnv("classroom", action_type="continuous").action_space
    assert box.contains(RandomAgent(box, 0).act(None))


def test_frontier_agent_needs_discrete_actions():
    with pytest.raises(ValueError, match="action_type='discrete'"):
        FrontierAgent(MappedFloorNavEnv("classroom", action_type="continuous"))
    with pytest.raises(ValueError, match="agent must be one of"):
        make_agent("greedy", MappedFloorNavEnv("classroom"))


def test_frontier_explores_more_than_random_in_100_steps():
    frontier = _explore("frontier", 100)
    random = _explore("random", 100)
    # measured: frontier 0.76 of the classroom's free floor, random 0.35
    assert frontier["coverage"] > 0.6
    assert frontier["coverage"] > random["coverage"] + 0.25
    assert frontier["false_floor_m2"] < 0.05 * frontier["mapped_floor_m2"] + 0.5


def test_frontier_reaches_a_visible_goal_and_stops():
    env = MappedFloorNavEnv("classroom")
    agent = FrontierAgent(env)
    obs, info = env.reset(seed=0, options={"episode": OPEN})
    for _ in range(40):
        action = agent.act(obs)
        obs, _, terminated, _, info = env.step(action)
        if terminated:
            break
    assert terminated and action == STOP
    assert info["success"]
    # the goal lies straight ahead: the path is close to the shortest
    assert info["spl"] > 0.85


def test_evaluate_summarises_fixed_episodes():
    result = evaluate("random", scene="classroom", episodes=2, max_steps=5, seed=1)
    assert [row["episode"] for row in result["episodes"]] == [0, 1]
    assert all(row["fixed"] and row["steps"] == 5 for row in result["episodes"])
    assert result["summary"]["success"] == 0.0
    assert result["summary"]["spl"] == 0.0
    assert 0 < result["summary"]["coverage"] < 1
    with pytest.raises(ValueError, match="task must be"):
        evaluate("random", task="fly")


def test_nav_eval_command_prints_and_writes(tmp_path, capsys):
    out = tmp_path / "eval.json"
    code = main(["nav-eval", "--agent", "random", "--scene", "classroom", "--episodes", "1",
                 "--max-steps", "3", "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    for word in ("success", "spl", "coverage", "collisions"):
        assert word in printed
    data = json.loads(out.read_text())
    assert data["agent"] == "random" and data["scene"] == "classroom-v1"
    assert data["episodes"][0]["steps"] == 3


def test_nav_eval_bad_resolution_is_one_line_exit_2(capsys):
    code = main(["nav-eval", "--agent", "random", "--scene", "classroom", "--episodes", "1",
                 "--resolution", "big"])
    assert code == 2
    assert "--resolution must be WxH" in capsys.readouterr().err


class _StopAtOnce:
    """A scripted policy with stable-baselines3's ``predict``: always ``stop``."""

    def predict(self, observation, deterministic=True):
        return STOP, None


def test_policy_evaluation_runs_every_fixed_office_episode():
    from eval.commands.train_rl import evaluate_policy_on_fixed

    env = MappedFloorNavEnv("office", resolution=(80, 60))
    result = evaluate_policy_on_fixed(_StopAtOnce(), env, max_steps=5)
    # 20 fixed episodes, none starts within 0.3 m of its goal (geodesic >= 1 m)
    assert result == {"success": 0.0, "spl": 0.0, "steps": 1.0, "collisions": 0.0,
                      "refused_moves": 0.0, "episodes": 20}


def test_learning_curve_figure_is_written(tmp_path):
    from eval.commands.train_rl import plot_curve

    curve = {"scene": "office-v1", "resolution": [80, 60], "envs": 2,
             "evaluations": [{"env_steps": 0, "success": 0.0, "spl": 0.0, "steps": 109.0},
                             {"env_steps": 1000, "success": 0.1, "spl": 0.05, "steps": 300.0}],
             "training_episodes": [{"env_steps": 10 * k, "success": k % 3 == 0,
                                    "length": k + 1} for k in range(20)]}
    plot_curve(curve, tmp_path / "curve.png")
    assert (tmp_path / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_train_rl_bad_resolution_is_one_line_exit_2(capsys):
    code = main(["train-rl", "--steps", "10", "--resolution", "big", "--out", "unused"])
    assert code == 2
    assert "--resolution must be WxH" in capsys.readouterr().err


def test_bench_replay_reports_what_the_robot_did():
    import numpy as np

    from sim.envs.bench import cycle_path, replay

    path = cycle_path(24)
    kwargs = {"resolution": (80, 60), "mapped_floor_only": False}
    result = replay(MappedFloorExploreEnv("office", **kwargs), path)
    # the same path stepped by hand: its collisions and valid depth pixels
    env = MappedFloorExploreEnv("office", **kwargs)
    env.reset(seed=0, options={"episode": 0})
    shares = [np.mean(env._depth > 0)]
    collided = 0
    for _, action in path:
        _, _, _, _, info = env.step(action)
        collided += info["collided"]
        shares.append(np.mean(env._depth > 0))
    assert result["steps"] == 24 and result["frames"] == 25 and result["episodes"] == 1
    assert result["collisions"] == collided == info["collisions"]
    assert result["floor_frames"] == 25 - info["no_floor_frames"]
    assert result["valid_pixel_share"] == pytest.approx(float(np.mean(shares)))
    assert result["steps_per_cpu_s"] > 0
