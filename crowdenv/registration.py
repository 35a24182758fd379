"""The one place that registers every crowdenv env id (idempotent, string entry points; the
native vector env :class:`crowdenv.vector.CrowdNavVectorEnv` is each id's ``vector_entry_point``,
``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``).

No ``max_episode_steps``: the env truncates itself at its resolved config's ``time_limit`` (as
HighwayEnv does), so ``gym.make(id, time_limit=80)`` gives 200-step episodes and no outer
``TimeLimit`` wrapper cuts an episode short of its ``timeout`` and ``episode_metrics``."""

from __future__ import annotations

import gymnasium as gym

from crowdenv.ids import ENV_IDS


def register_envs() -> None:
    """Register all ids; calling it again is a no-op."""
    for env_id, scene in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="crowdenv.envs.crowd_nav:CrowdNavEnv",
            vector_entry_point="crowdenv.vector:CrowdNavVectorEnv",
            max_episode_steps=None,
            kwargs={"scene": scene},
        )
