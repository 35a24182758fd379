"""Discrete robot actions: the MPC's candidate velocities as a categorical action space.

The MPC (:mod:`agents.planners.mpc`) picks one of a fixed set of candidate robot velocities (standing
still, then ``speeds`` x ``headings`` around the goal direction). Cloned by a Gaussian policy
fitted with mean squared error, its choices get averaged where it switches between candidates
(dodge left or right), which is worst in the close encounters that decide collisions. With
:class:`CandidateActions` the policy picks a candidate's index instead: behaviour cloning is a
classification (cross-entropy, :func:`agents.ppo.imitation.fit`) and PPO fine-tunes a categorical policy, so a
bimodal choice stays bimodal.

Action ``i`` executes ``candidate_actions()[i]``, a velocity over ``max_speed`` (in [-1, 1]) in the
observation's robot frame (x towards the goal), exactly the MPC's candidate ``i``. Holonomic
robots only, like the MPC.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.planners.mpc import MpcParams, candidate_velocities

#: a pipeline's ``actions``: Box velocities or candidate indices
ACTION_MODES = ("continuous", "candidates")
#: older names of the action modes, still read from shipped ``config.yml`` files
ACTION_MODE_ALIASES = {"fan": "candidates"}


def action_mode(name: str) -> str:
    """The action mode ``name`` (:data:`ACTION_MODES`, or an older name of one); a clear error
    for anything else."""
    mode = ACTION_MODE_ALIASES.get(name, name)
    if mode not in ACTION_MODES:
        raise ValueError(f"actions: expected one of {ACTION_MODES}, got {name!r}")
    return mode


def candidate_actions(params: MpcParams | None = None) -> np.ndarray:
    """(C, 2) float32 in [-1, 1]: the MPC's first-step candidates over ``max_speed``
    (index 0 stands still)."""
    return candidate_velocities(params or MpcParams(), 1.0).astype(np.float32)


def straight_ahead(params: MpcParams | None = None) -> np.ndarray:
    """(2,) float32: the fastest candidate straight at the goal (what the MPC does when
    nothing is in the way)."""
    candidates = candidate_actions(params)
    return candidates[int(np.argmax(candidates[:, 0]))].copy()


def nearest_candidate(actions: np.ndarray, params: MpcParams | None = None) -> np.ndarray:
    """(N,) int64 index of the candidate closest to each of ``actions`` (N, 2) (exact for the
    MPC's own actions)."""
    a = np.asarray(actions, dtype=np.float32)
    if a.ndim != 2 or a.shape[1] != 2 or not np.all(np.isfinite(a)):
        raise ValueError(f"actions: expected (N, 2) finite numbers, got shape {a.shape}")
    candidates = candidate_actions(params)
    d = ((a[:, None, :] - candidates[None]) ** 2).sum(-1)
    return d.argmin(1).astype(np.int64)


class CandidateActions(gym.ActionWrapper, gym.utils.RecordConstructorArgs):
    """``Discrete(C)`` actions executed as the MPC's candidate velocities (see the module)."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ActionWrapper.__init__(self, env)
        kinematics = env.unwrapped.cfg.robot.kinematics
        if kinematics != "holonomic":
            raise ValueError(f"candidate actions need robot.kinematics 'holonomic', got {kinematics!r}")
        self._candidates = candidate_actions()
        self.action_space = spaces.Discrete(len(self._candidates))

    def action(self, action: Any) -> np.ndarray:
        a = np.asarray(action)
        if a.size != 1 or not np.issubdtype(a.dtype, np.integer) or not 0 <= int(a) < len(self._candidates):
            n = len(self._candidates)
            raise ValueError(f"candidate action: expected one integer in [0, {n}), got {action!r}")
        return self._candidates[int(a)].copy()
