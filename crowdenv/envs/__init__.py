"""Gymnasium envs: the simulator, a forecaster and the reward composed into CrowdNav-*-v0."""

from crowdenv.envs.config import ScenarioConfig, load_scenario
from crowdenv.envs.crowd_nav import CrowdNavEnv
from crowdenv.envs.observation import logical_shapes, unflatten

__all__ = ["CrowdNavEnv", "ScenarioConfig", "load_scenario", "logical_shapes", "unflatten"]
