"""``floorbench train-rl``: PPO training writes a curve, is deterministic per seed; its pieces."""

import csv
import json
import tempfile
import zipfile

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from eval.cli import main
from eval.commands.train_rl import train
from eval.ppo_nav import NO_ACTION, NavObservation, SmallNavCNN, curriculum_range
from sim.envs.mapped_floor import FORWARD, TURN_LEFT, MappedFloorNavEnv

# 2 envs x 32 rollout steps: one PPO update per 64 env steps
TINY = {"steps": 64, "envs": 2, "resolution": (80, 60), "eval_every": 1000, "eval_max_steps": 3,
        "train_max_steps": 20, "ppo": {"n_steps": 32, "batch_size": 32}}


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("train_rl")
    scratch = tmp_path_factory.mktemp("tempdir")
    # the system tempdir while training: test_training_leaves_no_files_in_the_tempdir
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(tempfile, "tempdir", str(scratch))
        patch.delenv("SB3_LOGDIR", raising=False)
        runs = [(root / name, train(out=root / name, seed=3, **TINY)) for name in ("a", "b")]
    return runs, scratch


def test_training_writes_the_curve_files(tiny_runs):
    out, _ = tiny_runs[0][0]
    assert (out / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert zipfile.is_zipfile(out / "model.zip")
    with open(out / "curve.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    # one evaluation before training, one at the end (eval_every is beyond the 64 steps)
    assert [int(r["env_steps"]) for r in rows] == [0, 64]
    assert list(rows[0]) == ["env_steps", "wall_s", "cpu_s", "eval_cpu_s", "success", "spl",
                             "steps", "collisions", "refused_moves", "train_episodes",
                             "train_success"]
    for row in rows:
        # every one of the 20 fixed episodes is cut at 3 steps or stopped before
        assert 1.0 <= float(row["steps"]) <= 3.0
        assert 0.0 <= float(row["success"]) <= 1.0 and float(row["wall_s"]) >= 0.0
        assert 0.0 < float(row["eval_cpu_s"]) <= float(row["cpu_s"])
    saved = json.loads((out / "curve.json").read_text())
    summary = json.loads((out / "summary.json").read_text())
    assert "training_episodes" not in summary
    assert [r["env_steps"] for r in summary["curve"]] == [0, 64]
    assert [e["episodes"] for e in saved["evaluations"]] == [20, 20]
    episodes = saved["training_episodes"]
    assert int(rows[0]["train_episodes"]) == 0
    assert int(rows[1]["train_episodes"]) == len(episodes) >= 1
    # episodes end by stop or at the 20-step training limit; 64 steps over 2 envs in all
    assert all(1 <= e["length"] <= 20 for e in episodes)
    assert sum(e["length"] for e in episodes) <= 64
    assert saved["train"]["curriculum"] is True and saved["parameters"] > 0


def test_training_is_deterministic_per_seed(tiny_runs):
    (out_a, a), (out_b, b) = tiny_runs[0]
    assert a["training_episodes"] == b["training_episodes"]
    drop = ("wall_s", "cpu_s", "eval_cpu_s")
    assert [{k: v for k, v in e.items() if k not in drop} for e in a["evaluations"]] == \
        [{k: v for k, v in e.items() if k not in drop} for e in b["evaluations"]]
    from stable_baselines3 import PPO

    pa = PPO.load(out_a / "model.zip", device="cpu").policy.state_dict()
    pb = PPO.load(out_b / "model.zip", device="cpu").policy.state_dict()
    assert pa.keys() == pb.keys()
    assert all(np.array_equal(pa[k].numpy(), pb[k].numpy()) for k in pa)


def test_training_leaves_no_files_in_the_tempdir(tiny_runs):
    # stable_baselines3 makes tempdir/SB3-<date> on every learn() unless given a logger (torch
    # keeps its compile cache, torchinductor_<user>, there too: not ours)
    _, scratch = tiny_runs
    assert [p.name for p in scratch.iterdir() if p.name.startswith("SB3-")] == []


def test_curriculum_grows_to_the_fixed_episodes_range():
    assert curriculum_range(0, 400) == (0.0, 2.0)
    assert curriculum_range(200, 400) == (0.5, 4.0)    # half the ramp: half way
    assert curriculum_range(400, 400) == (1.0, 6.0)
    assert curriculum_range(999, 400) == (1.0, 6.0)
    assert curriculum_range(0, 0) == (1.0, 6.0)


def test_nav_observation_adds_the_last_action_and_sets_the_goal_range():
    env = NavObservation(MappedFloorNavEnv("office", resolution=(80, 60), depth_dtype="uint8"))
    assert sorted(env.observation_space.spaces) == ["depth", "last_move", "map", "pointgoal",
                                                    "prev_action"]
    obs, _ = env.reset(seed=0)
    assert obs["prev_action"] == NO_ACTION == 4
    assert obs["depth"].shape == (1, 60, 80) and obs["depth"].dtype == np.uint8
    obs, *_ = env.step(TURN_LEFT)
    assert obs["prev_action"] == TURN_LEFT
    obs, *_ = env.step(FORWARD)
    assert obs["prev_action"] == FORWARD
    assert env.observation_space.contains(obs)
    env.set_geodesic_range(0.0, 1.5)
    for seed in range(5):
        env.reset(seed=seed)
        assert env.unwrapped.episode.geodesic_m <= 1.5
    no_depth = NavObservation(MappedFloorNavEnv("office", resolution=(80, 60)), depth=False)
    assert "depth" not in no_depth.observation_space.spaces


def test_small_cnn_features_of_a_batch():
    import torch
    from stable_baselines3.common.preprocessing import preprocess_obs

    env = NavObservation(MappedFloorNavEnv("office", resolution=(80, 60), depth_dtype="uint8"))
    extractor = SmallNavCNN(env.observation_space)
    assert extractor.features_dim == 128 + 128 + 64
    obs, _ = env.reset(seed=0)
    batch = {k: torch.as_tensor(np.asarray(v)[None]) for k, v in obs.items()}
    features = extractor(preprocess_obs(batch, env.observation_space, normalize_images=False))
    assert features.shape == (1, 320)
    assert torch.all(features >= 0)   # ReLU outputs


def test_train_rl_bad_reward_weight_is_one_line_exit_2(capsys):
    code = main(["train-rl", "--steps", "10", "--reward", "bonus=3", "--out", "unused"])
    assert code == 2
    assert "--reward must be NAME=VALUE" in capsys.readouterr().err


def test_sigusr1_ends_training_early_with_a_final_evaluation(tmp_path):
    import os
    import signal

    def progress(done, total):
        if done == 32:
            os.kill(os.getpid(), signal.SIGUSR1)

    settings = dict(TINY, steps=6400, eval_max_steps=1)
    curve = train(out=tmp_path, seed=0, progress=progress, eval_at_start=False, **settings)
    # the signal lands at step 32 (16 vector steps of 2 envs), learn stops at that step
    assert curve["stopped_early"] is True
    assert [e["env_steps"] for e in curve["evaluations"]] == [32]
    assert (tmp_path / "model.zip").exists()
    assert signal.getsignal(signal.SIGUSR1) == signal.SIG_DFL
