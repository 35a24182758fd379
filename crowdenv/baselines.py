"""Goal-seeking baseline: straight at the goal at the preferred speed, blind to pedestrians.

Usable from Python (SB3-style ``predict``) and from the CLI::

    python -m crowdenv.baselines --env CrowdNav-ETH-v0 --episodes 20 --window eval
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import gymnasium as gym
import numpy as np

from crowdenv.envs.config import ScenarioConfig
from crowdenv.envs.sampling import WINDOW_PARTS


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
        self,
        obs: dict[str, np.ndarray],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        return self.act(obs["robot"]), None


def run_episodes(
    env: gym.Env, policy: Any, episodes: int, seed: int, window: str = "eval"
) -> list[dict[str, float]]:
    """Roll out ``episodes`` episodes with seeds ``seed, seed+1, ...``; their episode metrics."""
    results = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i, options={"window": window})
        while True:
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                results.append(info["episode_metrics"])
                break
    return results


def main(argv: list[str] | None = None) -> None:
    import crowdenv  # noqa: F401  (registers the ids)

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="CrowdNav-ETH-v0")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--window", choices=WINDOW_PARTS, default="eval")
    ap.add_argument("--predictor", default="none", help="forecaster in the observation (unused)")
    args = ap.parse_args(argv)
    env = gym.make(args.env, predictor=args.predictor)
    policy = GoalSeekingPolicy.for_env(env)
    results = run_episodes(env, policy, args.episodes, args.seed, args.window)
    keys = results[0].keys()
    summary = {}
    for key in keys:
        values = np.array([r[key] for r in results], dtype=np.float64)
        finite = values[np.isfinite(values)]
        summary[key] = float(finite.mean()) if len(finite) else math.nan
    print(json.dumps({"env": args.env, "episodes": args.episodes, **summary}, indent=2))


if __name__ == "__main__":
    main()
