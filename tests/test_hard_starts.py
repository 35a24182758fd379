"""Hard training starts (agents/hard_starts.py): a share of the training resets restarts listed
episodes of the training windows; seeded resets and the env checkers are unaffected."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import crowdenv  # noqa: F401
from agents.hard_starts import HardStarts, load_hard_seeds

SEEDS = [10_003, 10_011, 10_042]


def _positions(obs: dict) -> np.ndarray:
    return np.asarray(obs["pedestrians"]).copy()


@pytest.mark.usefixtures("real_data")
def test_every_unseeded_reset_is_a_listed_episode_with_share_one() -> None:
    plain = gym.make("CrowdNav-ETH-v0", predictor="none")
    env = HardStarts(gym.make("CrowdNav-ETH-v0", predictor="none"), SEEDS, share=1.0)
    env.reset(seed=7)
    for _ in range(4):
        obs, _ = env.reset()
        assert env.last_hard in SEEDS
        ref, _ = plain.reset(seed=env.last_hard)
        np.testing.assert_array_equal(_positions(obs), _positions(ref))
        np.testing.assert_array_equal(obs["robot"], ref["robot"])
    env.reset(seed=3)
    assert env.last_hard is None  # a seeded reset is the env's own


@pytest.mark.usefixtures("real_data")
def test_share_zero_is_the_plain_env_and_the_draws_follow_the_seed() -> None:
    plain = gym.make("CrowdNav-ETH-v0", predictor="none")
    none = HardStarts(gym.make("CrowdNav-ETH-v0", predictor="none"), SEEDS, share=0.0)
    for env in (plain, none):
        env.reset(seed=5)
    for _ in range(3):
        a, _ = plain.reset()
        b, _ = none.reset()
        assert none.last_hard is None
        np.testing.assert_array_equal(a["robot"], b["robot"])

    def draws(seed: int) -> list[int | None]:
        env = HardStarts(gym.make("CrowdNav-ETH-v0", predictor="none"), SEEDS, share=0.5)
        env.reset(seed=seed)
        out = []
        for _ in range(12):
            env.reset()
            out.append(env.last_hard)
        return out

    first = draws(1)
    assert first == draws(1) and first != draws(2)
    assert any(d is None for d in first) and any(d is not None for d in first)


@pytest.mark.usefixtures("real_data")
def test_hard_starts_env_passes_the_checkers(check_wrapped_env) -> None:  # noqa: ANN001
    check_wrapped_env(HardStarts(gym.make("CrowdNav-ETH-v0", predictor="none"), SEEDS, share=0.5))


def test_bad_lists_and_shares_are_refused(tmp_path) -> None:  # noqa: ANN001
    env = object()
    with pytest.raises(ValueError, match="empty"):
        HardStarts(env, [], 0.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="share"):
        HardStarts(env, SEEDS, 1.5)  # type: ignore[arg-type]
    good, bad = tmp_path / "good.json", tmp_path / "bad.json"
    good.write_text(json.dumps({"seeds": SEEDS, "scene": "eth"}))
    bad.write_text(json.dumps({"seeds": [1, -2]}))
    assert load_hard_seeds(good) == SEEDS
    with pytest.raises(ValueError, match="bad.json"):
        load_hard_seeds(bad)
