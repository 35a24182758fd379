"""The planner features: the MPC's per-candidate terms as observation entries, for a policy over
the candidate actions.

:class:`PlannerFeatures` wraps the raw env (under the observation pipeline). Every step it runs the
MPC of :mod:`agents.planners.mpc` on the observation, on the forecast clouds
(``source="samples"``) or, for a policy without forecasts, on the observed velocities
extrapolated (``source="velocity"``), and adds:

* ``planner_costs`` (C * F,): for each of the C candidates
  (:func:`agents.ppo.candidate_actions.candidate_actions` order), the F = :data:`COST_FEATURES`
  terms the MPC decided on, each in [-1, 1];
* ``planner_choice`` (F,): the same terms of the candidate the MPC picked.

With ``actions: candidates`` a policy (:mod:`agents.ppo.planner_scored`) then scores every
candidate from these terms and its own reading of the scene: the MPC's cost function becomes
part of the policy, and PPO learns when to trade its terms differently.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

COSTS_KEY = "planner_costs"  #: per-candidate terms, (C * F,)
CHOICE_KEY = "planner_choice"  #: the picked candidate's terms, (F,)
#: per candidate: progress towards the goal (in [-1, 0]), collision risk, P(contact within the
#: chance horizon), 1 if that probability is allowed, expected time to contact over the horizon,
#: 1 for the candidate the MPC picked, 1 for it when no candidate was allowed (the MPC's fallback:
#: the latest expected contact)
COST_FEATURES = ("progress", "risk", "chance", "feasible", "time_to_contact", "chosen", "fallback")


def cost_features(scores: dict[str, np.ndarray], choice: int, horizon: float) -> np.ndarray:
    """(C, F) float32 from an :class:`agents.planners.mpc.MpcPlanner`'s ``last_scores`` and the
    index it picked; ``horizon`` [s] (its ``horizon``) scales the time to contact."""
    chance = scores["chance"]
    feasible = scores["feasible"].astype(float)
    chosen = np.zeros(len(chance))
    chosen[choice] = 1.0
    out = np.stack([
        scores["progress"], scores["risk"], chance, feasible,
        np.clip(scores["time_to_contact"] / horizon, 0.0, 1.0), chosen, chosen * (feasible.max() == 0),
    ], axis=1)
    return np.clip(out, -1.0, 1.0).astype(np.float32)


class PlannerFeatures(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Adds :data:`COSTS_KEY` and :data:`CHOICE_KEY` (see the module)."""

    def __init__(self, env: gym.Env, source: Literal["samples", "velocity"],
                 planner: Mapping[str, Any] | None = None) -> None:
        """``planner``: MPC settings replacing the defaults (:func:`agents.planners.mpc_params`)."""
        gym.utils.RecordConstructorArgs.__init__(self, source=source, planner=planner)
        gym.ObservationWrapper.__init__(self, env)
        from agents.planners import observation_mpc

        self._policy = observation_mpc(env, source, "planner_costs", planner)
        n = len(self._policy.planner.velocities) * len(COST_FEATURES)
        assert isinstance(env.observation_space, spaces.Dict)
        entries = dict(env.observation_space.spaces)
        entries[COSTS_KEY] = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        entries[CHOICE_KEY] = spaces.Box(-1.0, 1.0, shape=(len(COST_FEATURES),), dtype=np.float32)
        self.observation_space = spaces.Dict(entries)

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        self._policy.act(observation)
        planner = self._policy.planner
        feats = cost_features(planner.last_scores, planner.last_choice, planner.horizon)
        return {**observation, COSTS_KEY: feats.reshape(-1), CHOICE_KEY: feats[planner.last_choice].copy()}
