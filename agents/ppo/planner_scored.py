"""The planner-scored policy: a categorical policy over the MPC's candidate actions that scores
every candidate with the MPC's own terms.

For candidate actions (:mod:`agents.ppo.candidate_actions`) with the planner's per-candidate terms
in the observation (:mod:`agents.ppo.planner_features`), the logit of candidate c is

    logit_c = b(s)_c + sum_f (w_f + u(s)_f) * x_{c,f}

* x_{c,f}: the F cost terms of candidate c (progress, risk, chance, feasible, time to contact,
  chosen by the MPC, its fallback pick);
* w: learned weights shared by all candidates, ``init_weights`` at the start (per term name;
  default :data:`INIT_WEIGHTS`): the MPC's own score, -4 x (progress + 8 x risk), plus 12 for an
  allowed chance of contact, 3 for the MPC's pick and 40 for its fallback pick. So the untrained
  deterministic policy is the MPC (its most likely action is the MPC's pick), and sampling
  explores mostly among the candidates the MPC scores nearly as well;
* u(s): a scene-dependent correction of those weights and b(s) a per-candidate bias, both read
  from the actor's latent features of the pedestrian encoder (:mod:`agents.ppo.encoder`) and
  initialised near 0. PPO can thus learn when to weigh risk against progress differently.
* ``weight_scale``: w and u are stored divided by it, so that PPO's steps move the weights
  ``weight_scale`` times faster than the network's (the weights are of order 10, the network's
  outputs of order 0.01).

    PPO(PlannerScoredPolicy, env, policy_kwargs={"features_extractor_class": PedestrianEncoder})
"""

from __future__ import annotations

from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.distributions import Distribution
from stable_baselines3.common.policies import BasePolicy, MultiInputActorCriticPolicy
from torch import nn

from agents.planners import MpcParams
from agents.ppo.planner_features import COST_FEATURES, COSTS_KEY

Tensors3 = tuple[torch.Tensor, torch.Tensor, torch.Tensor]  #: actions or values, log probs, ...

#: initial w: the MPC's score (progress + 8 risk, in logits x -4), allowed chance, the MPC's pick,
#: the MPC's fallback pick (above any score difference: progress + 8 risk spans at most 9 x 4)
INIT_WEIGHTS = {"progress": -4.0, "risk": -32.0, "feasible": 12.0, "chosen": 3.0, "fallback": 40.0}
WEIGHT_SCALE = 20.0


def init_weights_for_planner(init_weights: dict[str, float] | None,
                             planner: dict[str, Any] | None) -> dict[str, float]:
    """The initial w for a pipeline whose MPC has the ``planner`` settings (``--planner-set``).

    ``init_weights`` (default :data:`INIT_WEIGHTS`) are written for the default MPC, whose risk
    weighs ``MpcParams().risk_weight`` times the progress; a ``risk_weight`` setting rescales the
    risk weight by the same factor, so that the untrained policy is still the MPC it plans with.
    """
    weights = dict(INIT_WEIGHTS if init_weights is None else init_weights)
    if planner and "risk_weight" in planner and "risk" in weights:
        weights["risk"] = weights["risk"] * float(planner["risk_weight"]) / MpcParams().risk_weight
    return weights


class PlannerScoredPolicy(MultiInputActorCriticPolicy):
    """SB3 actor-critic whose ``Discrete(C)`` logits are scored from ``planner_costs``."""

    def __init__(self, observation_space: spaces.Dict, action_space: spaces.Discrete, *args: Any,
                 init_weights: dict[str, float] | None = None, weight_scale: float = WEIGHT_SCALE,
                 **kwargs: Any) -> None:
        if not isinstance(action_space, spaces.Discrete):
            raise ValueError(f"PlannerScoredPolicy: needs candidate actions (Discrete), got {action_space}")
        if COSTS_KEY not in observation_space.spaces:
            raise KeyError(f"PlannerScoredPolicy: the observation needs {COSTS_KEY!r} "
                           f"(agents.ppo.planner_features), has {sorted(observation_space.spaces)}")
        n_features = len(COST_FEATURES)
        n = int(observation_space.spaces[COSTS_KEY].shape[0])
        if n != int(action_space.n) * n_features:
            raise ValueError(f"PlannerScoredPolicy: {COSTS_KEY!r} has {n} entries, expected "
                             f"{int(action_space.n)} candidates x {n_features} terms")
        init = dict(INIT_WEIGHTS if init_weights is None else init_weights)
        unknown = sorted(set(init) - set(COST_FEATURES))
        if unknown:
            raise ValueError(f"PlannerScoredPolicy init_weights: unknown terms {unknown}; "
                             f"expected some of {list(COST_FEATURES)}")
        if not weight_scale > 0:
            raise ValueError(f"PlannerScoredPolicy weight_scale: must be > 0, got {weight_scale}")
        self.initial_cost_weights = {k: float(v) for k, v in init.items()}
        self.weight_scale = float(weight_scale)
        super().__init__(observation_space, action_space, *args, **kwargs)

    def _build(self, lr_schedule: Any) -> None:
        super()._build(lr_schedule)
        n_features = len(COST_FEATURES)
        init = torch.zeros(n_features)
        for key, value in self.initial_cost_weights.items():
            init[COST_FEATURES.index(key)] = value / self.weight_scale
        self.cost_weights = nn.Parameter(init)
        self.weight_net = nn.Linear(self.mlp_extractor.latent_dim_pi, n_features)
        nn.init.zeros_(self.weight_net.weight)
        nn.init.zeros_(self.weight_net.bias)
        # rebuild the optimizer so that it holds the new parameters (same settings as SB3's)
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def _scored(self, latent_pi: torch.Tensor, obs: dict[str, torch.Tensor]) -> Distribution:
        costs = obs[COSTS_KEY].reshape(latent_pi.shape[0], -1, len(COST_FEATURES))  # (B, C, F)
        weights = self.weight_scale * (self.cost_weights + self.weight_net(latent_pi))  # (B, F)
        logits = self.action_net(latent_pi) + (costs * weights.unsqueeze(1)).sum(dim=2)
        return self.action_dist.proba_distribution(action_logits=logits)

    def _latents(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        features = self.extract_features(obs)
        if self.share_features_extractor:
            return self.mlp_extractor(features)
        pi_features, vf_features = features
        return self.mlp_extractor.forward_actor(pi_features), self.mlp_extractor.forward_critic(vf_features)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(init_weights=self.initial_cost_weights, weight_scale=self.weight_scale)
        return data

    def forward(self, obs: Any, deterministic: bool = False) -> Tensors3:
        latent_pi, latent_vf = self._latents(obs)
        distribution = self._scored(latent_pi, obs)
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        return actions.reshape((-1, *self.action_space.shape)), self.value_net(latent_vf), log_prob

    def evaluate_actions(self, obs: Any, actions: torch.Tensor) -> Tensors3:
        latent_pi, latent_vf = self._latents(obs)
        distribution = self._scored(latent_pi, obs)
        return self.value_net(latent_vf), distribution.log_prob(actions), distribution.entropy()

    def get_distribution(self, obs: Any) -> Distribution:
        features = BasePolicy.extract_features(self, obs, self.pi_features_extractor)
        return self._scored(self.mlp_extractor.forward_actor(features), obs)
