"""A permutation-invariant pedestrian encoder: the SB3 features extractor of the PPO policies.

Every observed pedestrian slot (its ``pedestrians`` row and, with forecasts, its
``prediction_mean`` and ``prediction_cov`` rows) goes through one shared MLP; the K slot
embeddings are pooled by attention (the robot's embedding is the query, empty slots masked out,
plus one learned "nobody" token so an empty scene is well defined) and by a masked max, and
joined with the robot's embedding. Reordering the slots leaves the features unchanged
(tested). The ``none`` ablation uses the same network without the forecast inputs.

    PPO("MultiInputPolicy", env, policy_kwargs={"features_extractor_class": PedestrianEncoder})
"""

from __future__ import annotations

import math

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from agents.ppo.planner_features import CHOICE_KEY

#: observation keys read per pedestrian slot, in order; the forecast ones only when present
SLOT_KEYS = ("pedestrians", "prediction_mean", "prediction_cov")
#: planner entries joined with the robot features when present (agents.ppo.planner_features)
ROBOT_SIDE_KEYS = (CHOICE_KEY,)


class PedestrianEncoder(BaseFeaturesExtractor):
    """Features (B, 3 * ``width``): robot embedding, attention pool, max pool of the slots."""

    def __init__(self, observation_space: spaces.Dict, width: int = 64, max_pedestrians: int = 0) -> None:
        """``max_pedestrians``: K (0: inferred from ``pedestrian_mask``)."""
        super().__init__(observation_space, features_dim=3 * width)
        space = observation_space.spaces
        for key in ("robot", "pedestrians", "pedestrian_mask"):
            if key not in space:
                raise KeyError(f"PedestrianEncoder: the observation needs {key!r}, has {sorted(space)}")
        k = max_pedestrians or int(space["pedestrian_mask"].shape[0])
        self.k = k
        self.slot_keys = tuple(key for key in SLOT_KEYS if key in space)
        sizes = []
        for key in self.slot_keys:
            n = int(space[key].shape[0])
            if n % k:
                raise ValueError(f"PedestrianEncoder: {key!r} has {n} entries, not a multiple of K = {k}")
            sizes.append(n // k)
        self.robot_keys = ("robot", *(key for key in ROBOT_SIDE_KEYS if key in space))
        robot_size = sum(int(space[key].shape[0]) for key in self.robot_keys)
        self.slot_net = nn.Sequential(
            nn.Linear(sum(sizes), width), nn.ReLU(), nn.Linear(width, width), nn.ReLU()
        )
        self.robot_net = nn.Sequential(nn.Linear(robot_size, width), nn.ReLU())
        self.key_proj = nn.Linear(width, width, bias=False)
        self.query_proj = nn.Linear(width, width, bias=False)
        self.nobody = nn.Parameter(torch.zeros(width))
        self.scale = 1.0 / math.sqrt(width)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        robot = torch.cat([observations[key] for key in self.robot_keys], dim=1)
        b = robot.shape[0]
        slots = torch.cat([observations[key].reshape(b, self.k, -1) for key in self.slot_keys], dim=2)
        mask = observations["pedestrian_mask"].reshape(b, self.k) > 0.5  # (B, K)
        emb = self.slot_net(slots)  # (B, K, W)
        r = self.robot_net(robot)  # (B, W)
        tokens = torch.cat([self.nobody.expand(b, 1, -1), emb], dim=1)  # (B, K+1, W)
        valid = torch.cat([torch.ones(b, 1, dtype=torch.bool, device=mask.device), mask], dim=1)
        scores = (self.key_proj(tokens) @ self.query_proj(r).unsqueeze(2)).squeeze(2) * self.scale
        weights = torch.softmax(scores.masked_fill(~valid, float("-inf")), dim=1)  # (B, K+1)
        pooled = (weights.unsqueeze(2) * tokens).sum(dim=1)
        maxed = emb.masked_fill(~mask.unsqueeze(2), float("-inf")).max(dim=1).values
        maxed = torch.where(mask.any(dim=1, keepdim=True), maxed, torch.zeros_like(maxed))
        return torch.cat([r, pooled, maxed], dim=1)
