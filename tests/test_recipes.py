"""The recipes of ``agents/hyperparams/``: what ``agents/train_ppo.py`` resolves to, with and
without flags (settings only: nothing is trained)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from agents.files import HYPERPARAMS_DIR, POLICIES_DIR, load_yaml, save_yaml
from agents.specs import read_config
from agents.train_ppo import (
    HYPERPARAMS,
    RUN_KEYS,
    SCORED_POLICY,
    load_hyperparams,
    parse_args,
    planner_scored_settings,
    resolve_run,
)

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(p.name for p in POLICIES_DIR.iterdir() if (p / "config.yml").is_file())


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_policy_is_its_recipe_resolved(name: str) -> None:
    """``python agents/train_ppo.py --env <id> --predictor <forecaster> --seed <k>`` resolves to
    every setting that the shipped folder's ``config.yml`` records."""
    shipped = read_config(POLICIES_DIR / name)
    forecaster = shipped["pipeline"]["predictor"]["type"]
    run = resolve_run(parse_args(["--env", shipped["env_id"], "--predictor", forecaster,
                                  "--seed", str(shipped["seed"])]))
    assert run.hp["recipe"] == shipped["recipe"] == "planner_scored"
    assert {k: v for k, v in run.hp.items() if k not in RUN_KEYS} == shipped["hyperparams"]
    assert run.pipeline == shipped["pipeline"]
    assert SCORED_POLICY == shipped["policy"]
    assert planner_scored_settings(run.hp, run.pipeline) == shipped["planner_scored"]
    assert run.pretrain is None and shipped["pretrain"] is None
    assert run.critic_warmup == shipped["critic_warmup"]
    assert run.memo == shipped["memo_forecasts"]
    assert (run.timesteps, run.n_envs, run.eval_freq, run.eval_episodes) == (
        shipped["timesteps"], shipped["n_envs"], shipped["eval_freq"], shipped["n_eval_episodes"])


def test_no_flags_train_the_shipped_eth_recipe_with_forecasts() -> None:
    run = resolve_run(parse_args([]))
    assert run.env_id == "CrowdNav-ETH-v0" and run.hp["recipe"] == "planner_scored"
    assert run.pipeline["predictor"]["type"] == "social_implicit"
    assert run.pipeline["planner"] == {"safety_margin": 0.2, "chance_threshold": 0.0}
    assert run.timesteps == 200_000 and run.hp["learning_rate"] == "lin_1.0e-4"


def test_the_main_job_passes_no_flags_of_its_own() -> None:
    lines = (ROOT / "scripts" / "train.sh").read_text().splitlines()
    assert lines[-1] == 'python agents/train_ppo.py "$@"'


def test_recipe_flag_picks_another_recipe() -> None:
    run = resolve_run(parse_args(["--recipe", "behaviour_cloning"]))
    assert run.hp["recipe"] == "behaviour_cloning"
    assert run.actions == "continuous" and not run.planner_costs and "planner" not in run.pipeline
    assert run.pretrain is not None and run.pretrain.expert == "mpc"
    assert run.hp["learning_rate"] == "lin_3.0e-4"


def test_planner_set_goes_on_top_of_the_recipes_planner_settings() -> None:
    run = resolve_run(parse_args(["--planner-set", "safety_margin=0.3"]))
    assert run.pipeline["planner"] == {"safety_margin": 0.3, "chance_threshold": 0.0}


def test_layers_merge_in_order_and_bad_names_are_errors(tmp_path: Path) -> None:
    table = load_yaml(HYPERPARAMS)
    table["CrowdNav-Hotel-v0"] = {"recipe": "behaviour_cloning", "n_epochs": 3}
    path = tmp_path / "ppo.yml"
    save_yaml(table, path)
    shutil.copyfile(HYPERPARAMS_DIR / "planner_scored.yml", tmp_path / "planner_scored.yml")
    bc = load_hyperparams("CrowdNav-Hotel-v0", path, forecaster="none")
    assert bc["recipe"] == "behaviour_cloning" and bc["n_epochs"] == 3 and bc["gamma"] == 0.99
    scored = load_hyperparams("CrowdNav-Hotel-v0", path, recipe="planner_scored", forecaster="none")
    assert scored["n_epochs"] == 3 and scored["n_timesteps"] == 100_000 and scored["planner"] == {}
    untuned = load_hyperparams("CrowdNav-Hotel-v0", path, recipe="planner_scored",
                               forecaster="constant_velocity")  # no tuning entry: the recipe's settings
    assert untuned["n_timesteps"] == 200_000 and untuned["actions"] == "candidates"
    with pytest.raises(ValueError, match="no recipe 'plain'"):
        load_hyperparams("CrowdNav-ETH-v0", recipe="plain")
    tuning = load_yaml(tmp_path / "planner_scored.yml")
    tuning["CrowdNav-Hotel-v0"]["none"]["planner"] = {"safety_marg": 0.1}
    save_yaml(tuning, tmp_path / "planner_scored.yml")
    with pytest.raises(ValueError, match="hyperparameter planner.safety_marg"):
        resolve_run(parse_args(["--env", "CrowdNav-Hotel-v0", "--predictor", "none", "--recipe",
                                "planner_scored", "--hyperparams", str(path)]))
