"""Write a rerun recording of a policy driving a CrowdNav env.

    python -m crowdenv.record --env CrowdNav-ETH-v0 --policy goal --episodes 3 --out eth.rrd
    rerun eth.rrd

``--policy`` is ``goal`` (the goal-seeking baseline) or the path to a stable-baselines3 ``.zip``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import gymnasium as gym

from crowdenv.envs.sampling import WINDOW_PARTS


def load_policy(spec: str, env: gym.Env) -> Any:
    """``goal`` or a path to an SB3 PPO zip; anything with ``predict(obs, deterministic=True)``."""
    if spec == "goal":
        from crowdenv.baselines import GoalSeekingPolicy

        return GoalSeekingPolicy.for_env(env)
    path = Path(spec)
    if not path.is_file():
        raise ValueError(f"--policy: {spec!r} is neither 'goal' nor an existing SB3 .zip file")
    from stable_baselines3 import PPO

    return PPO.load(str(path), device="cpu")


def record(
    env_id: str, policy: str, episodes: int, out: str | Path, seed: int = 0, window: str = "eval",
    **env_kwargs: Any,
) -> Path:
    """Roll out ``episodes`` episodes and write them to ``out``; returns the path."""
    import crowdenv  # noqa: F401
    from crowdenv.wrappers import RerunRecorder

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    env = RerunRecorder(gym.make(env_id, **env_kwargs), out, application_id="crowdenv")
    agent = load_policy(policy, env)
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i, options={"window": window})
        done = False
        while not done:
            action, _ = agent.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    env.close()
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description="Record CrowdNav episodes to a rerun .rrd file.")
    ap.add_argument("--env", default="CrowdNav-ETH-v0")
    ap.add_argument("--policy", default="goal", help="'goal' or a path to an SB3 .zip")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--window", choices=WINDOW_PARTS, default="eval")
    ap.add_argument("--out", default="crowdnav.rrd")
    args = ap.parse_args(argv)
    path = record(args.env, args.policy, args.episodes, args.out, args.seed, args.window)
    print(f"wrote {path}; open it with: rerun {path}")


if __name__ == "__main__":
    main()
