"""Milliseconds per MPC control step (``MpcPolicy.predict``) on one CPU core.

    python benchmarks/planner_speed.py [--repeats 500]

A synthetic ETH observation with every one of the K = 10 pedestrian slots filled (within 8 m,
walking at 0.5-1.5 m/s) and S = 20 forecast samples per step, the worst case the env produces.
The policy (numba contact kernel) is timed against the same policy with the vectorised numpy
contact check (the reference, measured in the same run) and against goal-seeking's ``predict``
(the cost floor of reading an observation). Target: <= 2 ms per step. The MPC with recourse
(the ``recourse`` preset: every first velocity times a second fan, chosen per sample) is timed in
the same run, against the plain MPC.
"""

from __future__ import annotations

import argparse
import json
import time

import _single_core  # noqa: F401  (must come first)
import numpy as np

from agents.baselines import GoalSeekingPolicy
from agents.planners.collision import first_contact_numpy
from agents.planners.mpc import PRESETS, MpcParams, MpcPlanner, MpcPolicy
from crowdenv.envs.config import load_scenario


def _time(fn, repeats: int) -> float:
    for _ in range(max(repeats // 10, 5)):
        fn()
    ts = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t0
    return float(np.median(ts) * 1e3)


def synthetic_observation(cfg, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """K pedestrians within 8 m, noisy constant-velocity clouds (robot frame)."""
    k, t, s = cfg.observation.max_pedestrians, cfg.predictor.horizon, cfg.predictor.num_samples
    angle = rng.uniform(0, 2 * np.pi, k)
    pos = rng.uniform(1.0, 8.0, (k, 1)) * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    heading = rng.uniform(0, 2 * np.pi, k)
    vel = rng.uniform(0.5, 1.5, (k, 1)) * np.stack([np.cos(heading), np.sin(heading)], axis=1)
    times = np.arange(1, t + 1) * 0.4
    noise = rng.normal(0, 0.3, (k, 1, s, 2))
    pred = pos[:, None, None] + (vel[:, None, None] + noise) * times[None, :, None, None]
    peds = np.concatenate([pos, vel, np.full((k, 1), cfg.pedestrian_radius)], axis=1)
    return {
        "robot": np.array([0.0, 0.0, 9.0, 0.0, cfg.robot.radius, 1.0], dtype=np.float32),
        "pedestrians": peds.astype(np.float32).reshape(-1),
        "pedestrian_mask": np.ones(k, dtype=np.float32),
        "predictions": pred.astype(np.float32).reshape(-1),
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=500)
    ap.add_argument("--observations", type=int, default=20, help="distinct synthetic observations cycled")
    a = ap.parse_args(argv)
    cfg = load_scenario("eth")
    rng = np.random.default_rng(0)
    observations = [synthetic_observation(cfg, rng) for _ in range(a.observations)]
    fast = MpcPolicy(cfg)
    reference = MpcPolicy(cfg)
    p = reference.planner
    reference.planner = MpcPlanner(p.params, cfg.robot.radius, cfg.pedestrian_radius, cfg.robot.max_speed,
                                   contact=first_contact_numpy)
    goal = GoalSeekingPolicy(cfg)
    recourse = MpcPolicy(cfg, MpcParams(**PRESETS["recourse"]))
    for o in observations:  # same choice from both contact checks
        assert np.array_equal(fast.predict(o)[0], reference.predict(o)[0])
    it = {"i": 0}

    def step(policy) -> None:
        it["i"] = (it["i"] + 1) % len(observations)
        policy.predict(observations[it["i"]])

    n_cand = len(fast.planner.velocities)
    fast_ms = _time(lambda: step(fast), a.repeats)
    ref_ms = _time(lambda: step(reference), max(a.repeats // 5, 20))
    goal_ms = _time(lambda: step(goal), a.repeats)
    recourse_ms = _time(lambda: step(recourse), max(a.repeats // 5, 20))
    n_paths = len(recourse.planner.paths)
    print(f"MPC step, K = {cfg.observation.max_pedestrians}, S = {cfg.predictor.num_samples}, "
          f"T = {cfg.predictor.horizon}, {n_cand} candidates, one core:")
    print(f"  numba contact check: {fast_ms:.3f} ms per step (target 2 ms: {2.0 / fast_ms:.1f}x under)")
    print(f"  numpy contact check (reference): {ref_ms:.3f} ms per step -> numba "
          f"{ref_ms / fast_ms:.1f}x faster")
    print(f"  goal-seeking predict: {goal_ms:.4f} ms per step (MPC costs {fast_ms / goal_ms:.0f}x more)")
    print(f"  MPC with recourse ({n_paths} two-stage paths): {recourse_ms:.3f} ms per step "
          f"({recourse_ms / fast_ms:.1f}x the plain MPC)")
    return {"candidates": n_cand, "mpc_ms": fast_ms, "numpy_reference_ms": ref_ms, "goal_ms": goal_ms,
            "speedup_vs_numpy": ref_ms / fast_ms, "recourse_paths": n_paths, "recourse_ms": recourse_ms,
            "recourse_vs_plain": recourse_ms / fast_ms}


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
