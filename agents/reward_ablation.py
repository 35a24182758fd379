"""Reward ablation on the training windows only: which collision penalty and discomfort term.

    python agents/reward_ablation.py --timesteps 100000 --out runs/reward_ablation

Every variant fine-tunes the same warm-started policy (the warm start ignores the reward: the
first variant's ``pretrained_model.zip``) with PPO under its reward, then runs ``--episodes``
deterministic episodes of the scenario's **training** windows with seeds ``ABLATION_SEED + i``
(disjoint from the training-time evaluations and from the benchmark table, which both use the
evaluation windows). Writes ``results.md`` and ``results.json`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from agents.common import RUNS_DIR

ABLATION_SEED = 2_000_000
#: variant name -> ``--env-set`` overrides of the scenario's ``reward`` section
VARIANTS: dict[str, list[str]] = {
    "default (collision -0.25, discomfort 0.5)": [],
    "collision -1.0": ["reward.collision=-1.0"],
    "no discomfort term": ["reward.discomfort_scale=0.0"],
    "collision -1.0, discomfort 2.0": ["reward.collision=-1.0", "reward.discomfort_scale=2.0"],
}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="CrowdNav-ETH-v0")
    ap.add_argument("--predictor", default="social_implicit")
    ap.add_argument("--timesteps", type=int, default=100_000, help="PPO env steps per variant")
    ap.add_argument("--episodes", type=int, default=200, help="training-window episodes per variant")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=RUNS_DIR / "reward_ablation")
    return ap.parse_args(argv)


def evaluate_on_training_windows(run: Path, episodes: int) -> dict[str, Any]:
    """Summary of the run's final model on ``episodes`` training-window episodes."""
    from stable_baselines3 import PPO

    from agents.common import load_yaml, make_env
    from agents.metrics import run_episodes, summarize

    cfg = load_yaml(run / "config.yml")
    bundled = run / "forecaster.pt"
    env = make_env(cfg["env_id"], cfg["pipeline"], "train",
                   forecaster_path=bundled if bundled.is_file() else None)
    model = PPO.load(run / "final_model.zip", device="cpu")
    seeds = range(ABLATION_SEED, ABLATION_SEED + episodes)
    return summarize(run_episodes(env, model, seeds, window="train"))


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    from agents import train_ppo

    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows, pretrained = [], None
    for i, (name, sets) in enumerate(VARIANTS.items()):
        run = args.out / f"variant{i}"
        train_args = ["--env", args.env, "--predictor", args.predictor, "--seed", str(args.seed),
                      "--timesteps", str(args.timesteps), "--out", str(run), "--no-progress"]
        for item in sets:
            train_args += ["--env-set", item]
        if pretrained is not None:
            train_args += ["--init-from", str(pretrained)]
        train_ppo.main(train_args)
        if pretrained is None and (run / "pretrained_model.zip").is_file():
            pretrained = run / "pretrained_model.zip"
        summary = evaluate_on_training_windows(run, args.episodes)
        rows.append({"variant": name, "env_set": sets, "run": run.name, **summary})
        print(f"{name}: success {summary['success']:.3f} collision {summary['collision']:.3f} "
              f"timeout {summary['timeout']:.3f}", flush=True)
    lines = ["| reward variant | success | collision | timeout | min dist [m] | intrusion |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['variant']} | {r['success']:.3f} | {r['collision']:.3f} | {r['timeout']:.3f} "
                     f"| {r['min_distance']:.2f} | {r['intrusion_ratio']:.2f} |")
    lines += ["", f"{args.env}, predictor {args.predictor}, {args.timesteps} PPO steps per variant from the "
              f"same warm start; {args.episodes} training-window episodes (seeds {ABLATION_SEED}...)."]
    (args.out / "results.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (args.out / "results.json").write_text(json.dumps(rows, indent=1, default=str), encoding="utf-8")
    print("\n".join(lines))
    return rows


if __name__ == "__main__":
    main()
