"""The one place that registers every crowdenv env id (idempotent, string entry points; the
native vector env :class:`crowdenv.vector.CrowdNavVectorEnv` is each id's ``vector_entry_point``,
``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``).

No ``max_episode_steps``: the env truncates itself at its resolved config's ``time_limit`` (as
HighwayEnv does), so ``gym.make(id, time_limit=80)`` gives 200-step episodes and no outer
``TimeLimit`` wrapper cuts an episode short of its ``timeout`` and ``episode_metrics``."""

from __future__ import annotations

import warnings

import gymnasium as gym

from crowdenv.ids import ENV_ID_VERSIONS, ENV_IDS

#: gymnasium's notice when an id with a newer version is made. The versions here are settings
#: kept side by side (-v0: open space, the benchmark's published results; -v1: the scene maps),
#: not an old one and its replacement, so the notice would mislead; only it is silenced.
OUT_OF_DATE_NOTICE = r".*The environment CrowdNav-\w+-v\d+ is out of date"


def register_envs() -> None:
    """Register all ids (and silence :data:`OUT_OF_DATE_NOTICE`); calling it again is a no-op."""
    warnings.filterwarnings("ignore", message=OUT_OF_DATE_NOTICE, category=DeprecationWarning)
    for env_id, scene in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="crowdenv.envs.crowd_nav:CrowdNavEnv",
            vector_entry_point="crowdenv.vector:CrowdNavVectorEnv",
            max_episode_steps=None,
            kwargs={"scene": scene, "version": ENV_ID_VERSIONS[env_id]},
        )
