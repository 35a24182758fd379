"""The native vector env (crowdenv.vector): Gymnasium's vector-env conventions for every id, and
the numbers of SyncVectorEnv over the same single envs for every forecaster and pedestrian model."""

from __future__ import annotations

import sys
import textwrap
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import batch_space

import crowdenv
from crowdenv.registration import OUT_OF_DATE_NOTICE
from crowdenv.vector import CrowdNavVectorEnv

pytestmark = pytest.mark.usefixtures("real_data")

ENV_ID = "CrowdNav-ETH-v0"
#: observation entries made from Social-Implicit samples: its batched matrix products sum in
#: another order than one scene's (BLAS blocks by the row count), so they agree to this [m, m^2]
SAMPLE_KEYS = ("predictions", "prediction_mean", "prediction_cov")
SAMPLE_ATOL = 1e-4
#: online forecast metrics computed from those samples: relative tolerance
METRIC_RTOL = 1e-5

PLUGIN = "vector_outside_forecaster"
PLUGIN_SOURCE = '''
"""A forecaster from outside: the last position plus noise from the caller's generator."""

import numpy as np


class Jitter:
    def predict(self, histories, num_samples, rng, observed=None):
        h = np.asarray(histories, dtype=np.float64)
        noise = rng.normal(0.0, 0.1, (len(h), 12, num_samples, 2))
        return (h[:, -1][:, None, None, :] + noise).astype(np.float32)


def make(split, **options):
    return Jitter()
'''


@pytest.fixture()
def plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """An outside forecaster importable from ``tmp_path`` for this test only; its import path."""
    (tmp_path / f"{PLUGIN}.py").write_text(textwrap.dedent(PLUGIN_SOURCE), encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield f"{PLUGIN}:make"
    sys.modules.pop(PLUGIN, None)


def _tolerant(path: str) -> tuple[float, float]:
    """(atol, rtol) of an entry: exact unless it is made from Social-Implicit samples."""
    key = path.rsplit("/", 1)[-1]
    if key in SAMPLE_KEYS:
        return SAMPLE_ATOL, 0.0
    if key.startswith("pred_") and key not in ("pred_count", "pred_dropped"):
        return 0.0, METRIC_RTOL
    return 0.0, 0.0


def assert_same(a: Any, b: Any, path: str = "", tolerant: bool = False) -> None:
    """``a`` equals ``b`` (nested dicts, arrays, object arrays): bit for bit, or with
    ``tolerant`` within :func:`_tolerant`'s tolerances where that names one."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), (path, set(a) ^ set(b))
        for key in a:
            assert_same(a[key], b[key], f"{path}/{key}", tolerant)
        return
    if isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for x, y in zip(a, b, strict=True):
            assert_same(x, y, path, tolerant)
        return
    if a is None or isinstance(a, str):
        assert a == b, (path, a, b)
        return
    x, y = np.asarray(a), np.asarray(b)
    assert x.shape == y.shape and x.dtype == y.dtype, (path, x.shape, y.shape, x.dtype, y.dtype)
    if x.dtype == object:
        for u, v in zip(x.reshape(-1), y.reshape(-1), strict=True):
            assert_same(u, v, path, tolerant)
        return
    atol, rtol = _tolerant(path) if tolerant else (0.0, 0.0)
    if atol or rtol:
        np.testing.assert_allclose(x, y, atol=atol, rtol=rtol, err_msg=path)
    else:
        np.testing.assert_array_equal(x, y, err_msg=path)


PREDICTORS = ["none", "constant_velocity", "social_implicit", "official", "ground_truth", "plugin",
              "memoised"]


@pytest.mark.parametrize("pedestrians", ["replay", "reactive"])
@pytest.mark.parametrize("predictor", PREDICTORS)
def test_same_numbers_as_sync_vector_env(
    predictor: str, pedestrians: str, request: pytest.FixtureRequest
) -> None:
    """Same seeds and actions: the observations, rewards, terminations, truncations and infos of
    SyncVectorEnv over the same single envs, across autoresets (6 s episodes, some ending
    early); bit for bit except Social-Implicit's samples (:data:`SAMPLE_ATOL`)."""
    kind: Any = request.getfixturevalue("plugin") if predictor == "plugin" else predictor
    if predictor == "memoised":  # the training-speed memo: one per env, misses forecast together
        kind = {"type": "social_implicit", "memoise": True}
    kwargs = {"predictor": kind, "pedestrians": {"model": pedestrians}, "time_limit": 6.0}
    n = 3
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=OUT_OF_DATE_NOTICE, category=DeprecationWarning)
        vec = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
        ref = SyncVectorEnv([lambda: gym.make(ENV_ID, **kwargs) for _ in range(n)])
        tolerant = predictor in ("social_implicit", "official", "memoised")
        assert_same(vec.reset(seed=11), ref.reset(seed=11), "reset", tolerant)
        rng = np.random.default_rng(5)
        ended = 0
        for t in range(40):
            action = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
            got, want = vec.step(action), ref.step(action)
            assert_same(got, want, f"step {t}", tolerant)
            ended += int(np.sum(got[2] | got[3]))
    assert ended >= n, "the run should cross autoresets"
    vec.close()
    ref.close()


def test_noise_of_an_env_does_not_depend_on_the_others() -> None:
    """Env 0's forecasts are the same alone, beside one env, or beside five."""
    first = []
    for n in (1, 2, 6):
        vec = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                           predictor="constant_velocity")
        obs, _ = vec.reset(seed=[4] + list(range(100, 100 + n - 1)))
        seen = [obs["predictions"][0]]
        for _ in range(5):
            obs, *_ = vec.step(np.zeros((n, 2), dtype=np.float32))
            seen.append(obs["predictions"][0])
        first.append(np.stack(seen))
        vec.close()
    np.testing.assert_array_equal(first[0], first[1])
    np.testing.assert_array_equal(first[0], first[2])


def check_batched_info(info: dict[str, Any], n: int) -> None:
    """Every entry of a batched info has ``n`` values and a bool ``_`` mask (nested dicts too)."""
    for key, value in info.items():
        if key.startswith("_"):
            continue
        mask = info[f"_{key}"]
        assert mask.dtype == np.bool_ and mask.shape == (n,), key
        if isinstance(value, dict):
            check_batched_info(value, n)
        else:
            assert len(value) == n, key


def check_vector_env(vec: gym.vector.VectorEnv, seed: int = 0, steps: int = 30) -> None:
    """Gymnasium's vector-env conventions: batched spaces, outputs in them with the batched
    dtypes, seeded determinism, returned data not reused, ``_``-masked infos."""
    n = vec.num_envs
    assert vec.observation_space == batch_space(vec.single_observation_space, n)
    assert vec.action_space == batch_space(vec.single_action_space, n)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = vec.reset(seed=seed)
    assert obs in vec.observation_space
    check_batched_info(info, n)
    again, _ = vec.reset(seed=seed)
    assert_same(obs, again, "reset determinism")
    vec.action_space.seed(seed)
    for _ in range(steps):
        obs2, rew, term, trunc, info = vec.step(vec.action_space.sample())
        assert obs2 in vec.observation_space
        assert rew.shape == (n,) and rew.dtype == np.float64
        assert term.shape == trunc.shape == (n,) and term.dtype == trunc.dtype == np.bool_
        check_batched_info(info, n)
        assert not any(np.shares_memory(obs[k], obs2[k]) for k in obs), "observations reused"
        obs = obs2


@pytest.mark.parametrize("env_id", list(crowdenv.ENV_IDS))
def test_make_vec_passes_vector_checks(env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=OUT_OF_DATE_NOTICE, category=DeprecationWarning)
        vec = gym.make_vec(env_id, num_envs=16, vectorization_mode="vector_entry_point")
        assert isinstance(vec.unwrapped, CrowdNavVectorEnv)
        assert vec.unwrapped.spec is not None and vec.unwrapped.spec.id == env_id
        check_vector_env(vec, seed=1, steps=12 if env_id == ENV_ID else 4)
    vec.close()


def test_episode_metrics_of_every_finished_episode() -> None:
    """Every ended episode's info carries its ``episode_metrics``, masked to the envs that ended."""
    vec = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point",
                       predictor="none", time_limit=2.0)
    vec.reset(seed=0)
    for _ in range(6):
        _, _, term, trunc, info = vec.step(np.zeros((4, 2), dtype=np.float32))
        done = term | trunc
        if done.any():
            np.testing.assert_array_equal(info["_episode_metrics"], done)
            for i in np.flatnonzero(done):
                assert info["episode_metrics"]["steps"][i] >= 1
    vec.close()


def test_same_step_autoreset_and_reset_mask() -> None:
    """Same-step autoreset: final observation and info under ``final_obs``/``final_info``, the
    reset observation returned (as SyncVectorEnv's); ``reset_mask`` resets only those envs."""
    kwargs = {"predictor": "constant_velocity", "time_limit": 2.0}
    mode = AutoresetMode.SAME_STEP
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                       autoreset_mode=mode, **kwargs)
    ref = SyncVectorEnv([lambda: gym.make(ENV_ID, **kwargs) for _ in range(2)], autoreset_mode=mode)
    assert_same(vec.reset(seed=2), ref.reset(seed=2))
    for t in range(8):
        action = np.full((2, 2), 0.3, dtype=np.float32)
        assert_same(vec.step(action), ref.step(action), f"step {t}")
    mask = np.array([False, True])
    assert_same(vec.reset(seed=[None, 9], options={"reset_mask": mask}),
                ref.reset(seed=[None, 9], options={"reset_mask": mask.copy()}))
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.array([1, 0])})
    with pytest.raises(ValueError, match="actions must have shape"):
        vec.step(np.zeros((3, 2), dtype=np.float32))
    vec.close()
