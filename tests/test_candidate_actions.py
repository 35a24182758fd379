"""Candidate actions (agents/ppo/candidate_actions.py): a categorical policy over the MPC's
candidate velocities, cloned by classification; and the warm start's agreement measure."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.planners.mpc import MpcParams, candidate_velocities
from agents.ppo.candidate_actions import (
    CandidateActions,
    action_mode,
    candidate_actions,
    nearest_candidate,
    straight_ahead,
)
from agents.ppo.imitation import Dataset, PretrainConfig, executed_actions, fit, policy_targets
from agents.ppo.pipeline import make_env, pipeline_for


def test_candidates_are_the_mpc_candidates_over_max_speed() -> None:
    fan = candidate_actions()
    p = MpcParams()
    assert fan.shape == (1 + len(p.speeds) * p.headings, 2) and fan.dtype == np.float32
    np.testing.assert_allclose(fan * 1.5, candidate_velocities(p, 1.5), rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(fan[0], [0.0, 0.0])  # index 0 stands still
    assert np.all(np.abs(fan) <= 1.0)
    np.testing.assert_array_equal(nearest_candidate(fan), np.arange(len(fan)))
    # a label off the candidates goes to its nearest candidate: straight ahead at full speed
    straight = int(np.argmax(fan[:, 0]))
    assert nearest_candidate(np.array([[0.97, 0.01]]))[0] == straight
    with pytest.raises(ValueError, match="actions"):
        nearest_candidate(np.array([[np.nan, 0.0]]))


def test_candidate_targets_and_executed_actions_round_trip() -> None:
    fan = candidate_actions()
    idx = np.array([0, 5, 40, 96])
    targets = policy_targets({}, fan[idx], discrete=True)
    np.testing.assert_array_equal(targets, idx)
    np.testing.assert_array_equal(executed_actions({}, targets, discrete=True), fan[idx])
    np.testing.assert_allclose(executed_actions({}, np.array([[0.1, 2.0], [-3.0, 0.5]])),
                               [[0.1, 1.0], [-1.0, 0.5]])  # continuous: clipped


def test_action_modes_and_the_older_name() -> None:
    with pytest.raises(ValueError, match="actions"):
        pipeline_for("none", actions="discrete")
    assert pipeline_for("none", actions="candidates")["actions"] == "candidates"
    assert action_mode("fan") == "candidates"  # the name older config.yml files use
    with pytest.raises(ValueError, match="'fans'"):
        action_mode("fans")
    assert "actions" not in pipeline_for("none")  # the default stays as it was stored before


@pytest.mark.usefixtures("real_data")
def test_candidate_env_executes_the_candidate_and_passes_the_checkers(check_wrapped_env) -> None:  # noqa: ANN001
    env = make_env("CrowdNav-ETH-v0", pipeline_for("none", actions="candidates"), "train")
    assert env.action_space == gym.spaces.Discrete(len(candidate_actions()))
    check_wrapped_env(env)
    # index i drives exactly like the continuous action fan[i]
    raw = gym.make("CrowdNav-ETH-v0", config={"predictor": {"type": "none"}, "window": "train"})
    env.reset(seed=3)
    raw.reset(seed=3)
    for i in (12, 0, 50, 96, 7):
        env.step(i)
        raw.step(candidate_actions()[i])
        np.testing.assert_array_equal(env.unwrapped.world.robot_position, raw.unwrapped.world.robot_position)
    for bad in (97, -1, 2.5, np.array([1, 2])):
        with pytest.raises(ValueError, match="candidate action"):
            env.step(bad)


@pytest.mark.usefixtures("real_data")
def test_fan_actions_need_a_holonomic_robot() -> None:
    env = gym.make("CrowdNav-ETH-v0", robot={"kinematics": "unicycle"})
    with pytest.raises(ValueError, match="holonomic"):
        CandidateActions(env)


def test_fit_classifies_the_fan_index() -> None:
    """A known answer: a fan index that is a fixed function of the observation is learnt by
    cross-entropy (the loss falls by far, the argmax matches), and only the actor moves."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import DummyVecEnv

    from tests.test_warm_start import _space, toy_env

    Toy = toy_env(_space(False), gym.spaces.Discrete(len(candidate_actions())))
    torch.manual_seed(0)
    model = PPO("MultiInputPolicy", DummyVecEnv([Toy]), device="cpu", seed=0,
                policy_kwargs={"share_features_extractor": False})
    rng = np.random.default_rng(0)
    obs = {k: rng.uniform(-1, 1, (2048, s.shape[0])).astype(np.float32)
           for k, s in _space(False).spaces.items()}
    obs["pedestrian_mask"] = (obs["pedestrian_mask"] > 0).astype(np.float32)
    labels = np.where(obs["robot"][:, :1] > 0, 3, 60).repeat(1, 1).reshape(-1)  # two classes
    data = Dataset()
    data.add(obs, labels.astype(np.int64))
    assert data.arrays()[1].dtype == np.int64
    critic = {k: v.clone() for k, v in model.policy.state_dict().items() if "value" in k or "vf_" in k}
    first = fit(model.policy, data, PretrainConfig(epochs=1), rng)
    last = fit(model.policy, data, PretrainConfig(epochs=20), rng)
    assert last < 0.1 * first, (first, last)
    pred, _ = model.policy.predict(obs, deterministic=True)
    assert np.mean(pred == labels) > 0.95
    after = model.policy.state_dict()
    assert critic and all(torch.equal(after[k], v) for k, v in critic.items())


@pytest.mark.usefixtures("real_data")
def test_collection_measures_the_learners_agreement_with_the_expert() -> None:
    """A learner that always goes straight at the goal at full speed agrees with the expert on
    every step where the expert does too, so agreement = (1 - avoiding) + avoiding x
    agreement_avoiding with agreement >= 1 - avoiding; the fan targets are indices."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.ppo.imitation import collect, labelled_env_factory

    straight = int(np.argmax(candidate_actions()[:, 0]))
    np.testing.assert_array_equal(straight_ahead(), [1.0, 0.0])

    class Straight:
        def predict(self, obs, deterministic=True):  # noqa: ANN001, ANN201
            return np.full(len(obs["robot"]), straight), None

    pipe = pipeline_for("constant_velocity", actions="candidates")
    vec = DummyVecEnv([labelled_env_factory("CrowdNav-ETH-v0", pipe, "mpc", "train") for _ in range(2)])
    vec.seed(1)
    obs = vec.reset()
    labels = np.stack([i["expert_action"] for i in vec.reset_infos]).astype(np.float32)
    data = Dataset()
    _, _, out = collect(vec, Straight(), 200, 0.0, np.random.default_rng(0), data, obs, labels)
    vec.close()
    assert 0.0 < out["avoiding"] < 1.0
    assert out["agreement"] >= 1.0 - out["avoiding"] - 1e-9
    assert out["agreement"] == pytest.approx(
        1.0 - out["avoiding"] + out["avoiding"] * out["agreement_avoiding"])
    assert data.arrays()[1].dtype == np.int64 and data.arrays()[1].max() < len(candidate_actions())


@pytest.mark.slow
@pytest.mark.usefixtures("real_data")
def test_candidate_policy_trains_ships_and_evaluates(tmp_path) -> None:  # noqa: ANN001
    """``--actions candidates`` end to end: the warm start classifies (integer targets, no log
    std), the pipeline is recorded, the shipped folder rebuilds the env in ``evaluate.py`` and the label
    says what the policy is."""
    import csv

    from agents import train_ppo
    from agents.evaluate import episode_results
    from agents.files import load_yaml
    from agents.specs import policy_label
    from agents.tools.ship import ship

    run = train_ppo.main(["--recipe", "behaviour_cloning",
                          "--timesteps", "512", "--n-envs", "1", "--predictor", "constant_velocity",
                          "--actions", "candidates", "--pretrain-rounds", "2", "--pretrain-steps", "200",
                          "--critic-warmup", "1", "--eval-freq", "512", "--eval-episodes", "1",
                          "--out", str(tmp_path / "run"), "--no-progress"])
    cfg = load_yaml(run / "config.yml")
    assert cfg["pipeline"]["actions"] == "candidates"
    with open(run / "pretrain.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 and rows[0]["agreement"] == "nan"  # round 0: the expert drives
    assert 0.0 <= float(rows[1]["agreement"]) <= 1.0
    folder = ship(run, "final", name="eth_cv_candidates", root=tmp_path)
    assert policy_label(str(folder)).startswith("PPO (constant_velocity, seed 0, candidate actions")
    results = episode_results(str(folder), "eth", [0, 1])
    assert len(results) == 2
