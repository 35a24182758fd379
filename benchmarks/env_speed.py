"""Env steps per second in one process on one core, per scene and predictor configuration.

    python benchmarks/env_speed.py [--steps 3000] [--scenes eth univ] [--configs none constant_velocity]

Prints steps/s, the share of time spent inside pymunk's ``Space.step``, and each figure's
ratio to its target (3,000 steps/s without predictions, 1,500 with constant-velocity S=20,
1,000 with Social-Implicit S=20 and online metrics, with replayed or reactive pedestrians).
A ``<config>+reactive`` or ``<config>+map`` (the scene map on: the ``-v1`` ids) measured with
``<config>`` also prints its ratio to it: the envs run in alternating blocks of 100 steps on the
same scene, so a changing machine load hits them alike::

    python benchmarks/env_speed.py --configs social_implicit+metrics social_implicit+metrics+reactive
    python benchmarks/env_speed.py --configs social_implicit+metrics social_implicit+metrics+map
"""

from __future__ import annotations

import argparse
import time

import _single_core  # noqa: F401  (must come first)
import gymnasium as gym
import numpy as np
import pymunk

import crowdenv  # noqa: F401  (registers the ids)
from crowdenv.ids import SCENE_ENV_IDS

CONFIGS = {
    "none": ({"predictor": {"type": "none"}}, 3000.0),
    "constant_velocity": ({"predictor": {"type": "constant_velocity", "online_metrics": False}}, 1500.0),
    "constant_velocity+metrics": ({"predictor": {"type": "constant_velocity", "online_metrics": True}}, None),
    "social_implicit": ({"predictor": {"type": "social_implicit", "online_metrics": False}}, None),
    "social_implicit+metrics": ({"predictor": {"type": "social_implicit", "online_metrics": True}}, 1000.0),
    "none+reactive": ({"predictor": {"type": "none"}, "pedestrians": {"model": "reactive"}}, None),
    "social_implicit+metrics+reactive": (
        {"predictor": {"type": "social_implicit", "online_metrics": True},
         "pedestrians": {"model": "reactive"}},
        1000.0,
    ),
}
CONFIGS["social_implicit+metrics+map"] = (
    {**CONFIGS["social_implicit+metrics"][0], "map": {"enabled": True}}, 1000.0)
CONFIGS["none+map"] = ({**CONFIGS["none"][0], "map": {"enabled": True}}, None)
REACTIVE = "+reactive"
MAP = "+map"
VARIANTS = (REACTIVE, MAP)  #: measured interleaved with the config they extend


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


def measure_interleaved(env_id: str, configs: list[dict], steps: int, block: int = 100) -> list[float]:
    """Steps/s of several configs on one scene, run in alternating blocks of ``block`` steps (so
    a changing machine load hits every config alike; their ratio is the robust figure)."""
    envs = [gym.make(env_id, config=overrides) for overrides in configs]
    action = np.array([1.0, 0.0], dtype=np.float32)
    for env in envs:
        env.reset(seed=0)
        for _ in range(50):  # warm-up (and numba compilation)
            _, _, te, tr, _ = env.step(action)
            if te or tr:
                env.reset()
    spent = [0.0] * len(envs)
    for _ in range(max(1, steps // block)):
        for i, env in enumerate(envs):
            start = time.perf_counter()
            for _ in range(block):
                _, _, te, tr, _ = env.step(action)
                if te or tr:
                    env.reset()
            spent[i] += time.perf_counter() - start
    return [max(1, steps // block) * block / t for t in spent]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--scenes", nargs="+", default=list(SCENE_ENV_IDS))
    ap.add_argument("--configs", nargs="+", default=["none", "constant_velocity"], choices=list(CONFIGS))
    args = ap.parse_args()
    ids = SCENE_ENV_IDS  # the -v0 ids; "+map" turns the map on (what the -v1 ids do)
    print(f"{'scene':<7} {'config':<34} {'steps/s':>8} {'pymunk share':>13} {'vs target':>10} "
          f"{'vs base':>10}")

    def base(config: str) -> str | None:
        """The config a variant extends, when measured too."""
        for suffix in VARIANTS:
            if config.endswith(suffix) and config[: -len(suffix)] in args.configs:
                return config[: -len(suffix)]
        return None

    # each variant right after its base config on each scene (interleaved)
    order = [c for c in args.configs if base(c) is None]
    for scene in args.scenes:
        for config in order:
            pair = [config] + [c for c in args.configs if base(c) == config]
            if len(pair) == 1:
                overrides, target = CONFIGS[config]
                rate, share = measure(ids[scene], overrides, args.steps)
                ratio = f"{rate / target:.2f}x" if target else "-"
                print(f"{scene:<7} {config:<34} {rate:8.0f} {share:12.1%} {ratio:>10} {'-':>10}", flush=True)
                continue
            # the base and its variants interleaved in blocks of 100 steps (pymunk share not measured)
            rates = measure_interleaved(ids[scene], [CONFIGS[name][0] for name in pair], args.steps)
            for name, rate in zip(pair, rates, strict=True):
                target = CONFIGS[name][1]
                ratio = f"{rate / target:.2f}x" if target else "-"
                versus = f"{rate / rates[0]:.2f}x" if name != config else "-"
                print(f"{scene:<7} {name:<34} {rate:8.0f} {'-':>12} {ratio:>10} {versus:>10}", flush=True)


if __name__ == "__main__":
    main()
