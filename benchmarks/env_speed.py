"""Env steps per second in one process on one core, per scene and predictor configuration.

    python benchmarks/env_speed.py [--steps 3000] [--scenes eth univ] [--configs none constant_velocity]

Prints steps/s, the share of time spent inside pymunk's ``Space.step``, and each figure's
ratio to its target (3,000 steps/s without predictions, 1,500 with constant-velocity S=20,
1,000 with Social-Implicit S=20 and online metrics, with replayed or reactive pedestrians).
A config measured with its base config (``<config>+reactive`` or ``<config>+map``, the scene map
on as the ``-v1`` ids have it, with ``<config>``; ``kalman``, the example plug-in forecaster, with
``constant_velocity``) also prints its ratio to it: the envs run in alternating blocks of 100
steps on the same scene, so a changing machine load hits them alike::

    python benchmarks/env_speed.py --configs social_implicit+metrics social_implicit+metrics+reactive
    python benchmarks/env_speed.py --configs social_implicit+metrics social_implicit+metrics+map
    PYTHONPATH=examples/kalman_forecaster/src python benchmarks/env_speed.py \
        --configs constant_velocity kalman

Such a pair also prints the share of the time spent in the forecaster's own ``predict`` and the
env's time per step outside it [us], which a plug-in should leave as constant velocity has it.
``kalman`` is the entry point of that name when the example is installed
(``pip install examples/kalman_forecaster``), else its import path
``kalman_forecaster:make_forecaster`` (importable through ``PYTHONPATH`` as above).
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
from predictor.plugins import installed_plugins

#: the example plug-in: by entry point when installed, else by import path
KALMAN = "kalman" if "kalman" in installed_plugins() else "kalman_forecaster:make_forecaster"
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
    "kalman": ({"predictor": {"type": KALMAN, "online_metrics": False}}, None),
}
REACTIVE = "+reactive"
CONFIGS["social_implicit+metrics+map"] = (
    {**CONFIGS["social_implicit+metrics"][0], "map": {"enabled": True}}, 1000.0)
CONFIGS["none+map"] = ({**CONFIGS["none"][0], "map": {"enabled": True}}, None)
MAP = "+map"
#: config -> the config it is measured against when both are asked for (interleaved)
BASES = {"kalman": "constant_velocity",
         **{c: c[: -len(v)] for c in CONFIGS for v in (REACTIVE, MAP) if c.endswith(v)}}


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


def _timed_predict(env: gym.Env) -> list[float]:
    """A one-item list accumulating the seconds spent in the env's forecaster's own ``predict``
    (the innermost object, inside the env's checking and memo wrappers); empty without one."""
    spent: list[float] = []
    forecaster = env.unwrapped.forecaster
    while forecaster is not None and hasattr(forecaster, "inner"):
        forecaster = forecaster.inner
    if forecaster is None or not hasattr(forecaster, "predict"):
        return spent
    spent.append(0.0)
    original = forecaster.predict

    def predict(*args, **kwargs):  # type: ignore[no-untyped-def]
        t = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - t

    forecaster.predict = predict
    return spent


def measure_interleaved(env_id: str, configs: list[dict], steps: int,
                        block: int = 100) -> list[tuple[float, float | None]]:
    """(steps/s, share of the time in the forecaster's own ``predict`` or None) of several
    configs on one scene, run in alternating blocks of ``block`` steps (so a changing machine
    load hits every config alike; their ratio is the robust figure)."""
    envs = [gym.make(env_id, config=overrides) for overrides in configs]
    action = np.array([1.0, 0.0], dtype=np.float32)
    for env in envs:
        env.reset(seed=0)
        for _ in range(50):  # warm-up (and numba compilation)
            _, _, te, tr, _ = env.step(action)
            if te or tr:
                env.reset()
    predicting = [_timed_predict(env) for env in envs]
    spent = [0.0] * len(envs)
    for _ in range(max(1, steps // block)):
        for i, env in enumerate(envs):
            start = time.perf_counter()
            for _ in range(block):
                _, _, te, tr, _ = env.step(action)
                if te or tr:
                    env.reset()
            spent[i] += time.perf_counter() - start
    done = max(1, steps // block) * block
    return [(done / t, p[0] / t if p else None) for t, p in zip(spent, predicting, strict=True)]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--scenes", nargs="+", default=list(SCENE_ENV_IDS))
    ap.add_argument("--configs", nargs="+", default=["none", "constant_velocity"], choices=list(CONFIGS))
    args = ap.parse_args()
    ids = SCENE_ENV_IDS  # the -v0 ids; "+map" turns the map on (what the -v1 ids do)
    print(f"{'scene':<7} {'config':<34} {'steps/s':>8} {'pymunk share':>13} {'vs target':>10} "
          f"{'vs base':>10} {'predict share':>14} {'rest [us/step]':>15}")
    # a config right after its base config on each scene (interleaved with it)
    order = [c for c in args.configs if BASES.get(c) not in args.configs]
    for scene in args.scenes:
        for config in order:
            pair = [config] + [c for c in args.configs if BASES.get(c) == config]
            if len(pair) == 1:
                overrides, target = CONFIGS[config]
                rate, share = measure(ids[scene], overrides, args.steps)
                ratio = f"{rate / target:.2f}x" if target else "-"
                print(f"{scene:<7} {config:<34} {rate:8.0f} {share:12.1%} {ratio:>10} {'-':>10} "
                      f"{'-':>14} {'-':>15}", flush=True)
                continue
            # a base and its variants interleaved in blocks of 100 steps (pymunk share not measured)
            # (predict share: the time inside the forecaster's own predict; rest: the env's time
            # per step outside it, the figure a plug-in should leave unchanged)
            measured = measure_interleaved(ids[scene], [CONFIGS[name][0] for name in pair], args.steps)
            for name, (rate, predict) in zip(pair, measured, strict=True):
                target = CONFIGS[name][1]
                ratio = f"{rate / target:.2f}x" if target else "-"
                versus = f"{rate / measured[0][0]:.2f}x" if name != config else "-"
                inside = f"{predict:13.1%}" if predict is not None else f"{'-':>13}"
                rest = f"{(1 - (predict or 0.0)) / rate * 1e6:15.0f}"
                print(f"{scene:<7} {name:<34} {rate:8.0f} {'-':>12} {ratio:>10} {versus:>10} {inside} {rest}",
                      flush=True)


if __name__ == "__main__":
    main()
