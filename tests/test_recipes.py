"""The recipes of ``agents/hyperparams/ppo.yml``: what ``agents/train_ppo.py`` resolves to, with
and without flags (settings only: nothing is trained)."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents.common import POLICIES_DIR, load_yaml, save_yaml
from agents.train_ppo import (
    HYPERPARAMS,
    RUN_KEYS,
    SCORED_POLICY,
    load_hyperparams,
    parse_args,
    resolve_run,
    scored_fan_settings,
)

ROOT = Path(__file__).resolve().parents[1]
#: the shipped ETH policies with forecasts whose recipe the main job trains (seeds 0 and 1)
HEADLINE_ETH = ("eth_social_implicit_scored_tuned_s6", "eth_social_implicit_scored_tuned_s6_seed1")


@pytest.mark.parametrize("name", HEADLINE_ETH)
def test_no_flags_train_the_recipe_of_the_shipped_eth_policy(name: str) -> None:
    """``python agents/train_ppo.py`` (and ``scripts/train.sh``) with no flags resolves to every
    setting that the shipped policy's ``config.yml`` records, its seed-0 run included."""
    run = resolve_run(parse_args([]))
    shipped = load_yaml(POLICIES_DIR / name / "config.yml")
    assert run.env_id == shipped["env_id"] == "CrowdNav-ETH-v0"
    assert run.hp["recipe"] == "planner_scored"
    assert {k: v for k, v in run.hp.items() if k not in RUN_KEYS} == shipped["hyperparams"]
    assert run.pipeline == shipped["pipeline"]
    assert SCORED_POLICY == shipped["policy"]
    assert scored_fan_settings(run.hp, run.pipeline) == shipped["scored_fan"]
    assert run.pretrain is None and shipped["pretrain"] is None
    assert run.critic_warmup == shipped["critic_warmup"]
    assert run.memo == shipped["memo_forecasts"]
    assert (run.timesteps, run.n_envs, run.eval_freq, run.eval_episodes) == (
        shipped["timesteps"], shipped["n_envs"], shipped["eval_freq"], shipped["n_eval_episodes"])


def test_the_main_job_passes_no_flags_of_its_own() -> None:
    lines = (ROOT / "scripts" / "train.sh").read_text().splitlines()
    assert lines[-1] == 'python agents/train_ppo.py "$@"'


def test_recipe_flag_picks_another_recipe_without_the_scene_settings_of_the_default() -> None:
    run = resolve_run(parse_args(["--recipe", "behaviour_cloning"]))
    assert run.hp["recipe"] == "behaviour_cloning"
    assert run.actions == "continuous" and not run.planner_costs and "planner" not in run.pipeline
    assert run.pretrain is not None and run.pretrain.expert == "mpc"
    assert run.hp["learning_rate"] == "lin_3.0e-4"
    hotel = resolve_run(parse_args(["--env", "CrowdNav-Hotel-v0"]))  # an id naming no recipe
    assert hotel.hp["recipe"] == "behaviour_cloning"


def test_planner_set_goes_on_top_of_the_recipes_planner_settings() -> None:
    run = resolve_run(parse_args(["--planner-set", "safety_margin=0.3"]))
    assert run.pipeline["planner"] == {"safety_margin": 0.3, "chance_threshold": 0.0}


def test_layers_merge_in_order_and_bad_names_are_errors(tmp_path: Path) -> None:
    table = load_yaml(HYPERPARAMS)
    table["CrowdNav-Hotel-v0"] = {"recipe": "planner_scored", "n_epochs": 3,
                                  "planner_scored": {"n_epochs": 4, "planner": {"safety_margin": 0.1}},
                                  "behaviour_cloning": {"gamma": 0.5}}
    path = tmp_path / "ppo.yml"
    save_yaml(table, path)
    hp = load_hyperparams("CrowdNav-Hotel-v0", path)
    assert hp["recipe"] == "planner_scored" and hp["n_epochs"] == 4 and hp["gamma"] == 0.99
    assert hp["planner"] == {"safety_margin": 0.1} and hp["learning_rate"] == "lin_1.0e-4"
    bc = load_hyperparams("CrowdNav-Hotel-v0", path, recipe="behaviour_cloning")
    assert bc["n_epochs"] == 3 and bc["gamma"] == 0.5 and bc["planner"] == {}
    with pytest.raises(ValueError, match="no recipe 'plain'"):
        load_hyperparams("CrowdNav-ETH-v0", recipe="plain")
    table["CrowdNav-Hotel-v0"] = {"planner_scored": {"planner": {"safety_marg": 0.1}}}
    save_yaml(table, path)
    with pytest.raises(ValueError, match="hyperparameter planner.safety_marg"):
        resolve_run(parse_args(["--env", "CrowdNav-Hotel-v0", "--recipe", "planner_scored",
                                "--hyperparams", str(path)]))
