"""The env's in-episode forecast metrics with ORCA driving (ORCA ignores forecasts, so every
forecaster is scored on the same paths): Social-Implicit (the shipped weights, or ``--weights``
files) and constant velocity, on the scene's evaluation episodes (docs/predictor.md, "In
episodes (ETH)").

    python scripts/episode_forecast_metrics.py --scene eth --weights runs/stage5w/eth.pt
"""

from __future__ import annotations

import argparse

import gymnasium as gym

import crowdenv  # noqa: F401  (registers the envs)
from agents.baselines import OrcaPolicy
from agents.stats import run_episodes, summarize
from crowdenv.ids import SCENE_ENV_IDS

KEYS = ("success", "pred_amd", "pred_amv", "pred_ade", "pred_fde")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="eth", choices=sorted(SCENE_ENV_IDS))
    ap.add_argument("--episodes", type=int, default=200, help="seeds 0 .. episodes - 1")
    ap.add_argument("--weights", nargs="*", default=[], help="further Social-Implicit weights files")
    a = ap.parse_args(argv)
    rows = [("social_implicit (shipped)", {"type": "social_implicit"})]
    rows += [(f"social_implicit ({w})", {"type": "social_implicit", "weights": w}) for w in a.weights]
    rows += [("constant_velocity", {"type": "constant_velocity"})]
    for name, predictor in rows:
        env = gym.make(SCENE_ENV_IDS[a.scene], config={"predictor": predictor})
        s = summarize(run_episodes(env, OrcaPolicy(env.unwrapped.cfg), range(a.episodes)))
        print(f"{name}: " + ", ".join(f"{k} {s[k]:.3f}" for k in KEYS), flush=True)


if __name__ == "__main__":
    main()
