"""Coordinate search of the MPC settings on a scene's **training** windows (never the evaluation ones).

    python agents/tune_mpc.py --scene eth --episodes 200 \
        --policies mpc:constant_velocity mpc:social_implicit privileged

For each setting in turn, every value of its grid is tried with the others held at the current
best; the value with the highest mean success over ``--policies`` (fewest collisions breaking
ties) is kept. Episode i is ``reset(seed=seed + i, options={"window": "train"})``; the seeds start
at 10,000, disjoint from the evaluation's. Prints one line per trial and the chosen settings.
``--workers N`` splits each trial's episodes over N processes (the same figures).

The chosen value is the best of many trials on the same episodes, so its gain is biased upward:
confirm it on other seeds (``--seed``) before relying on it (docs/ppo.md, "Planner settings
chosen for the scored policies": a +0.017 gain on 2000 ETH episodes was gone on 800 fresh ones).
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing
from typing import Any

from agents.evaluate import SCENE_IDS, build
from agents.metrics import run_episodes, summarize
from agents.planners import MpcParams, MpcPlanner

GRID: dict[str, tuple[Any, ...]] = {
    "safety_margin": (0.0, 0.05, 0.1, 0.2, 0.3),
    "risk_weight": (0.5, 1.0, 2.0, 4.0, 8.0),
    "risk_tau": (1.0, 2.0, 3.0, 5.0),
    "chance_threshold": (0.0, 0.05, 0.1, 0.2, 0.4),
    "chance_horizon": (0.8, 1.2, 2.0, 3.0),
    "progress_horizon": (1.0, 2.0, 4.0),
    "horizon_steps": (6, 9, 12),
}


def _episodes(job: tuple[str, str, MpcParams, list[int]]) -> list[dict[str, float]]:
    """Episode metrics of one spec with ``params`` on the training windows of ``seeds``."""
    spec, scene, params, seeds = job
    env, policy = build(spec, scene)
    cfg = env.unwrapped.cfg
    policy.planner = MpcPlanner(params, cfg.robot.radius, cfg.pedestrian_radius, cfg.robot.max_speed)
    results = run_episodes(env, policy, seeds, window="train")
    env.close()
    return results


def score(specs: list[str], scene: str, params: MpcParams, episodes: int, seed: int,
          workers: int = 1) -> tuple[float, float]:
    """(mean success, mean collision) of ``specs`` with ``params`` on the training windows;
    ``workers`` > 1 splits the episodes over that many processes (the same episodes, so the
    same figures as one process)."""
    seeds = list(range(seed, seed + episodes))
    jobs = [(spec, scene, params, seeds[i::workers]) for spec in specs for i in range(workers)]
    if workers > 1:
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            parts = pool.map(_episodes, jobs)
    else:
        parts = [_episodes(job) for job in jobs]
    success = collision = 0.0
    for k in range(len(specs)):
        s = summarize([r for part in parts[k * workers:(k + 1) * workers] for r in part])
        success += s["success"] / len(specs)
        collision += s["collision"] / len(specs)
    return success, collision


def main(argv: list[str] | None = None) -> MpcParams:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", choices=sorted(SCENE_IDS), default="eth")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=10_000)
    ap.add_argument("--policies", nargs="+", default=["mpc:constant_velocity", "mpc:social_implicit"])
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--workers", type=int, default=1, help="processes the episodes are split over")
    args = ap.parse_args(argv)
    best = MpcParams()
    best_score = score(args.policies, args.scene, best, args.episodes, args.seed, args.workers)
    print(f"start {best} -> success {best_score[0]:.3f} collision {best_score[1]:.3f}", flush=True)
    for _ in range(args.rounds):
        for key, values in GRID.items():
            for value in values:
                if getattr(best, key) == value:
                    continue
                trial = dataclasses.replace(best, **{key: value})
                s = score(args.policies, args.scene, trial, args.episodes, args.seed, args.workers)
                print(f"{key}={value}: success {s[0]:.3f} collision {s[1]:.3f}", flush=True)
                if (s[0], -s[1]) > (best_score[0], -best_score[1]):
                    best, best_score = trial, s
            print(f"-> {key}={getattr(best, key)} (success {best_score[0]:.3f})", flush=True)
    print(f"chosen: {best}")
    return best


if __name__ == "__main__":
    main()
