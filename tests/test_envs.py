"""Every registered id: env checkers (warnings as errors), determinism, spaces, pickling, vector envs."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import crowdenv
from crowdenv.envs import logical_shapes, unflatten

IDS = sorted(crowdenv.ENV_IDS)
pytestmark = pytest.mark.usefixtures("real_data")


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_env_checker(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_env_checker(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, warn=True)


def _rollout(env: gym.Env, seed: int, steps: int) -> list:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    trace = [obs]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        trace.append((obs, reward, terminated, truncated, info["min_distance"]))
        if terminated or truncated:
            obs, _ = env.reset()
            trace.append(obs)
    return trace


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    if isinstance(a, tuple):
        return all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


@pytest.mark.parametrize("env_id", IDS)
def test_seeded_determinism_50_steps(env_id: str) -> None:
    first = _rollout(gym.make(env_id), seed=7, steps=50)
    second = _rollout(gym.make(env_id), seed=7, steps=50)
    assert len(first) == len(second)
    assert all(_same(a, b) for a, b in zip(first, second, strict=True))
    other = _rollout(gym.make(env_id), seed=8, steps=50)
    assert not _same(first[0], other[0]), "different seeds should give different episodes"


@pytest.mark.parametrize("env_id", IDS)
def test_observations_inside_space(env_id: str) -> None:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(150):
        assert env.observation_space.contains(obs)
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-1.5, 1.5, 2))
        if terminated or truncated:
            obs, _ = env.reset()


def test_logical_shapes_and_predictor_none() -> None:
    env = gym.make("CrowdNav-ETH-v0", predictor="none")
    obs, _ = env.reset(seed=0)
    assert "predictions" not in obs
    cfg = env.unwrapped.cfg
    shaped = unflatten(obs, cfg)
    assert shaped["history"].shape == (10, 8, 2)
    summary = gym.make("CrowdNav-ETH-v0", predictor={"type": "constant_velocity", "summary": True})
    shapes = logical_shapes(summary.unwrapped.cfg)
    assert shapes["predictions"] == (10, 12, 20, 2) and shapes["prediction_cov"] == (10, 12, 3)
    obs, _ = summary.reset(seed=0)
    assert summary.observation_space.contains(obs)


def test_pickle_round_trip() -> None:
    env = gym.make("CrowdNav-Zara2-v0")
    env.reset(seed=5)
    for _ in range(3):
        env.step(np.array([0.5, 0.2]))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(10):
        a = env.step(np.array([1.0, 0.0]))
        b = clone.step(np.array([1.0, 0.0]))
        assert _same(a[0], b[0]) and a[1:4] == b[1:4]
        if a[2] or a[3]:
            break


def test_make_without_import() -> None:
    env = gym.make("crowdenv:CrowdNav-Hotel-v0")
    # no fixed step limit at registration: the env truncates itself at its config's time limit
    assert env.spec is not None and env.spec.max_episode_steps is None
    crowdenv.register_envs()  # idempotent


def test_sync_and_async_vector_envs() -> None:
    fns = [lambda: gym.make("CrowdNav-ETH-v0") for _ in range(2)]
    for vec_cls in (gym.vector.SyncVectorEnv, gym.vector.AsyncVectorEnv):
        vec = vec_cls(fns)
        obs, _ = vec.reset(seed=[1, 2])
        assert obs["robot"].shape == (2, 6)
        for _ in range(20):
            obs, reward, term, trunc, info = vec.step(np.ones((2, 2), dtype=np.float32) * [1, 0])
            assert vec.observation_space.contains(obs)
        vec.close()


def test_sb3_subproc_vec_env() -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    vec = make_vec_env("crowdenv:CrowdNav-ETH-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    obs = vec.reset()
    assert obs["predictions"].shape == (2, 10 * 12 * 20 * 2)
    for _ in range(10):
        obs, rewards, dones, infos = vec.step(np.tile([1.0, 0.0], (2, 1)))
    vec.close()


def test_render_rgb_array() -> None:
    env = gym.make("CrowdNav-Univ-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.array([1.0, 0.0]))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 3  # robot, people, goal are drawn


@pytest.mark.parametrize("env_id", IDS)
def test_each_env_forecasts_with_its_scene_held_out(env_id: str) -> None:
    env = gym.make(env_id)
    scene = crowdenv.ENV_IDS[env_id]
    assert env.unwrapped.cfg.predictor.type == "social_implicit"  # the default
    assert env.unwrapped.forecaster.name == f"ours-{scene}"
    obs, _ = env.reset(seed=0)
    assert obs["predictions"].shape == (10 * 12 * 20 * 2,)


def test_predictions_are_in_the_robot_frame() -> None:
    # a noise-free constant-velocity forecast has a known answer: extrapolate the history
    env = gym.make("CrowdNav-Univ-v0", predictor={"type": "constant_velocity", "noise_std": 0.0})
    obs, _ = env.reset(seed=1)
    for _ in range(3):
        obs, *_ = env.step(np.array([0.5, 0.5]))
    o = unflatten(obs, env.unwrapped.cfg)
    n = int(o["pedestrian_mask"].sum())
    assert n > 0
    hist = o["history"][:n]  # robot frame, current position last
    velocity = (hist[:, -1] - hist[:, -2]) / 0.4
    steps = np.arange(1, 13)[None, :, None] * 0.4
    expected = hist[:, -1][:, None, :] + velocity[:, None, :] * steps
    got = o["predictions"][:n]  # (n, 12, S, 2)
    np.testing.assert_allclose(got, np.repeat(expected[:, :, None, :], 20, axis=2), atol=1e-4)
    np.testing.assert_allclose(o["pedestrians"][:n, :2], hist[:, -1], atol=1e-5)


@pytest.mark.usefixtures("real_data")
def test_forecaster_comes_from_the_config(tmp_path) -> None:
    """The env builds its forecaster from predictor.weights / predictor.memoise (one factory)."""
    import shutil

    from crowdenv.envs.forecasts import MemoForecaster
    from predictor.inference import WEIGHTS_DIR

    copy = tmp_path / "mine.pt"
    shutil.copyfile(WEIGHTS_DIR / "hotel.pt", copy)
    env = gym.make("CrowdNav-ETH-v0", predictor={"weights": str(copy), "memoise": True})
    fc = env.unwrapped.forecaster
    assert isinstance(fc, MemoForecaster) and fc.inner.name == "ours-eth"
    default = gym.make("CrowdNav-ETH-v0").unwrapped.forecaster
    hist = np.cumsum(np.full((3, 8, 2), 0.3), axis=1)
    hotel = gym.make("CrowdNav-Hotel-v0").unwrapped.forecaster
    np.testing.assert_array_equal(fc.predict(hist, 4, np.random.default_rng(0)),
                                  hotel.predict(hist, 4, np.random.default_rng(0)))
    assert not np.array_equal(default.predict(hist, 4, np.random.default_rng(0)),
                              hotel.predict(hist, 4, np.random.default_rng(0)))
    with pytest.raises(ValueError, match="predictor.weights"):
        gym.make("CrowdNav-ETH-v0", predictor={"type": "constant_velocity", "weights": str(copy)})


@pytest.mark.usefixtures("real_data")
def test_every_predictor_type_makes_an_env_that_steps() -> None:
    """Each ``predictor.type`` goes through the env's forecaster call (same keyword contract)."""
    import typing

    from crowdenv.envs.config import PredictorType

    for kind in typing.get_args(PredictorType):
        env = gym.make("CrowdNav-ETH-v0", predictor={"type": kind})
        obs, _ = env.reset(seed=1, options={"window": "eval"})
        for _ in range(3):
            obs, *_ = env.step(np.array([0.5, 0.0]))
        assert env.observation_space.contains(obs), kind
