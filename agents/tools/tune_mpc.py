"""Coordinate search of the MPC settings on a scene's **training** windows (never the evaluation ones).

    python -m agents.tools.tune_mpc --scene eth --episodes 200 \
        --policies mpc:constant_velocity mpc:social_implicit privileged

For each setting in turn, every value of its grid is tried with the others held at the current
best; the value with the highest mean success over ``--policies`` (fewest collisions breaking
ties) is kept. Episode i is ``reset(seed=seed + i, options={"window": "train"})``; the seeds start
at 10,000, disjoint from the evaluation's. Prints one line per trial and the chosen settings.
``--ray`` (``--num-cpus N``) runs each trial's episodes as Ray tasks, as ``evaluate.py --ray``
does (the same figures). ``--start KEY=VALUE ...`` starts the search (and the confirmation's
"start") from other settings than the defaults, e.g. the contingency planner:
``--start "second_speeds=[0.5,1.0]" contingency=true switch_steps=2``.

The chosen value is the best of many trials on the same episodes, so its gain is biased upward:
confirm it on other episodes before relying on it: ``--confirm-episodes N`` compares the start
and the chosen settings on N training episodes from ``--confirm-seed`` (docs/findings.md,
"Planner settings chosen on training windows rarely survive fresh episodes": a +0.017 gain on
2000 ETH episodes was gone on 800 fresh ones).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
from typing import Any

from agents.evaluate import SCENE_IDS
from agents.planners import MpcParams, MpcPlanner, mpc_params
from agents.specs import build
from agents.specs import planner_settings as parse_planner_set
from agents.stats import run_episodes, summarize

GRID: dict[str, tuple[Any, ...]] = {
    "safety_margin": (0.0, 0.05, 0.1, 0.2, 0.3),
    "risk_weight": (0.5, 1.0, 2.0, 4.0, 8.0),
    "risk_tau": (1.0, 2.0, 3.0, 5.0),
    "chance_threshold": (0.0, 0.05, 0.1, 0.2, 0.4),
    "chance_horizon": (0.8, 1.2, 2.0, 3.0),
    "progress_horizon": (1.0, 2.0, 4.0),
    "horizon_steps": (6, 9, 12),
}


CHUNK_EPISODES = 100  #: episodes per Ray task with ``--ray``


def _episodes(spec: str, scene: str, seeds: list[int], params: MpcParams) -> list[dict[str, float]]:
    """Episode metrics of one spec with ``params`` on the training windows of ``seeds``."""
    env, policy = build(spec, scene)
    cfg = env.unwrapped.cfg
    policy.planner = MpcPlanner(params, cfg.robot.radius, cfg.pedestrian_radius, cfg.robot.max_speed)
    results = run_episodes(env, policy, seeds, window="train")
    env.close()
    return results


def outcomes(specs: list[str], scene: str, params: MpcParams, seed: int, episodes: int,
             use_ray: bool = False) -> list[list[dict[str, float]]]:
    """Per spec, the episode metrics with ``params`` on the training windows of seeds ``seed ..
    seed + episodes - 1``, in seed order; ``use_ray``: chunks of the episodes as Ray tasks
    (:func:`agents.ray_tasks.shard_episodes`, the same figures as one process)."""
    if not use_ray:
        return [_episodes(spec, scene, list(range(seed, seed + episodes)), params) for spec in specs]
    from agents.ray_tasks import shard_episodes
    from agents.tools import tune_mpc as this  # by module name, also when run as a script (picklable)

    run = functools.partial(this._episodes, params=params)
    done = shard_episodes([(scene, spec) for spec in specs], seed, episodes, CHUNK_EPISODES, run,
                          progress=False)
    return [done[scene, spec][0] for spec in specs]


def score(specs: list[str], scene: str, params: MpcParams, episodes: int, seed: int,
          use_ray: bool = False) -> tuple[float, float]:
    """(mean success, mean collision) of ``specs`` with ``params`` on the training windows of
    seeds ``seed .. seed + episodes - 1`` (``use_ray``: as :func:`outcomes`)."""
    success = collision = 0.0
    per_spec = outcomes(specs, scene, params, seed, episodes, use_ray)
    for results in per_spec:
        s = summarize(results)
        success += s["success"] / len(specs)
        collision += s["collision"] / len(specs)
    return success, collision


def confirm(specs: list[str], scene: str, start: MpcParams, chosen: MpcParams, episodes: int,
            seed: int, use_ray: bool = False) -> list[dict[str, float]]:
    """Per spec, ``start`` against ``chosen`` on other training episodes than the search's:
    success rates, the episodes only the chosen / only the start succeeds in, exact McNemar p."""
    from agents.stats import mcnemar_exact

    a = outcomes(specs, scene, start, seed, episodes, use_ray)
    b = outcomes(specs, scene, chosen, seed, episodes, use_ray)
    rows = []
    for spec, ra, rb in zip(specs, a, b, strict=True):
        xa, xb = [int(r["success"]) for r in ra], [int(r["success"]) for r in rb]
        won, lost, p = mcnemar_exact(xb, xa)
        rows.append({"spec": spec, "start": sum(xa) / episodes, "chosen": sum(xb) / episodes,
                     "won": won, "lost": lost, "p": p})
    return rows


def main(argv: list[str] | None = None) -> MpcParams:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", choices=sorted(SCENE_IDS), default="eth")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=10_000)
    ap.add_argument("--policies", nargs="+", default=["mpc:constant_velocity", "mpc:social_implicit"])
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--ray", action="store_true",
                    help=f"run each trial's episodes as Ray tasks of {CHUNK_EPISODES} (same figures)")
    ap.add_argument("--num-cpus", type=int, default=None, help="--ray, local Ray: CPUs (default all)")
    ap.add_argument("--confirm-episodes", type=int, default=0,
                    help="then compare the start and the chosen settings on this many other "
                    "training episodes (paired; 0: skip)")
    ap.add_argument("--confirm-seed", type=int, default=20_000, help="first seed of those episodes")
    ap.add_argument("--start", nargs="*", default=[], metavar="KEY=VALUE",
                    help="MpcParams settings the search starts from (values read as YAML)")
    args = ap.parse_args(argv)
    start = mpc_params(parse_planner_set(args.start, "--start"), "--start")
    if args.confirm_episodes and args.confirm_seed < args.seed + args.episodes and \
            args.confirm_seed + args.confirm_episodes > args.seed:
        raise SystemExit("--confirm-seed: the confirmation episodes overlap the search's")
    if args.ray:
        from agents.ray_tasks import init_ray

        init_ray(None, args.num_cpus)
    best = start
    best_score = score(args.policies, args.scene, best, args.episodes, args.seed, args.ray)
    print(f"start {best} -> success {best_score[0]:.3f} collision {best_score[1]:.3f}", flush=True)
    for _ in range(args.rounds):
        for key, values in GRID.items():
            for value in values:
                if getattr(best, key) == value:
                    continue
                trial = dataclasses.replace(best, **{key: value})
                s = score(args.policies, args.scene, trial, args.episodes, args.seed, args.ray)
                print(f"{key}={value}: success {s[0]:.3f} collision {s[1]:.3f}", flush=True)
                if (s[0], -s[1]) > (best_score[0], -best_score[1]):
                    best, best_score = trial, s
            print(f"-> {key}={getattr(best, key)} (success {best_score[0]:.3f})", flush=True)
    print(f"chosen: {best}")
    if args.confirm_episodes:
        last = args.confirm_seed + args.confirm_episodes - 1
        for row in confirm(args.policies, args.scene, start, best, args.confirm_episodes,
                           args.confirm_seed, args.ray):
            print(f"confirm on seeds {args.confirm_seed}..{last}: {row['spec']}: start {row['start']:.3f}, "
                  f"chosen {row['chosen']:.3f} (chosen alone succeeds in {row['won']}, the start alone "
                  f"in {row['lost']}; exact McNemar p = {row['p']:.3f})", flush=True)
    return best


if __name__ == "__main__":
    main()
