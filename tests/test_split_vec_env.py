"""agents.ppo.split_vec_env: env 0 in the main process, the others in workers, with the results of
SB3's SubprocVecEnv."""

from __future__ import annotations

import os
import random
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from agents.ppo.pipeline import env_factory, pipeline_for
from agents.ppo.split_vec_env import (
    AUTO_LOCAL_MAX_CPUS,
    VEC_ENV_KINDS,
    SplitVecEnv,
    build_vec_env,
    global_rngs_kept,
    vec_env_kind,
)

pytestmark = pytest.mark.usefixtures("real_data")


def _factories(n: int, scene: str = "ETH") -> list[Any]:
    pipe = pipeline_for("social_implicit")
    return [env_factory(f"crowdenv:CrowdNav-{scene}-v0", pipe, "train", True) for _ in range(n)]


def _rollout(vec: VecEnv, steps: int, seed: int) -> list[Any]:
    """Everything ``vec`` returns over ``steps`` random-action steps after a seeded reset."""
    vec.seed(seed)
    vec.set_options([{"window": "train"}] + [{}] * (vec.num_envs - 1))
    out: list[Any] = [vec.reset(), [dict(i) for i in vec.reset_infos]]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        out.append(vec.step(rng.uniform(-1.0, 1.0, (vec.num_envs, 2)).astype(np.float32)))
        out.append([dict(i) for i in vec.reset_infos])
    vec.close()
    return out


def _assert_same(a: Any, b: Any, where: str = "") -> None:
    """Equal values, types and dtypes, recursively."""
    assert type(a) is type(b), (where, type(a), type(b))
    if isinstance(a, dict):
        assert list(a) == list(b), where
        for key in a:
            _assert_same(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b), where
    else:
        assert a == b or (a != a and b != b), (where, a, b)  # NaN equals NaN here


@pytest.mark.parametrize(("n", "local"), [(2, 1), (3, 1), (2, 2)])
def test_steps_resets_and_infos_equal_subproc_vec_env(n: int, local: int) -> None:
    """Over several episodes (terminal observations, auto-resets, seeds, options), everything is
    that of SubprocVecEnv, value for value and dtype for dtype, however many envs step here."""
    steps = 250  # the time limit is 100 steps: every env ends episodes here
    ours = _rollout(SplitVecEnv(_factories(n), local=local), steps, seed=7)
    theirs = _rollout(SubprocVecEnv(_factories(n)), steps, seed=7)
    dones = np.concatenate([step[2] for step in theirs[2::2]])
    assert dones.sum() >= n  # episodes did end
    _assert_same(ours, theirs)


def test_build_vec_env_picks_by_count_and_kind() -> None:
    one = build_vec_env(_factories(1))
    assert isinstance(one, DummyVecEnv)
    one.close()
    two = build_vec_env(_factories(2))
    assert isinstance(two, SplitVecEnv) and two.num_envs == 2
    two.close()
    sb3 = build_vec_env(_factories(2), "subproc")
    assert isinstance(sb3, SubprocVecEnv)
    sb3.close()
    here = build_vec_env(_factories(2), "local")
    assert isinstance(here, SplitVecEnv) and here.n_local == 2 and here.remote is None
    here.close()
    with pytest.raises(ValueError, match="no env constructors"):
        build_vec_env([])
    with pytest.raises(ValueError, match="kind must be 'auto' or one of"):
        build_vec_env(_factories(2), "threads")
    with pytest.raises(ValueError, match="at least 2"):
        SplitVecEnv(_factories(1))
    with pytest.raises(ValueError, match="local must be in 1..2"):
        SplitVecEnv(_factories(2), local=3)


def test_auto_is_local_on_small_machines_and_split_on_larger_ones() -> None:
    """``auto`` (``train_ppo.py``'s default): every env in the training process on machines with
    at most AUTO_LOCAL_MAX_CPUS CPUs, else env 0 there and the others in workers; one env is
    always a DummyVecEnv; an explicit kind is kept whatever the machine."""
    assert AUTO_LOCAL_MAX_CPUS == 2
    assert vec_env_kind("auto", 2, cpus=1) == "local"
    assert vec_env_kind("auto", 2, cpus=2) == "local"
    assert vec_env_kind("auto", 4, cpus=2) == "local"
    assert vec_env_kind("auto", 3, cpus=3) == "split"
    assert vec_env_kind("auto", 16, cpus=16) == "split"
    assert vec_env_kind("auto", 1, cpus=16) == "dummy"
    for kind in VEC_ENV_KINDS:
        assert vec_env_kind(kind, 2, cpus=1) == vec_env_kind(kind, 2, cpus=64) == kind
    expected = "local" if (os.cpu_count() or 1) <= AUTO_LOCAL_MAX_CPUS else "split"
    assert vec_env_kind("auto", 2) == expected  # this machine's CPUs by default
    vec = build_vec_env(_factories(2), "auto")
    try:
        assert isinstance(vec, SplitVecEnv) and vec.n_local == (2 if expected == "local" else 1)
    finally:
        vec.close()


@pytest.mark.parametrize("local", [1, 2, 3])
def test_attributes_and_methods_follow_the_indices(local: int) -> None:
    vec = SplitVecEnv(_factories(3), local=local)
    try:
        assert vec.get_attr("render_mode") == [None] * 3
        vec.set_attr("marker", 5, indices=[2, 0])
        assert vec.get_attr("marker", indices=[2, 0]) == [5, 5]
        assert not vec.has_attr("marker")  # env 1 has none
        vec.set_attr("marker", 7, indices=1)
        assert vec.get_attr("marker", indices=[1, 2, 0]) == [7, 5, 5]  # the caller's order
        assert vec.has_attr("marker")
        seeds = [11, 12, 13]
        got = [o[0]["robot"] for o in vec.env_method("reset", indices=[0, 1, 2], seed=seeds[0])]
        assert np.array_equal(got[0], got[1]) and np.array_equal(got[1], got[2])  # same seed, same start
        assert vec.env_is_wrapped(gym.wrappers.FilterObservation) == [True] * 3
        with pytest.raises(IndexError, match="outside 0..2"):
            vec.get_attr("marker", indices=[3])
        with pytest.raises(RuntimeError, match="without step_async"):
            vec.step_wait()
    finally:
        vec.close()
    vec.close()  # twice is fine


def test_building_the_local_env_leaves_the_global_random_states_alone() -> None:
    """Building an env draws from torch's global generator (the forecaster's layers are
    initialised before its weights are loaded); in a worker that never touched the training
    process, so SplitVecEnv must not either."""
    torch.manual_seed(3)
    np.random.seed(3)  # noqa: NPY002
    random.seed(3)
    before = (torch.get_rng_state(), np.random.get_state()[1].copy(), random.getstate())  # noqa: NPY002
    _factories(1)[0]().close()
    assert not torch.equal(torch.get_rng_state(), before[0])  # the reason for the guard
    torch.set_rng_state(before[0])
    vec = SplitVecEnv(_factories(2))
    vec.close()
    assert torch.equal(torch.get_rng_state(), before[0])
    assert np.array_equal(np.random.get_state()[1], before[1])  # noqa: NPY002
    assert random.getstate() == before[2]
    with global_rngs_kept():
        torch.rand(3), np.random.rand(3), random.random()  # noqa: NPY002
    with pytest.raises(RuntimeError, match="inside"), global_rngs_kept():
        torch.rand(3), np.random.rand(3), random.random()  # noqa: NPY002
        raise RuntimeError("inside")
    assert torch.equal(torch.get_rng_state(), before[0])
    assert np.array_equal(np.random.get_state()[1], before[1])  # noqa: NPY002
    assert random.getstate() == before[2]
