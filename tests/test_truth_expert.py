"""Warm-start experts that plan on other clouds than the env's own: ``mpc_ground_truth`` (the
observed pedestrians' true futures) and ``mpc_constant_velocity``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import crowdenv  # noqa: F401  (registers the envs)
from agents.planners import MpcPolicy
from agents.ppo.imitation import ExpertLabel
from agents.specs import mpc_predictor


@pytest.mark.parametrize("own_predictor", ["social_implicit", "none"])
def test_truth_expert_drives_exactly_like_mpc_ground_truth(own_predictor: str) -> None:
    """Whatever the env's own forecaster, following the expert's labels reproduces the episodes
    of ``mpc:ground_truth`` (agents/evaluate.py) action for action."""
    labelled = ExpertLabel(gym.make("CrowdNav-ETH-v0", config={"predictor": {"type": own_predictor}}),
                           "mpc_ground_truth")
    assert _labels_drive_like(labelled, "mpc:ground_truth", seeds=(0, 1)) > 20


def _labels_drive_like(labelled: ExpertLabel, spec: str, seeds: tuple[int, ...]) -> int:
    """Follow ``labelled``'s expert labels and check, step by step, that they are the actions of
    the planner ``spec`` (an ``mpc:<forecaster>`` of agents/evaluate.py) on the same episodes;
    returns the number of steps checked."""
    oracle_env = gym.make("CrowdNav-ETH-v0", config={"predictor": mpc_predictor(spec)})
    oracle = MpcPolicy(oracle_env.unwrapped.cfg)
    steps = 0
    for seed in seeds:
        ref_obs, _ = oracle_env.reset(seed=seed)
        _, info = labelled.reset(seed=seed)
        done = False
        while not done:
            ref_action = oracle.act(ref_obs)
            np.testing.assert_array_equal(info["expert_action"], ref_action)
            ref_obs, _, term, trunc, _ = oracle_env.step(ref_action)
            _, _, term2, trunc2, info = labelled.step(info["expert_action"])
            assert (term, trunc) == (term2, trunc2)
            done = term or trunc
            steps += 1
    oracle_env.close()
    labelled.close()
    return steps


def test_truth_forecast_holds_the_observed_futures() -> None:
    """The oracle's entries are the observation's own ones under a ``ground_truth`` predictor."""
    env = gym.make("CrowdNav-ETH-v0", config={"predictor": {"type": "ground_truth"}})
    obs, _ = env.reset(seed=3)
    for _ in range(5):
        truth = env.unwrapped.ground_truth_forecast()
        assert set(truth) <= set(obs)
        for key, value in truth.items():
            np.testing.assert_array_equal(value, obs[key])
        obs, *_ = env.step(np.zeros(2, dtype=np.float32))
    env.close()


def test_truth_forecast_needs_a_reset() -> None:
    env = gym.make("CrowdNav-ETH-v0")
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.ground_truth_forecast()


@pytest.mark.parametrize("own_predictor", ["social_implicit", "none"])
def test_cv_expert_without_noise_drives_exactly_like_mpc_constant_velocity(own_predictor: str) -> None:
    """With ``noise_std = 0`` (deterministic clouds) the expert's labels are the actions of
    ``mpc:constant_velocity:0`` on the same episodes, whatever the env's own forecaster."""
    labelled = ExpertLabel(gym.make("CrowdNav-ETH-v0", config={
        "predictor": {"type": own_predictor, "noise_std": 0.0}}), "mpc_constant_velocity")
    assert _labels_drive_like(labelled, "mpc:constant_velocity:0", seeds=(0, 4)) > 20


def test_cv_expert_labels_repeat_with_the_seed_and_leave_the_env_alone() -> None:
    """Noisy clouds: the same seed gives the same labels; the env's episode is the one it runs
    without the expert."""
    def run(expert: bool) -> tuple[list[np.ndarray], list[np.ndarray]]:
        env = gym.make("CrowdNav-ETH-v0", config={"predictor": {"type": "social_implicit"}})
        if expert:
            env = ExpertLabel(env, "mpc_constant_velocity")
        obs, info = env.reset(seed=7)
        labels, robots = [], []
        for _ in range(15):
            labels.append(info.get("expert_action"))
            robots.append(obs["robot"].copy())
            obs, _, term, trunc, info = env.step(np.array([0.5, 0.2], dtype=np.float32))
            if term or trunc:
                break
        env.close()
        return labels, robots

    labels_a, robots_a = run(True)
    labels_b, robots_b = run(True)
    _, robots_plain = run(False)
    np.testing.assert_array_equal(np.stack(labels_a), np.stack(labels_b))
    np.testing.assert_array_equal(np.stack(robots_a), np.stack(robots_plain))
    assert np.all(np.abs(np.stack(labels_a)) <= 1.0 + 1e-6)


def test_observed_forecast_is_the_env_forecast_for_the_same_forecaster() -> None:
    """A noise-free constant-velocity env's own entries are what ``observed_forecast`` gives."""
    from predictor.constant_velocity import ConstantVelocityPredictor

    env = gym.make("CrowdNav-ETH-v0", config={"predictor": {"type": "constant_velocity",
                                                             "noise_std": 0.0}})
    obs, _ = env.reset(seed=2)
    cv = ConstantVelocityPredictor(noise_std=0.0)
    for _ in range(5):
        entries = env.unwrapped.observed_forecast(cv, np.random.default_rng(0))
        for key, value in entries.items():
            np.testing.assert_array_equal(value, obs[key])
        obs, *_ = env.step(np.zeros(2, dtype=np.float32))
    env.close()
