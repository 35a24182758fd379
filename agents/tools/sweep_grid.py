"""The trials and baseline evaluations of a sweep grid (``python -m agents.tools.sweep``), in grid order."""

from __future__ import annotations

from typing import Any

from agents.evaluate import SCENE_IDS


def trial_name(scene: str, predictor: str, seed: int) -> str:
    return f"{scene}_{predictor}_seed{seed}"


def n_envs(train_args: list[str]) -> int:
    """Env processes per trial (``--n-envs``, default 1): the CPUs its Ray task declares."""
    from agents.train_ppo import parse_args as train_parse

    value = train_parse(train_args).n_envs
    if value is not None and int(value) < 1:
        raise SystemExit(f"--n-envs: a trial needs >= 1 env process (its declared CPUs), got {value}")
    return 1 if value is None else int(value)


def scene_seeds(grid: dict[str, Any], scene: str) -> list[int]:
    """The training seeds of ``scene``: the grid's ``scene_seeds`` entry, else its ``seeds``."""
    return [int(s) for s in (grid.get("scene_seeds") or {}).get(scene, grid["seeds"])]


def trial_specs(grid: dict[str, Any]) -> list[dict[str, Any]]:
    """One ``trial.yml`` content per (scene, predictor, seed), in grid order."""
    train_args = list(grid["train_args"])
    if "--n-envs" not in [a.split("=")[0] for a in train_args]:
        train_args += ["--n-envs", "1"]
    specs = []
    for scene in grid["scenes"]:
        for predictor in grid["predictors"]:
            for seed in scene_seeds(grid, scene):
                args = ["--env", SCENE_IDS[scene], "--predictor", predictor, "--seed", str(seed)]
                if grid["timesteps"] is not None:
                    args += ["--timesteps", str(int(grid["timesteps"]))]
                specs.append({
                    "name": trial_name(scene, predictor, int(seed)), "scene": scene, "predictor": predictor,
                    "seed": int(seed), "train_args": args + train_args,
                    "table": {"episodes": int(grid["table_episodes"]), "seed": int(grid["table_seed"])},
                })
    return specs


def baseline_specs(grid: dict[str, Any]) -> list[dict[str, Any]]:
    return [{"name": f"{scene}_{policy.replace(':', '-')}", "scene": scene, "policy": policy,
             "table": {"episodes": int(grid["table_episodes"]), "seed": int(grid["table_seed"])}}
            for scene in grid["scenes"] for policy in grid["baselines"]]
