"""SB3's ``VecEnv`` over the native vector env (:class:`crowdenv.vector.CrowdNavVectorEnv`):
``agents/train_ppo.py --vec-env batched``.

All envs step in the training process, their forecasts in one call per step and their online
metrics in one (see :mod:`crowdenv.vector`). The observation pipeline (planner terms, candidate
actions, key filter, scaling: :func:`agents.ppo.pipeline.wrap_pipeline`) wraps each sub-env as
it wraps a single env, and its observation and action transforms are applied to that env's
results, so every env gives what the same pipeline over ``gym.make`` gives, to the forecast
tolerance of :mod:`crowdenv.vector.forecasts` (Social-Implicit's batched matrix products).
SB3's conventions are those of ``SubprocVecEnv``: an ended env is reset at once, its last
observation in ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]`` set. The envs
are built with this process's global random states kept (as in a worker), so a seeded training
run gives the same weights every time (tested).

    vec = BatchedVecEnv("CrowdNav-ETH-v0", 4, pipeline, window="train", memo_forecasts=True)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from agents.ppo.pipeline import env_overrides, wrap_pipeline
from agents.ppo.split_vec_env import global_rngs_kept

#: the ``--vec-env`` name of this vector env
BATCHED = "batched"


def _chain(env: gym.Env) -> list[gym.Wrapper]:
    """The wrappers of ``env``, outermost first; ``TypeError`` unless each only transforms
    observations or actions (what can be applied to a sub-env's results)."""
    chain = []
    while isinstance(env, gym.Wrapper):
        if not isinstance(env, (gym.ObservationWrapper, gym.ActionWrapper)):
            raise TypeError(f"batched vector env: the pipeline wrapper {type(env).__name__} is "
                            f"neither an ObservationWrapper nor an ActionWrapper")
        chain.append(env)
        env = env.env
    return chain


class BatchedVecEnv(VecEnv):
    """``n_envs`` envs of ``env_id`` through the pipeline (see the module); ``window``,
    ``memo_forecasts``, ``forecaster_path`` and ``overrides`` as
    :func:`agents.ppo.pipeline.make_env` takes them."""

    def __init__(
        self,
        env_id: str,
        n_envs: int,
        pipeline: Mapping[str, Any],
        window: str | None = None,
        memo_forecasts: bool = False,
        forecaster_path: str | Path | None = None,
        overrides: Mapping[str, Any] | None = None,
    ) -> None:
        import crowdenv  # noqa: F401  (registers the ids)
        from crowdenv.vector import CrowdNavVectorEnv

        config = env_overrides(pipeline, window, memo_forecasts, forecaster_path)
        with global_rngs_kept():  # built as in a worker: this process's random streams untouched
            vec = gym.make_vec(env_id.split(":")[-1], num_envs=n_envs,
                               vectorization_mode="vector_entry_point", config=config,
                               **dict(overrides or {}))
            self.vector: CrowdNavVectorEnv = vec.unwrapped  # type: ignore[assignment]
            self.wrapped = [wrap_pipeline(env, pipeline) for env in self.vector.envs]
        self._chains = [_chain(env) for env in self.wrapped]
        self._actions: np.ndarray | None = None
        self.closed = False
        first = self.wrapped[0]
        super().__init__(n_envs, first.observation_space, first.action_space)

    # -- the pipeline's transforms -------------------------------------------------------------
    def _observation(self, i: int, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        for wrapper in reversed(self._chains[i]):  # innermost first, as the wrappers apply them
            if isinstance(wrapper, gym.ObservationWrapper):
                obs = wrapper.observation(obs)
        return obs

    def _action(self, i: int, action: Any) -> Any:
        for wrapper in self._chains[i]:  # outermost first
            if isinstance(wrapper, gym.ActionWrapper):
                action = wrapper.action(action)
        return action

    def _stack(self, obs: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        return {key: np.stack([o[key] for o in obs]) for key in obs[0]}

    # -- stepping ------------------------------------------------------------------------------
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("BatchedVecEnv.step_wait without step_async")
        raw = [self._action(i, a) for i, a in enumerate(self._actions)]
        self._actions = None
        results = self.vector.step_envs(raw, list(range(self.num_envs)))
        obs, infos = [], []
        rews = np.zeros(self.num_envs, dtype=np.float64)
        dones = np.zeros(self.num_envs, dtype=bool)
        for i, (o, reward, terminated, truncated, info) in enumerate(results):
            obs.append(self._observation(i, o))
            info["TimeLimit.truncated"] = truncated and not terminated
            rews[i], dones[i] = reward, terminated or truncated
            infos.append(info)
        ended = [int(i) for i in np.flatnonzero(dones)]
        if ended:
            for i, (o, info) in zip(ended, self.vector.reset_envs(ended), strict=True):
                infos[i]["terminal_observation"] = obs[i]
                obs[i] = self._observation(i, o)
                self.reset_infos[i] = info
        return self._stack(obs), rews, dones, infos

    def reset(self) -> dict[str, np.ndarray]:
        chosen = list(range(self.num_envs))
        results = self.vector.reset_envs(chosen, list(self._seeds), [o or None for o in self._options])
        obs = []
        for i, (o, info) in enumerate(results):
            obs.append(self._observation(i, o))
            self.reset_infos[i] = info
        self._reset_seeds()
        self._reset_options()
        return self._stack(obs)

    def close(self) -> None:
        if not self.closed:
            self.vector.close()
            self.closed = True

    # -- attributes and methods, by env index --------------------------------------------------
    def _targets(self, indices: VecEnvIndices) -> list[gym.Env]:
        return [self.wrapped[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [env.get_wrapper_attr(attr_name) for env in self._targets(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for env in self._targets(indices):
            setattr(env, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        return [env.get_wrapper_attr(method_name)(*method_args, **method_kwargs)
                for env in self._targets(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [is_wrapped(env, wrapper_class) for env in self._targets(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        return [env.render() for env in self.wrapped]
