"""Env steps per second of the native vector env against SyncVectorEnv and ``--vec-env auto``.

    python benchmarks/vector_speed.py [--scenes univ eth] [--n-envs 1 4 16 64] [--steps 200]

On one core (:mod:`_single_core`), Social-Implicit forecasts with S = 20 and online metrics,
seeded uniform random actions. Per scene and N, three vector envs over the same envs run in
alternating blocks of ``--block`` vector steps after a warm-up (so a changing machine load hits
each alike): ``batched`` (:class:`crowdenv.vector.CrowdNavVectorEnv`, ``gym.make_vec(...,
vectorization_mode="vector_entry_point")``), ``sync`` (Gymnasium's ``SyncVectorEnv`` of
``gym.make`` envs, the reference) and ``auto`` (SB3's vector env that ``agents/train_ppo.py
--vec-env auto`` builds on this machine, over the same raw envs). Prints env steps/s and the
ratios to ``sync`` and ``auto`` measured in the same run (target: batched >= 3x sync at N = 16
on both scenes), then the time split of one step of ``sync`` (per-env calls: the before) and of
``batched`` (the after) at ``--split-n`` envs: physics, forecasts, online metrics, observation
and the rest (reward, info, stacking: Python overhead), naming the largest part and its share.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

import _single_core  # noqa: F401  (must come first)
import gymnasium as gym
import numpy as np

import crowdenv  # noqa: F401  (registers the ids)
from crowdenv.ids import SCENE_ENV_IDS

#: the configuration timed: Social-Implicit clouds of S = 20 samples, online metrics on
CONFIG = {"predictor": {"type": "social_implicit", "num_samples": 20, "online_metrics": True}}
KINDS = ("batched", "sync", "auto")


def _build(kind: str, env_id: str, n: int) -> Any:
    if kind == "batched":
        return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", config=CONFIG)
    fns = [lambda: gym.make(env_id, config=CONFIG) for _ in range(n)]
    if kind == "sync":
        return gym.vector.SyncVectorEnv(fns)
    from agents.ppo.split_vec_env import build_vec_env

    return build_vec_env(fns, "auto")


class _Runner:
    """Steps one vector env with seeded random actions through its own API (Gymnasium's or SB3's)."""

    def __init__(self, kind: str, env_id: str, n: int, seed: int = 0) -> None:
        self.kind, self.n = kind, n
        self.vec = _build(kind, env_id, n)
        self.sb3 = kind == "auto"
        if self.sb3:
            self.vec.seed(seed)
            self.vec.reset()
        else:
            self.vec.reset(seed=seed)
        self.rng = np.random.default_rng(seed)

    def run(self, steps: int) -> float:
        """Seconds for ``steps`` vector steps."""
        actions = self.rng.uniform(-1, 1, (steps, self.n, 2)).astype(np.float32)
        start = time.perf_counter()
        for a in actions:
            self.vec.step(a)
        return time.perf_counter() - start

    def close(self) -> None:
        self.vec.close()


def measure(env_id: str, n: int, steps: int, block: int, warmup: int) -> dict[str, float]:
    """Env steps/s of each kind at ``n`` envs, interleaved in blocks."""
    runners = {kind: _Runner(kind, env_id, n) for kind in KINDS}
    for r in runners.values():
        r.run(warmup)  # numba compilation, caches, first forecasts
    spent: dict[str, float] = defaultdict(float)
    done = 0
    while done < steps:
        b = min(block, steps - done)
        for kind, r in runners.items():
            spent[kind] += r.run(b)
        done += b
    for r in runners.values():
        r.close()
    return {kind: steps * n / spent[kind] for kind in KINDS}


def _timed(obj: Any, name: str, bucket: str, totals: dict[str, float]) -> None:
    """Replace the instance method ``obj.name`` by one adding its time to ``totals[bucket]``."""
    original: Callable[..., Any] = getattr(obj, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            totals[bucket] += time.perf_counter() - t

    setattr(obj, name, wrapper)


def time_split(kind: str, env_id: str, n: int, steps: int, warmup: int) -> dict[str, float]:
    """Share of one vector step's time in each part (``kind`` batched or sync)."""
    r = _Runner(kind, env_id, n)
    r.run(warmup)
    totals: dict[str, float] = defaultdict(float)
    vec = r.vec.unwrapped if kind == "batched" else r.vec
    envs = vec.envs if kind == "batched" else [e.unwrapped for e in vec.envs]
    for env in envs:
        _timed(env, "_advance", "physics", totals)
        _timed(env, "_begin", "physics", totals)  # resets: world and episode set-up
        _timed(env, "_observe", "observation", totals)
        if kind == "sync":
            _timed(env, "_refresh_forecast", "forecasts", totals)
            _timed(env, "_update_online", "metrics", totals)
    if kind == "batched":
        _timed(vec, "_forecast_due", "forecasts", totals)
        _timed(vec, "_update_online", "metrics", totals)
    total = r.run(steps)
    r.close()
    parts = {k: totals[k] / total for k in ("physics", "forecasts", "metrics", "observation")}
    parts["python"] = 1.0 - sum(parts.values())  # reward, info, stacking, the loops
    parts["ms_per_step"] = total / steps * 1e3
    return parts


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["univ", "eth"])
    ap.add_argument("--n-envs", nargs="+", type=int, default=[1, 4, 16, 64])
    ap.add_argument("--steps", type=int, default=200, help="timed vector steps per kind")
    ap.add_argument("--block", type=int, default=25, help="vector steps per interleaved block")
    ap.add_argument("--warmup", type=int, default=60, help="untimed first steps")
    ap.add_argument("--split-n", type=int, default=16, help="envs of the time split (0: none)")
    a = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from agents.ppo.split_vec_env import vec_env_kind

    report: dict[str, Any] = {"cpus": os.cpu_count(), "config": CONFIG, "results": {}, "split": {}}
    for scene in a.scenes:
        env_id = SCENE_ENV_IDS[scene]
        for n in a.n_envs:
            rates = measure(env_id, n, a.steps, a.block, a.warmup)
            row = {**{k: round(v, 1) for k, v in rates.items()},
                   "batched_vs_sync": round(rates["batched"] / rates["sync"], 2),
                   "batched_vs_auto": round(rates["batched"] / rates["auto"], 2),
                   "auto_is": vec_env_kind("auto", n)}
            report["results"][f"{scene}/{n}"] = row
            print(f"{env_id:18s} N={n:3d}  batched {rates['batched']:7.1f}  sync {rates['sync']:7.1f}  "
                  f"auto ({row['auto_is']}) {rates['auto']:7.1f} env steps/s   "
                  f"batched/sync {row['batched_vs_sync']:.2f}x  batched/auto {row['batched_vs_auto']:.2f}x",
                  flush=True)
        if a.split_n:
            for kind, label in (("sync", "before (per-env calls)"), ("batched", "after (batched)")):
                parts = time_split(kind, env_id, a.split_n, a.steps, a.warmup)
                report["split"][f"{scene}/{kind}"] = {k: round(v, 4) for k, v in parts.items()}
                shares = {k: v for k, v in parts.items() if k != "ms_per_step"}
                top = max(shares, key=lambda k: shares[k])
                print(f"  split {label}, N={a.split_n}: {parts['ms_per_step']:.2f} ms/step; "
                      + ", ".join(f"{k} {100 * v:.0f}%" for k, v in shares.items())
                      + f"; largest: {top} ({100 * shares[top]:.0f}%)", flush=True)
    print(json.dumps(report))
    return report


if __name__ == "__main__":
    main()
