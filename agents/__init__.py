"""Robot policies for the CrowdNav envs, and how to evaluate them.

    import agents

    env, policy = agents.make_env_and_policy("agents/policies/eth_social_implicit_seed0", "eth")
    results = agents.run_episodes(env, policy, seeds=range(200))   # the benchmark's episodes

The public API (imported on first use, so ``import agents`` stays light):

* :func:`load_policy`, :func:`make_env_and_policy`: a policy spec (:mod:`agents.specs`: ``goal``,
  ``orca``, ``stand_still``, ``privileged``, ``mpc:<forecaster>[...]``, a PPO policy folder) on a
  scene; :func:`leaderboard_specs`: the benchmark's rows; ``POLICIES_DIR``: the shipped policy
  folders (inside the installed package);
* :func:`run_episodes`, :func:`summarize`, :func:`wilson_interval`, :func:`mcnemar_exact`
  (:mod:`agents.stats`);
* the baselines :class:`GoalSeekingPolicy`, :class:`StandStillPolicy`, :class:`OrcaPolicy` and
  the planners :class:`MpcPolicy`, :class:`MpcPlanner`, :class:`MpcParams`,
  :class:`PrivilegedPolicy`;
* the PPO pieces :class:`PlannerScoredPolicy`, :class:`PedestrianEncoder`, :func:`make_env`
  (an env with a policy's observation pipeline).

Only load policy folders you trust: an SB3 ``model.zip`` runs pickled code when it is loaded.
"""

from __future__ import annotations

import importlib
from typing import Any

#: public name -> the module that defines it
_PUBLIC = {
    "POLICIES_DIR": "agents.files",
    "load_policy": "agents.specs",
    "make_env_and_policy": "agents.specs",
    "leaderboard_specs": "agents.specs",
    "run_episodes": "agents.stats",
    "summarize": "agents.stats",
    "wilson_interval": "agents.stats",
    "mcnemar_exact": "agents.stats",
    "GoalSeekingPolicy": "agents.baselines",
    "StandStillPolicy": "agents.baselines",
    "OrcaPolicy": "agents.baselines",
    "OrcaParams": "agents.baselines",
    "MpcPolicy": "agents.planners",
    "MpcPlanner": "agents.planners",
    "MpcParams": "agents.planners",
    "PrivilegedPolicy": "agents.planners",
    "PlannerScoredPolicy": "agents.ppo.planner_scored",
    "PedestrianEncoder": "agents.ppo.encoder",
    "make_env": "agents.ppo.pipeline",
}
__all__ = sorted(_PUBLIC)


def __getattr__(name: str) -> Any:
    if name not in _PUBLIC:
        raise AttributeError(f"module 'agents' has no attribute {name!r}")
    value = getattr(importlib.import_module(_PUBLIC[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_PUBLIC])
