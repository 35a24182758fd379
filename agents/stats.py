"""Rollouts and the benchmark's statistics: rates with Wilson 95 % intervals, means, and the exact
McNemar test of two rows on the same episodes."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from threadpoolctl import threadpool_limits

RATE_KEYS = ("success", "collision", "timeout", "out_of_bounds")
# who caused the collision (crowdenv.envs.attribution): shares of all episodes
FAULT_KEYS = ("collision_robot_fault", "collision_pedestrian_fault", "collision_just_appeared")
# 0/1 outcomes kept per episode in results.json, for paired tests (:func:`mcnemar_exact`)
PER_EPISODE_KEYS = ("success", "collision", *FAULT_KEYS)
#: the collision kind of the envs with a scene map: the robot touched an obstacle
OBSTACLE_KEY = "collision_obstacle"
#: the outcomes paired tests compare by default (agents/compare.py, the evaluation table)
PAIRED_OUTCOMES = ("collision", "success")
# social metrics (crowdenv.envs.social_metrics, docs/metrics.md) and, in the reactive mode,
# how far pedestrians deviated from their recordings [m]
SOCIAL_KEYS = ("spl", "min_ttc", "path_irregularity", "jerk", "space_compliance", "intangible_contacts",
               "deviation_max", "deviation_mean")
# means over the episodes where the value is finite (time_to_goal: successful episodes only)
MEAN_KEYS = ("time_to_goal", "path_length", "min_distance", "intrusion_ratio")
# online prediction metrics, present once the env reports them (optional)
PREDICTION_KEYS = ("pred_amd", "pred_amv", "pred_ade", "pred_fde", "pred_kde")
Z95 = 1.959963984540054


def wilson_interval(successes: float, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (95 % by default)."""
    if n <= 0:
        return (math.nan, math.nan)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes <= 0 else max(0.0, centre - half)
    hi = 1.0 if successes >= n else min(1.0, centre + half)
    return (lo, hi)


def format_p(p: float | None) -> str:
    """A p value as the results pages print it: ``< 0.001`` below that, else 3 decimals; ``-``
    for none."""
    if p is None:
        return "-"
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def mcnemar_exact(a: Sequence[int], b: Sequence[int]) -> tuple[int, int, float]:
    """(A-only count, B-only count, two-sided exact p) for paired 0/1 outcomes ``a``, ``b``."""
    if len(a) != len(b):
        raise ValueError(f"paired outcomes need equal lengths, got {len(a)} and {len(b)}")
    only_a = sum(1 for x, y in zip(a, b, strict=True) if x and not y)
    only_b = sum(1 for x, y in zip(a, b, strict=True) if y and not x)
    n = only_a + only_b
    if n == 0:
        return 0, 0, 1.0
    tail = sum(math.comb(n, i) for i in range(min(only_a, only_b) + 1)) / 2.0**n
    return only_a, only_b, min(1.0, 2.0 * tail)


def run_episodes(
    env: gym.Env, policy: Any, seeds: Iterable[int], window: str = "eval"
) -> list[dict[str, float]]:
    """One episode per seed (``reset(seed=s, options={"window": window})``), deterministic
    actions from ``policy.predict`` (any object with an SB3-style ``predict``: a baseline, a
    planner, a PPO model); returns each episode's ``info["episode_metrics"]``.

    The episodes run with one BLAS thread, as in a Ray worker (Ray sets ``OMP_NUM_THREADS=1``):
    on some CPUs (an AVX2 AMD EPYC, OpenBLAS's Haswell kernels) numpy's OpenBLAS rounds float32
    products differently with more threads, so the figures would depend on the core count and
    on whether ``--ray`` ran them."""
    results = []
    with threadpool_limits(limits=1, user_api="blas"):
        for seed in seeds:
            obs, _ = env.reset(seed=int(seed), options={"window": window})
            state, start = None, np.ones((1,), dtype=bool)
            while True:
                action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
                start = np.zeros((1,), dtype=bool)
                obs, _, terminated, truncated, info = env.step(action)
                if terminated or truncated:
                    results.append(dict(info["episode_metrics"]))
                    break
    return results


def summarize(results: Sequence[dict[str, float]]) -> dict[str, Any]:
    """Aggregate episode metrics: ``<rate>`` with ``<rate>_lo``/``<rate>_hi`` (Wilson 95 %),
    means of :data:`MEAN_KEYS` and of the prediction metrics found (``None`` when absent)."""
    n = len(results)
    out: dict[str, Any] = {"episodes": n}
    for key in RATE_KEYS:
        k = float(sum(r[key] for r in results))
        lo, hi = wilson_interval(k, n)
        out[key] = k / n if n else math.nan
        out[f"{key}_lo"], out[f"{key}_hi"] = lo, hi
    for key in FAULT_KEYS:
        k = float(sum(r.get(key, 0.0) for r in results))
        out[key] = k / n if n else math.nan
    if any(OBSTACLE_KEY in r for r in results):  # the envs with a scene map (-v1)
        out[OBSTACLE_KEY] = float(sum(r.get(OBSTACLE_KEY, 0.0) for r in results)) / n
    for key in MEAN_KEYS + SOCIAL_KEYS + PREDICTION_KEYS:
        values = np.array([r[key] for r in results if key in r], dtype=np.float64)
        finite = values[np.isfinite(values)]
        out[key] = float(finite.mean()) if len(finite) else None
    return out
