"""The pieces of ``floorbench train-rl`` that are not the command: policy, wrapper, curriculum.

Needs the optional extra ``rl`` (stable-baselines3 and torch); importing this module imports
both.

- :class:`NavObservation`: a wrapper that hands the policy what it uses of
  ``MappedFloorNav-v1``'s observation (``depth``, ``map``, ``pointgoal``, ``last_move``; not
  ``pose``, which a point-goal policy does not need) and adds ``prev_action`` (the last action,
  ``Discrete(5)``: 4 = none yet), which a memoryless policy needs to leave a turn-left /
  turn-right or refused-forward loop. It also carries the training curriculum
  (:meth:`NavObservation.set_geodesic_range`).
- :class:`SmallNavCNN`: the features extractor, three small conv layers on the map (as two
  one-hot channels, floor and observed-not-floor) and optionally three on the depth, and the
  point goal as ``(d / 5, min(d, 1), cos a, sin a)`` (Habitat's PointNav agents embed the goal
  as ``(d, cos a, sin a)``). About 0.4 M parameters against the NatureCNN pair's 3.2 M.
- :func:`curriculum_range`: the training episodes' geodesic range at a given step.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

__all__ = ["NavObservation", "SmallNavCNN", "curriculum_range"]

#: ``prev_action`` after a reset (no action taken yet).
NO_ACTION = 4


class NavObservation(gym.Wrapper):
    """``MappedFloorNav-v1``'s observation as the PPO policy takes it, plus the last action.

    Parameters
    ----------
    env : MappedFloorNavEnv (possibly wrapped)
        With a channel axis (v1) and ``last_move``.
    depth : bool
        Keep the ``depth`` image (False: the policy sees the map, goal and last move only).

    Observation ``Dict``: ``map`` (1, S, S) uint8, ``pointgoal`` (2,) float32, ``last_move``
    (2,) int8, ``prev_action`` ``Discrete(5)`` (0-3 the env's actions, 4 none yet) and, with
    ``depth``, ``depth`` (1, H, W) as the env gives it. Rewards, termination and ``info`` are
    the env's.
    """

    def __init__(self, env: gym.Env, *, depth: bool = True):
        super().__init__(env)
        inner = env.observation_space
        keep = ["map", "pointgoal", "last_move"] + (["depth"] if depth else [])
        missing = [k for k in keep if k not in inner.spaces]
        if missing:
            raise ValueError(f"NavObservation needs the observation keys {missing} "
                             f"(MappedFloorNav-v1)")
        self._keep = tuple(keep)
        self.observation_space = spaces.Dict(
            {**{k: inner[k] for k in keep}, "prev_action": spaces.Discrete(NO_ACTION + 1)})

    def _filter(self, obs: dict, action: int) -> dict:
        out = {k: obs[k] for k in self._keep}
        out["prev_action"] = int(action)
        return out

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._filter(obs, NO_ACTION), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._filter(obs, int(action)), reward, terminated, truncated, info

    def set_geodesic_range(self, low: float, high: float) -> None:
        """Sample the next episodes at a geodesic start-goal distance in ``[low, high]`` m."""
        self.env.unwrapped.geodesic_range_m = (float(low), float(high))


def curriculum_range(step: int, ramp_steps: int, *, start=(0.0, 2.0),
                     end=(1.0, 6.0)) -> tuple[float, float]:
    """Training episodes' geodesic range (m) after ``step`` steps.

    Linear from ``start`` to ``end`` over the first ``ramp_steps`` steps, then ``end`` (the
    fixed episodes' range, 1-6 m); ``ramp_steps`` 0: ``end`` from the start.

    Examples
    --------
    >>> curriculum_range(0, 40)
    (0.0, 2.0)
    >>> curriculum_range(20, 40)
    (0.5, 4.0)
    >>> curriculum_range(90, 40)
    (1.0, 6.0)
    """
    share = 1.0 if ramp_steps <= 0 else min(1.0, step / ramp_steps)
    return tuple(round(a + share * (b - a), 6) for a, b in zip(start, end))


def _conv_stack(channels: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(channels, 16, 5, stride=2), nn.ReLU(),
                         nn.Conv2d(16, 32, 3, stride=2), nn.ReLU(),
                         nn.Conv2d(32, 32, 3, stride=2), nn.ReLU(), nn.Flatten())


class SmallNavCNN(BaseFeaturesExtractor):
    """Features of :class:`NavObservation`'s observation (after stable-baselines3's preprocessing).

    Parameters
    ----------
    observation_space : spaces.Dict
        :class:`NavObservation`'s; ``depth`` uint8 (steps of ``max_range / 255``) or float32
        metres.
    image_features : int
        Width of the linear layer after each conv stack.
    max_depth_m : float
        Scale of a float32 depth (the Kinect's 3.5 m).

    Notes
    -----
    Run with ``normalize_images=False``: the extractor scales the images itself (the map's
    labels 0/1/2 to one-hot floor / not-floor channels, uint8 depth by 1/255, float depth by
    ``1 / max_depth_m``). ``prev_action`` arrives one-hot (5,) from stable-baselines3.
    """

    def __init__(self, observation_space: spaces.Dict, image_features: int = 128,
                 max_depth_m: float = 3.5):
        self._use_depth = "depth" in observation_space.spaces
        n_vector = 4 + 2 + (NO_ACTION + 1)
        super().__init__(observation_space,
                         features_dim=image_features * (1 + self._use_depth) + 64)
        s = observation_space["map"].shape[-1]
        self.map_cnn = _conv_stack(2)
        with torch.no_grad():
            n_map = self.map_cnn(torch.zeros(1, 2, s, s)).shape[1]
        self.map_fc = nn.Sequential(nn.Linear(n_map, image_features), nn.ReLU())
        if self._use_depth:
            depth_space = observation_space["depth"]
            self._depth_scale = 1 / 255 if depth_space.dtype == np.uint8 else 1 / max_depth_m
            self.depth_cnn = _conv_stack(1)
            with torch.no_grad():
                n_depth = self.depth_cnn(torch.zeros(1, *depth_space.shape)).shape[1]
            self.depth_fc = nn.Sequential(nn.Linear(n_depth, image_features), nn.ReLU())
        self.vector_fc = nn.Sequential(nn.Linear(n_vector, 64), nn.ReLU())

    def forward(self, obs: dict) -> torch.Tensor:
        labels = obs["map"]
        one_hot = torch.cat([(labels == 1).float(), (labels == 2).float()], dim=1)
        parts = [self.map_fc(self.map_cnn(one_hot))]
        if self._use_depth:
            parts.append(self.depth_fc(self.depth_cnn(obs["depth"] * self._depth_scale)))
        d, a = obs["pointgoal"][:, :1], obs["pointgoal"][:, 1:2]
        goal = torch.cat([d / 5.0, torch.clamp(d, max=1.0), torch.cos(a), torch.sin(a)], dim=1)
        # flatten(1): the rollout buffer gives a Discrete one-hot as (n, 1, 5), predict (n, 5)
        vector = torch.cat([goal, obs["last_move"].float().flatten(1),
                            obs["prev_action"].float().flatten(1)], dim=1)
        parts.append(self.vector_fc(vector))
        return torch.cat(parts, dim=1)
