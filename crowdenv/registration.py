"""The one place that registers every crowdenv env id (idempotent, string entry points)."""

from __future__ import annotations

from typing import Final

import gymnasium as gym

#: env id -> scene name (the scenario file ``scenarios/<scene>.yaml``).
ENV_IDS: Final[dict[str, str]] = {
    "CrowdNav-ETH-v0": "eth",
    "CrowdNav-Hotel-v0": "hotel",
    "CrowdNav-Univ-v0": "univ",
    "CrowdNav-Zara1-v0": "zara1",
    "CrowdNav-Zara2-v0": "zara2",
}
#: control steps per episode before truncation (a 0.4 s period gives 40 s episodes).
MAX_EPISODE_STEPS: Final[int] = 100


def register_envs() -> None:
    """Register all ids; calling it again is a no-op."""
    for env_id, scene in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="crowdenv.envs.crowd_nav:CrowdNavEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs={"scene": scene},
        )
