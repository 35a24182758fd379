"""The shipped policy folders: the leaderboard's, named ``<scene>_<forecaster>_seed<k>``, each
recording its recipe, each loading (older pickled class names included) and acting as it did
when it was shipped."""

from __future__ import annotations

import hashlib
import re

import numpy as np
import pytest

from agents.files import POLICIES_DIR, load_yaml, recipe
from agents.specs import build, leaderboard_specs, load_ppo, policy_folders, read_config
from agents.stats import run_episodes

#: folder -> sha256 (first 16 hex digits) of its actions in evaluation episode 0 (replay), as shipped
ACTIONS_EPISODE_0 = {
    "eth_none_seed0": "ea2de69ffd966c5f",
    "eth_none_seed1": "e17e33a2b13d2ea3",
    "eth_social_implicit_seed0": "71eba7b05020aefb",
    "eth_social_implicit_seed1": "3c28394135aa9af4",
    "hotel_none_seed0": "262d7fe172ae0cd3",
    "hotel_none_seed1": "d9dbe11476b1719a",
    "hotel_social_implicit_seed0": "fb17aa60dd3beadf",
    "hotel_social_implicit_seed1": "cde330000ab6e55f",
    "univ_none_seed0": "ba83511e0bb05eca",
    "univ_none_seed1": "4a1d383fd5d3c37b",
    "univ_none_seed2": "7c2a1423771431fd",
    "univ_official_seed0": "61571354a33bd897",
    "univ_official_seed1": "89ab7633b1931018",
    "univ_official_seed2": "89c1c4698bfa4fe1",
    "zara1_none_seed0": "527b28336886d235",
    "zara1_social_implicit_seed0": "001c4ef0f291c9e9",
    "zara2_none_seed0": "f4efc6960b817d59",
    "zara2_social_implicit_seed0": "05c35df79c515de5",
}
NAME = re.compile(r"(eth|hotel|univ|zara1|zara2)_(social_implicit|official|none)_seed[0-9]+")


def test_the_shipped_folders_are_the_leaderboards_and_name_their_recipe() -> None:
    folders = policy_folders()
    assert sorted(p.name for p in folders) == sorted(ACTIONS_EPISODE_0)
    for folder in folders:
        scene, forecaster = NAME.fullmatch(folder.name).groups()
        cfg = read_config(folder)
        assert (cfg["scene"], cfg["pipeline"]["predictor"]["type"]) == (scene, forecaster)
        assert folder.name.endswith(f"_seed{cfg['seed']}")
        entry = recipe(cfg["recipe"], cfg["env_id"], forecaster)
        assert cfg["timesteps"] == entry["n_timesteps"], folder.name
        assert cfg["hyperparams"]["learning_rate"] == entry["learning_rate"], folder.name
        assert (cfg["pipeline"].get("planner") or {}) == entry["planner"], folder.name
        assert cfg["pipeline"]["actions"] == "candidates" and cfg["pipeline"]["planner_costs"]
        assert cfg["policy"] == "agents.ppo.planner_scored:PlannerScoredPolicy"
        assert "scored_fan" in load_yaml(folder / "config.yml")  # the older names, read as today's
    with pytest.raises(ValueError, match="recipe 'nope'"):
        recipe("nope", "CrowdNav-ETH-v0", "none")


def test_the_leaderboard_rows() -> None:
    eth = leaderboard_specs("eth")
    assert eth[:7] == ["stand_still", "goal", "orca", "mpc:constant_velocity", "mpc:social_implicit",
                       "mpc:ground_truth", "privileged"]
    assert [p.rsplit("/", 1)[-1] for p in eth[7:]] == [
        "eth_none_seed0", "eth_none_seed1", "eth_social_implicit_seed0", "eth_social_implicit_seed1"]
    assert len(leaderboard_specs()) == 7 + len(ACTIONS_EPISODE_0)


class _Recorder:
    def __init__(self, policy: object) -> None:
        self.policy, self.actions = policy, []

    def predict(self, *args: object, **kwargs: object) -> tuple:
        action, state = self.policy.predict(*args, **kwargs)
        self.actions.append(np.asarray(action).tobytes())
        return action, state


def test_every_shipped_model_loads_under_the_new_class_names() -> None:
    from agents.ppo.encoder import PedestrianEncoder
    from agents.ppo.planner_scored import PlannerScoredPolicy

    for folder in policy_folders():  # pickled as agents.scored_fan.PlannerScoredFanPolicy
        model = load_ppo(folder / "model.zip")
        assert type(model.policy) is PlannerScoredPolicy, folder.name
        assert type(model.policy.pi_features_extractor) is PedestrianEncoder, folder.name


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
@pytest.mark.parametrize("name", sorted(ACTIONS_EPISODE_0))
def test_every_shipped_policy_acts_as_shipped(name: str) -> None:
    folder = POLICIES_DIR / name
    env, policy = build(str(folder), read_config(folder)["scene"])
    recorder = _Recorder(policy)
    run_episodes(env, recorder, [0])
    env.close()
    assert hashlib.sha256(b"".join(recorder.actions)).hexdigest()[:16] == ACTIONS_EPISODE_0[name]
