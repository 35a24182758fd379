"""Goal-seeking baseline: straight at the goal at the preferred speed, blind to pedestrians.

An SB3-style ``predict`` policy; ``python agents/evaluate.py --policies goal`` evaluates it.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from crowdenv.envs.config import ScenarioConfig


class GoalSeekingPolicy:
    """Heads for the goal at ``preferred_speed``, slowing so as not to overshoot it.

    ``predict(obs)`` takes one observation dict (or a batch from a vector env) and returns
    ``(actions, None)`` like a stable-baselines3 model.
    """

    def __init__(self, cfg: ScenarioConfig) -> None:
        self.cfg = cfg

    @classmethod
    def for_env(cls, env: gym.Env) -> GoalSeekingPolicy:
        return cls(env.unwrapped.get_wrapper_attr("cfg"))

    def act(self, robot: np.ndarray) -> np.ndarray:
        """Action for robot features (..., 6) = vx, vy, goal dx, dy, radius, preferred speed."""
        r = self.cfg.robot
        dt = self.cfg.control_period
        g = np.asarray(robot, dtype=np.float64)[..., 2:4]
        dist = np.linalg.norm(g, axis=-1, keepdims=True)
        speed = np.minimum(np.asarray(robot)[..., 5:6], dist / dt)
        if r.kinematics == "holonomic":
            direction = np.divide(g, dist, out=np.zeros_like(g), where=dist > 0)
            return (direction * speed / r.max_speed).astype(np.float32)
        angle = np.arctan2(g[..., 1:2], g[..., 0:1])
        turn = np.clip(angle / dt / r.max_angular_speed, -1.0, 1.0)
        forward = np.clip(speed * np.maximum(np.cos(angle), 0.0) / r.max_speed, 0.0, 1.0)
        return np.concatenate([forward, turn], axis=-1).astype(np.float32)

    def predict(
        self, obs: dict[str, np.ndarray], state: Any = None, episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        return self.act(obs["robot"]), None
