"""Native Gymnasium vector envs: N crowds stepped in one process, their forecasts batched."""

from crowdenv.vector.crowd_nav_vector import CrowdNavVectorEnv

__all__ = ["CrowdNavVectorEnv"]
