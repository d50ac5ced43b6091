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
