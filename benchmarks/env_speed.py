"""Env steps per second in one process on one core, per scene and predictor configuration.

    python benchmarks/env_speed.py [--steps 3000] [--scenes eth univ] [--configs none constant_velocity]

Prints steps/s, the share of time spent inside pymunk's ``Space.step``, and each figure's
ratio to its target (3,000 steps/s without predictions, 1,500 with constant-velocity S=20,
1,000 with Social-Implicit S=20 and online metrics).
"""

from __future__ import annotations

import argparse
import time

import _single_core  # noqa: F401  (must come first)
import gymnasium as gym
import numpy as np
import pymunk

import crowdenv

CONFIGS = {
    "none": ({"predictor": {"type": "none"}}, 3000.0),
    "constant_velocity": ({"predictor": {"type": "constant_velocity", "online_metrics": False}}, 1500.0),
    "constant_velocity+metrics": ({"predictor": {"type": "constant_velocity", "online_metrics": True}}, None),
    "social_implicit": ({"predictor": {"type": "social_implicit", "online_metrics": False}}, None),
    "social_implicit+metrics": ({"predictor": {"type": "social_implicit", "online_metrics": True}}, 1000.0),
}


def measure(env_id: str, overrides: dict, steps: int) -> tuple[float, float]:
    env = gym.make(env_id, config=overrides)
    env.reset(seed=0)
    action = np.array([1.0, 0.0], dtype=np.float32)
    for _ in range(50):  # warm-up
        _, _, te, tr, _ = env.step(action)
        if te or tr:
            env.reset()
    physics = 0.0
    original = pymunk.Space.step

    def timed(self, dt):  # type: ignore[no-untyped-def]
        nonlocal physics
        t = time.perf_counter()
        original(self, dt)
        physics += time.perf_counter() - t

    pymunk.Space.step = timed
    try:
        start = time.perf_counter()
        for _ in range(steps):
            _, _, te, tr, _ = env.step(action)
            if te or tr:
                env.reset()
        total = time.perf_counter() - start
    finally:
        pymunk.Space.step = original
    return steps / total, physics / total


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--scenes", nargs="+", default=list(crowdenv.ENV_IDS.values()))
    ap.add_argument("--configs", nargs="+", default=["none", "constant_velocity"], choices=list(CONFIGS))
    args = ap.parse_args()
    ids = {scene: env_id for env_id, scene in crowdenv.ENV_IDS.items()}
    print(f"{'scene':<7} {'config':<26} {'steps/s':>8} {'pymunk share':>13} {'vs target':>10}")
    for config in args.configs:
        overrides, target = CONFIGS[config]
        for scene in args.scenes:
            rate, share = measure(ids[scene], overrides, args.steps)
            ratio = f"{rate / target:.2f}x" if target else "-"
            print(f"{scene:<7} {config:<26} {rate:8.0f} {share:12.1%} {ratio:>10}")


if __name__ == "__main__":
    main()
