"""The diagnostic oracle ``predictor.truth_for_observed``: people observed for the listed frame
counts get their recorded future instead of the forecast; everyone else keeps the forecast."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import crowdenv  # noqa: F401  (registers the envs)
from agents.specs import mpc_predictor, policy_label
from crowdenv.envs.forecasts import GroundTruthForecaster

ALL_COUNTS = list(range(1, 9))


def _steps(predictor: dict, seed: int, n: int):
    """The env's scene forecasts (columns, observed counts, samples) over ``n`` steps of a fixed
    action sequence."""
    env = gym.make("CrowdNav-ETH-v0", config={"predictor": predictor})
    env.reset(seed=seed, options={"window": "eval"})
    u = env.unwrapped
    out = []
    for _ in range(n):
        _, observed = u._forecaster_inputs(u._scene_cols, u._scene_step)
        truth = GroundTruthForecaster(u.cfg.predictor.horizon).from_replay(
            u.world.track, u._scene_cols, u._scene_step, u.cfg.predictor.num_samples)
        out.append((u._scene_cols.copy(), observed, np.array(u._forecast), truth))
        _, _, term, trunc, _ = env.step(np.array([0.4, 0.0], dtype=np.float32))
        if term or trunc:
            break
    env.close()
    return out


def test_truth_for_some_counts_replaces_exactly_those_forecasts() -> None:
    plain = _steps({"type": "social_implicit"}, seed=5, n=25)
    oracle = _steps({"type": "social_implicit", "truth_for_observed": list(range(1, 8))}, seed=5, n=25)
    assert len(plain) == len(oracle)
    short = full = 0
    for (cols, observed, forecast, _), (cols2, observed2, told, truth) in zip(plain, oracle, strict=True):
        np.testing.assert_array_equal(cols, cols2)
        np.testing.assert_array_equal(observed, observed2)
        is_short = observed < 8
        np.testing.assert_array_equal(told[is_short], truth[is_short])  # the recorded future
        np.testing.assert_array_equal(told[~is_short], forecast[~is_short])  # the same draws as without
        short += int(is_short.sum())
        full += int((~is_short).sum())
    assert short > 0 and full > 0  # both kinds were checked


def test_a_truth_weight_scales_each_samples_error() -> None:
    """``truth_weight`` w: the told people's samples are truth + (1 - w) x (forecast - truth);
    everyone else keeps the forecast."""
    plain = _steps({"type": "social_implicit"}, seed=5, n=25)
    half = _steps({"type": "social_implicit", "truth_for_observed": [8], "truth_weight": 0.25},
                  seed=5, n=25)
    told_any = 0
    for (_, observed, forecast, _), (_, _, got, truth) in zip(plain, half, strict=True):
        full = observed >= 8
        want = truth[full] + np.float32(0.75) * (forecast[full] - truth[full])
        np.testing.assert_allclose(got[full], want, rtol=0, atol=1e-5)
        np.testing.assert_array_equal(got[~full], forecast[~full])
        told_any += int(full.sum())
    assert told_any > 0


def test_truth_for_every_count_is_the_ground_truth_observation() -> None:
    """Every count listed: the observation's forecast entries are those of ``type: ground_truth``."""
    envs = [gym.make("CrowdNav-ETH-v0", config={"predictor": p}) for p in (
        {"type": "social_implicit", "truth_for_observed": ALL_COUNTS}, {"type": "ground_truth"})]
    obs = [env.reset(seed=2, options={"window": "eval"})[0] for env in envs]
    for _ in range(10):
        np.testing.assert_array_equal(obs[0]["predictions"], obs[1]["predictions"])
        obs = [env.step(np.array([0.3, 0.1], dtype=np.float32))[0] for env in envs]
    for env in envs:
        env.close()


@pytest.mark.parametrize(("predictor", "message"), [
    ({"truth_for_observed": [0]}, "frame counts must be in 1..8"),
    ({"truth_for_observed": [9]}, "frame counts must be in 1..8"),
    ({"type": "none", "truth_for_observed": [8]}, "needs a forecaster"),
    ({"type": "ground_truth", "truth_for_observed": [8]}, "needs a forecaster"),
])
def test_truth_for_observed_is_checked(predictor: dict, message: str) -> None:
    with pytest.raises(ValueError, match=rf"predictor\.truth_for_observed: {message}"):
        gym.make("CrowdNav-ETH-v0", config={"predictor": predictor})


@pytest.mark.parametrize(("predictor", "message"), [
    ({"truth_for_observed": [8], "truth_weight": -0.1}, r"must be in \[0, 1\]"),
    ({"truth_for_observed": [8], "truth_weight": 1.5}, r"must be in \[0, 1\]"),
    ({"truth_weight": 0.5}, "set predictor.truth_for_observed too"),
])
def test_truth_weight_is_checked(predictor: dict, message: str) -> None:
    with pytest.raises(ValueError, match=rf"predictor\.truth_weight: .*{message}"):
        gym.make("CrowdNav-ETH-v0", config={"predictor": predictor})


def test_the_oracle_planner_specs() -> None:
    assert mpc_predictor("mpc:truth_short") == {"type": "social_implicit",
                                                "truth_for_observed": [1, 2, 3, 4, 5, 6, 7]}
    assert mpc_predictor("mpc:truth_full") == {"type": "social_implicit", "truth_for_observed": [8]}
    assert mpc_predictor("mpc:truth_once")["truth_for_observed"] == [1]
    assert mpc_predictor("mpc:truth_few")["truth_for_observed"] == [2, 3, 4, 5, 6, 7]
    assert policy_label("mpc:truth_once") == "MPC (social_implicit, true futures for people seen 1 frame)"
    assert policy_label("mpc:truth_short") == "MPC (social_implicit, true futures for people seen 1-7 frames)"
    assert policy_label("mpc:truth_full@safety_margin=0.2") == (
        "MPC (social_implicit, true futures for people seen 8 frames, safety_margin 0.2)")
    assert mpc_predictor("mpc:truth_full:0.75") == {
        "type": "social_implicit", "truth_for_observed": [8], "truth_weight": 0.75}
    assert policy_label("mpc:truth_full:0.75") == (
        "MPC (social_implicit, forecast errors x0.25 for people seen 8 frames)")
    with pytest.raises(ValueError, match=r"weight must be in \[0, 1\]"):
        mpc_predictor("mpc:truth_full:2")
    with pytest.raises(ValueError, match="is not a number"):
        mpc_predictor("mpc:truth_full:half")


POLICY = "agents/policies/eth_social_implicit_seed0"  # a shipped Social-Implicit PPO folder


def test_a_ppo_policy_with_the_oracle_in_its_observation() -> None:
    """``<folder>@truth_full``: the same model and pipeline, the env told the oracle's counts;
    its label and stored spec keep the suffix."""
    from stable_baselines3 import PPO

    from agents.evaluate import _relative
    from agents.specs import build, folder_spec, policy_scene

    assert folder_spec(f"{POLICY}@truth_short")[1] == {"truth_for_observed": [1, 2, 3, 4, 5, 6, 7]}
    assert folder_spec(f"{POLICY}@truth_full:0.5")[1] == {"truth_for_observed": [8], "truth_weight": 0.5}
    assert folder_spec(POLICY)[1] is None
    assert policy_scene(f"{POLICY}@truth_full") == "eth"
    assert policy_label(f"{POLICY}@truth_full") == (
        policy_label(POLICY)[:-1] + "; true futures for people seen 8 frames)")
    assert policy_label(f"{POLICY}@truth_full:0.5").endswith(
        "; forecast errors x0.5 for people seen 8 frames)")
    assert _relative(f"{POLICY}@truth_short") == f"{POLICY}@truth_short"
    env, model = build(f"{POLICY}@truth_full:0.5", "eth")
    plain_env, _ = build(POLICY, "eth")
    try:
        assert isinstance(model, PPO)
        assert env.unwrapped.cfg.predictor.truth_for_observed == (8,)
        assert env.unwrapped.cfg.predictor.truth_weight == 0.5
        assert plain_env.unwrapped.cfg.predictor.truth_for_observed == ()
        assert env.observation_space == plain_env.observation_space
    finally:
        env.close()
        plain_env.close()


@pytest.mark.parametrize(("spec", "message"), [
    (f"{POLICY}@truth_always", "takes one of"),
    (f"{POLICY}@truth_full:1.5", r"weight must be in \[0, 1\]"),
    ("agents/policies/eth_none_seed0@truth_full", "needs a social_implicit policy"),
])
def test_the_ppo_oracle_spec_is_checked(spec: str, message: str) -> None:
    from agents.specs import build

    with pytest.raises(ValueError, match=message):
        build(spec, "eth")
