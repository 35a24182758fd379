"""Residual policies over a planner: the learned action corrects the MPC's proposal.

:class:`PlannerResidual` wraps the raw env (under the observation pipeline). Every observation
gets ``planner_action`` (2,) in [-1, 1]: what the MPC of :mod:`agents.planners.mpc` would do
there, on the observation's forecast clouds (``source="samples"``) or, for a policy without
forecasts, on the observed velocities extrapolated (``source="velocity"``, the ``mpc:none``
planner). The policy's action ``a`` in [-1, 1]^2 is a correction: the env executes
``clip(planner_action + RESIDUAL_SCALE * a, -1, 1)``, so a policy that outputs zeros is the
planner, and learning starts from it (residual reinforcement learning).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

HINT_KEY = "planner_action"  #: the observation entry of the planner's proposal
#: a correction of 1 moves each component by 2: any planner action can be turned into any other
RESIDUAL_SCALE = 2.0


class PlannerResidual(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Adds the planner's proposal to the observation and executes ``proposal + 2 * action``."""

    def __init__(self, env: gym.Env, source: Literal["samples", "velocity"],
                 planner: Mapping[str, Any] | None = None) -> None:
        """``planner``: MPC settings replacing the defaults (:func:`agents.planners.mpc_params`)."""
        gym.utils.RecordConstructorArgs.__init__(self, source=source, planner=planner)
        gym.Wrapper.__init__(self, env)
        from agents.planners import observation_mpc

        self._planner = observation_mpc(env, source, "residual", planner)
        assert isinstance(env.observation_space, spaces.Dict)
        entries = dict(env.observation_space.spaces)
        entries[HINT_KEY] = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Dict(entries)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._hint = np.zeros(2, dtype=np.float32)

    def _observe(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        self._hint = np.clip(self._planner.act(obs), -1.0, 1.0).astype(np.float32)
        return {**obs, HINT_KEY: self._hint.copy()}

    def reset(self, **kwargs: Any) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return self._observe(obs), info

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float32)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"residual action: expected 2 finite numbers, got {action!r}")
        obs, reward, terminated, truncated, info = self.env.step(residual_executed(self._hint, a))
        return self._observe(obs), reward, terminated, truncated, info


def residual_target(actions: np.ndarray, hints: np.ndarray) -> np.ndarray:
    """The residual action (in [-1, 1]) that makes the env execute ``actions`` given ``hints``."""
    return np.clip((np.asarray(actions) - np.asarray(hints)) / RESIDUAL_SCALE, -1.0, 1.0).astype(np.float32)


def residual_executed(hints: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """What the env executes for residual ``actions`` on the planner's ``hints``: ``clip(hint +
    RESIDUAL_SCALE * action, -1, 1)`` (float32; any matching shapes)."""
    return np.clip(np.asarray(hints) + RESIDUAL_SCALE * np.asarray(actions, dtype=np.float32),
                   -1.0, 1.0).astype(np.float32)
