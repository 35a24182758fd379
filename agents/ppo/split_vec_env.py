"""A vector env whose first env(s) step in the training process, the others in workers.

SB3's ``SubprocVecEnv`` runs every env in its own process. With one env per core the training
process (policy forward, PPO updates) and the workers overbook the cores, and on a small VM
waking a worker costs about as much as one env step (about 1 ms, measured). Here envs 0..k-1
step in the training process, in the time it would spend waiting, and the others in
``SubprocVecEnv`` workers meanwhile (``k = 1``: ``--vec-env split``; ``k = n``: ``local``, no
worker, what the default ``auto`` is on 2 cores: :data:`AUTO_LOCAL_MAX_CPUS`). Observations,
rewards, dones, infos and ``reset_infos`` are those of ``SubprocVecEnv`` over the same env
constructors, value for value and dtype for dtype (tested).
The local envs are built with this process's global random states kept
(:func:`global_rngs_kept`), as in a worker, so a seeded training run gives the same weights
with either (tested).

    vec = build_vec_env([env_factory(...) for _ in range(n)], "split")
"""

from __future__ import annotations

import contextlib
import os
import random
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

#: the vector envs of ``agents/train_ppo.py --vec-env``: split (env 0 here, the others in
#: workers), local (all here, no worker), subproc (SB3's SubprocVecEnv: all in workers)
VEC_ENV_KINDS = ("split", "local", "subproc")
#: ``auto`` (the default of ``--vec-env``) steps every env in the training process on machines
#: with at most this many CPUs, else it is ``split``. On 2-core VMs a worker's wake-up costs more
#: than the env step it runs in parallel: ``local`` measured 1.34x and 1.86x ``split``'s env
#: steps/s in PPO's rollout loop (two runs) on one 2-core AMD EPYC VM and 0.99x on another
#: (``benchmarks/vec_env_speed.py``); on more cores the workers' parallel steps are kept.
AUTO_LOCAL_MAX_CPUS = 2


def vec_env_kind(kind: str, n_envs: int, cpus: int | None = None) -> str:
    """The vector env :func:`build_vec_env` builds for ``kind`` (:data:`VEC_ENV_KINDS` or
    ``auto``) and ``n_envs`` envs on a machine with ``cpus`` CPUs (default: this one's):
    ``dummy`` (SB3's ``DummyVecEnv``) for one env, ``auto`` resolved by
    :data:`AUTO_LOCAL_MAX_CPUS`, else ``kind``."""
    if kind != "auto" and kind not in VEC_ENV_KINDS:
        raise ValueError(f"vector env kind must be 'auto' or one of {VEC_ENV_KINDS}, got {kind!r}")
    if n_envs == 1:
        return "dummy"
    if kind == "auto":
        cpus = (os.cpu_count() or 1) if cpus is None else cpus
        return "local" if cpus <= AUTO_LOCAL_MAX_CPUS else "split"
    return kind


def build_vec_env(env_fns: Sequence[Callable[[], gym.Env]], kind: str = "split") -> VecEnv:
    """One env: a ``DummyVecEnv``; more: a vector env of ``kind`` (:data:`VEC_ENV_KINDS` or
    ``auto``, :func:`vec_env_kind`). Every kind gives the results of SB3's ``SubprocVecEnv``."""
    if not env_fns:
        raise ValueError("build_vec_env: no env constructors given")
    built = vec_env_kind(kind, len(env_fns))
    if built == "dummy":
        return DummyVecEnv(list(env_fns))
    if built == "subproc":
        return SubprocVecEnv(list(env_fns))
    return SplitVecEnv(env_fns, local=1 if built == "split" else len(env_fns))


@contextlib.contextmanager
def global_rngs_kept() -> Iterator[None]:
    """Restore the global torch, numpy and ``random`` states on exit: building an env draws from
    them (its forecaster's layers are initialised before the weights are loaded), which in a
    worker process touches nothing of the main process's training streams."""
    py_state, np_state = random.getstate(), np.random.get_state()  # noqa: NPY002 - saved, not drawn
    try:
        with torch.random.fork_rng(devices=[]):
            yield
    finally:
        random.setstate(py_state)
        np.random.set_state(np_state)  # noqa: NPY002


def _copy_obs(obs: Any) -> Any:
    """A copy of one env's observation (what a worker's pickled reply would hold)."""
    if isinstance(obs, dict):
        return {key: np.array(value, copy=True) for key, value in obs.items()}
    return np.array(obs, copy=True)


class SplitVecEnv(VecEnv):
    """Envs 0..``local``-1 in this process, the rest in a ``SubprocVecEnv`` (the same API and
    results as a ``SubprocVecEnv`` of all of them)."""

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], local: int = 1) -> None:
        """``local``: how many envs step in this process (1..n; n: no worker process)."""
        if len(env_fns) < 2:
            raise ValueError(f"SplitVecEnv needs at least 2 env constructors, got {len(env_fns)}")
        if not 1 <= local <= len(env_fns):
            raise ValueError(f"SplitVecEnv: local must be in 1..{len(env_fns)}, got {local}")
        self.n_local = local
        self.remote = SubprocVecEnv(list(env_fns[local:])) if local < len(env_fns) else None
        with global_rngs_kept():  # built as in a worker: this process's random streams untouched
            self.local = [fn() for fn in env_fns[:local]]
        space, actions = self.local[0].observation_space, self.local[0].action_space
        if not isinstance(space, (spaces.Dict, spaces.Box)):
            raise TypeError(f"SplitVecEnv: observation space must be Box or Dict, got {type(space).__name__}")
        self._actions: np.ndarray | None = None
        self.closed = False
        super().__init__(len(env_fns), space, actions)

    # -- stepping ------------------------------------------------------------------------------

    def step_async(self, actions: np.ndarray) -> None:
        if self.remote is not None:
            self.remote.step_async(actions[self.n_local:])  # the workers start first
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("SplitVecEnv.step_wait without step_async")
        obs, rews, dones, infos = [], [], [], []
        for i, env in enumerate(self.local):
            o, reward, terminated, truncated, info = env.step(self._actions[i])
            done = terminated or truncated  # SB3's VecEnv conventions, as SubprocVecEnv's workers
            info["TimeLimit.truncated"] = truncated and not terminated
            if done:
                info["terminal_observation"] = _copy_obs(o)
                o, self.reset_infos[i] = env.reset()
            obs.append(o)
            rews.append(reward)
            dones.append(done)
            infos.append(info)
        self._actions = None
        rew, done = np.stack(rews), np.stack(dones)
        stacked = self._stack(obs)
        if self.remote is not None:
            r_obs, r_rews, r_dones, r_infos = self.remote.step_wait()
            self.reset_infos[self.n_local:] = list(self.remote.reset_infos)
            stacked = self._join(stacked, r_obs)
            rew, done = np.concatenate([rew, r_rews]), np.concatenate([done, r_dones])
            infos.extend(r_infos)
        return stacked, rew, done, tuple(infos)

    def reset(self) -> Any:
        r_obs = None
        if self.remote is not None:
            self.remote._seeds = list(self._seeds[self.n_local:])
            self.remote._options = list(self._options[self.n_local:])
            r_obs = self.remote.reset()
        obs = []
        for i, env in enumerate(self.local):
            options = {"options": self._options[i]} if self._options[i] else {}
            o, self.reset_infos[i] = env.reset(seed=self._seeds[i], **options)
            obs.append(o)
        if self.remote is not None:
            self.reset_infos[self.n_local:] = list(self.remote.reset_infos)
        self._reset_seeds()
        self._reset_options()
        stacked = self._stack(obs)
        return stacked if r_obs is None else self._join(stacked, r_obs)

    def _stack(self, obs: list[Any]) -> Any:
        if isinstance(self.observation_space, spaces.Dict):
            return {key: np.stack([o[key] for o in obs]) for key in self.observation_space.spaces}
        return np.stack(obs)

    def _join(self, obs: Any, rest: Any) -> Any:
        if isinstance(obs, dict):
            return {key: np.concatenate([obs[key], rest[key]]) for key in obs}
        return np.concatenate([obs, rest])

    def close(self) -> None:
        if self.closed:
            return
        for env in self.local:
            env.close()
        if self.remote is not None:
            self.remote.close()
        self.closed = True

    # -- attributes and methods, by env index --------------------------------------------------

    def _split(self, indices: VecEnvIndices) -> tuple[list[int], list[int]]:
        """(local env indices, worker indices) of ``indices``, each in the caller's order."""
        chosen = list(self._get_indices(indices))
        bad = [i for i in chosen if not 0 <= i < self.num_envs]
        if bad:
            raise IndexError(f"SplitVecEnv: env indices {bad} outside 0..{self.num_envs - 1}")
        k = self.n_local
        return [i for i in chosen if i < k], [i - k for i in chosen if i >= k]

    def _gather(self, indices: VecEnvIndices, local: Callable[[gym.Env], Any],
                remote: Callable[[SubprocVecEnv, list[int]], list[Any]]) -> list[Any]:
        """``local(env)`` of the local envs and ``remote(workers, indices)`` of the others, in
        ``indices``' order."""
        mine, rest = self._split(indices)
        values = {i: local(self.local[i]) for i in mine}
        others = iter(remote(self.remote, rest) if rest and self.remote is not None else [])
        return [values[i] if i < self.n_local else next(others) for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._gather(indices, lambda env: env.get_wrapper_attr(attr_name),
                            lambda workers, rest: workers.get_attr(attr_name, rest))

    def has_attr(self, attr_name: str) -> bool:
        for env in self.local:
            try:
                env.get_wrapper_attr(attr_name)
            except AttributeError:
                return False
        return self.remote is None or self.remote.has_attr(attr_name)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        mine, rest = self._split(indices)
        for i in mine:
            setattr(self.local[i], attr_name, value)
        if rest and self.remote is not None:
            self.remote.set_attr(attr_name, value, rest)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        return self._gather(
            indices,
            lambda env: env.get_wrapper_attr(method_name)(*method_args, **method_kwargs),
            lambda workers, rest: workers.env_method(method_name, *method_args, indices=rest,
                                                     **method_kwargs),
        )

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._gather(indices, lambda env: is_wrapped(env, wrapper_class),
                            lambda workers, rest: workers.env_is_wrapped(wrapper_class, rest))

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        images = [env.render() for env in self.local]
        return images + (list(self.remote.get_images()) if self.remote is not None else [])
