"""CrowdNav-<Scene>-v0 as a native vector env: N independent crowds stepped in one process.

    envs = gym.make_vec("CrowdNav-ETH-v0", num_envs=16, vectorization_mode="vector_entry_point")

Each sub-env is a :class:`crowdenv.envs.crowd_nav.CrowdNavEnv` (its own world, seed, window and
generators); a step runs every sub-env's physics, then **one** forecast call for the new scenes
of all of them (:func:`crowdenv.vector.forecasts.forecast_together`), **one** scoring call of
the online forecast metrics that matured (:func:`crowdenv.envs.forecast_metrics.score_together`),
and the conclusion (reward, info, observation) of each. With the same seeds and actions the
observations, rewards, terminations, truncations and infos are those of ``SyncVectorEnv`` over
the same single envs (tested; see :mod:`crowdenv.vector.forecasts` for which forecasters give
them bit for bit).

Gymnasium 1.x semantics: ``autoreset_mode`` next-step (the default, as ``SyncVectorEnv``'s),
same-step (the final observation and info in ``info["final_obs"]`` and ``info["final_info"]``)
or disabled; ``reset(options={"reset_mask": ...})`` resets some envs; batched ``info`` with
``_``-masks, ``episode_metrics`` of every episode that ended.
"""

from __future__ import annotations

from copy import deepcopy
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from crowdenv.envs.crowd_nav import CrowdNavEnv
from crowdenv.envs.forecast_metrics import score_together
from crowdenv.vector.forecasts import forecast_together
from crowdenv.vector.histories import forecaster_inputs_together
from crowdenv.vector.infos import batch_infos


class CrowdNavVectorEnv(VectorEnv):
    """``num_envs`` CrowdNav envs of one scene and config, stepped together (see the module).

    ``scene``, ``render_mode``, ``config`` and the keyword ``overrides`` are those of
    :class:`~crowdenv.envs.crowd_nav.CrowdNavEnv`, shared by every sub-env."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int,
        scene: str = "eth",
        render_mode: str | None = None,
        config: dict[str, Any] | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        copy: bool = True,
        **overrides: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.envs = [CrowdNavEnv(scene, render_mode, config, **overrides) for _ in range(num_envs)]
        first = self.envs[0]
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.copy = copy
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.cfg = first.cfg
        self._obs = {key: np.zeros((self.num_envs, *box.shape), dtype=box.dtype)
                     for key, box in self.single_observation_space.spaces.items()}
        self._rewards = np.zeros(self.num_envs, dtype=np.float64)
        self._terminations = np.zeros(self.num_envs, dtype=np.bool_)
        self._truncations = np.zeros(self.num_envs, dtype=np.bool_)
        self._autoreset_envs = np.zeros(self.num_envs, dtype=np.bool_)
        self._started = False

    # --- the batched phases ----------------------------------------------------------------
    def _forecast_due(self, chosen: list[int]) -> None:
        """One forecast call for the new scenes of envs ``chosen`` (their histories gathered
        together, :func:`crowdenv.vector.histories.forecaster_inputs_together`)."""
        envs, columns = [], []
        for i in chosen:
            env = self.envs[i]
            if env._forecast_due:
                cols = env._scene_columns(env._now_step)
                if cols is not None:
                    envs.append(env)
                    columns.append(cols)
        if not envs:
            return
        inputs = forecaster_inputs_together(
            [env.world.track for env in envs], columns, [env._scene_step for env in envs])
        requests = []
        for env, (hist, observed) in zip(envs, inputs, strict=True):
            env._scene_observed = observed
            requests.append((hist, observed, env._forecast_rng))
        samples = forecast_together([env.forecaster for env in envs], requests,
                                    self.cfg.predictor.num_samples)
        for env, s in zip(envs, samples, strict=True):
            env._scene_forecast(s)

    def _update_online(self, stepped: list[int]) -> None:
        """The online metrics of envs ``stepped`` after their step: one scoring call."""
        if self.envs[0]._online is None:
            return
        for i in stepped:
            self.envs[i]._update_online(score=False)
        score_together([self.envs[i]._online for i in stepped])

    def _store(self, i: int, obs: dict[str, np.ndarray]) -> None:
        for key, value in obs.items():
            self._obs[key][i] = value

    def _observations(self) -> dict[str, np.ndarray]:
        return deepcopy(self._obs) if self.copy else self._obs

    # --- every env's own results -----------------------------------------------------------
    def step_envs(self, actions: Any, chosen: list[int]) -> list[tuple[Any, ...]]:
        """Step envs ``chosen`` with their ``actions`` (row j for ``chosen[j]``): each one's
        ``(observation, reward, terminated, truncated, info)`` as its single env's ``step``
        returns it (one forecast and one online-metrics call for all; no autoreset). The
        building block of :meth:`step` and of SB3's adapter (:mod:`agents.ppo.batched_vec_env`)."""
        outcomes = [self.envs[i]._advance(a) for i, a in zip(chosen, actions, strict=True)]
        self._forecast_due(chosen)
        self._update_online(chosen)
        return [self.envs[i]._conclude(o) for i, o in zip(chosen, outcomes, strict=True)]

    def reset_envs(
        self, chosen: list[int], seeds: list[int | None] | None = None,
        options: list[dict[str, Any] | None] | None = None,
    ) -> list[tuple[dict[str, np.ndarray], dict[str, Any]]]:
        """Reset envs ``chosen`` (``seeds``, ``options``: one each, or None): each one's
        ``(observation, info)`` as its single env's ``reset`` returns it (one forecast call)."""
        for j, i in enumerate(chosen):
            self.envs[i]._begin(None if seeds is None else seeds[j],
                                None if options is None else options[j])
        self._forecast_due(chosen)
        return [(self.envs[i]._observe(), self.envs[i]._info(False, False, False, False))
                for i in chosen]

    # --- the VectorEnv API -----------------------------------------------------------------
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Reset every env (``seed``: None, an int ``s`` for seeds ``s, s + 1, ...``, or one per
        env), or with ``options["reset_mask"]`` (num_envs,) bool only those; the other
        ``options`` go to every env's reset."""
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed: a list of {self.num_envs} seeds (num_envs), got {len(seeds)}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            chosen = list(range(self.num_envs))
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask']: a bool array of shape ({self.num_envs},) "
                                 f"with at least one True, got {mask!r}")
            if not self._started:
                raise RuntimeError("options['reset_mask']: reset every env first")
            chosen = [int(i) for i in np.flatnonzero(mask)]
        results = self.reset_envs(chosen, [seeds[i] for i in chosen], [options or None] * len(chosen))
        for i, (obs, _) in zip(chosen, results, strict=True):
            self._store(i, obs)
        infos = batch_infos([(i, info) for i, (_, info) in zip(chosen, results, strict=True)],
                            self.num_envs)
        self._terminations[chosen] = False
        self._truncations[chosen] = False
        self._autoreset_envs[chosen] = False
        self._started = True
        return self._observations(), infos

    def step(
        self, actions: Any
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env (next-step autoreset: an env that ended last step is reset instead,
        reward 0; same-step: reset at once, its final observation and info in ``final_obs``
        and ``final_info``)."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions)
        if a.shape[:1] != (self.num_envs,):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {a.shape}")
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._autoreset_envs.any():
            ended = np.flatnonzero(self._autoreset_envs).tolist()
            raise RuntimeError(f"autoreset disabled: reset envs {ended} (reset_mask) before stepping")
        resetting = self._autoreset_envs.copy() if mode == AutoresetMode.NEXT_STEP else \
            np.zeros(self.num_envs, dtype=np.bool_)
        stepped = [int(i) for i in np.flatnonzero(~resetting)]
        results: dict[int, tuple[Any, ...]] = {}
        for i in np.flatnonzero(resetting):  # begun first: one forecast call with the stepped
            self.envs[i]._begin(None, None)
        outcomes = [self.envs[i]._advance(a[i]) for i in stepped]
        self._forecast_due(list(range(self.num_envs)))
        self._update_online(stepped)
        for i, outcome in zip(stepped, outcomes, strict=True):
            results[i] = self.envs[i]._conclude(outcome)
        for i in np.flatnonzero(resetting):
            env = self.envs[i]
            results[int(i)] = (env._observe(), 0.0, False, False, env._info(False, False, False, False))
        entries: list[tuple[int, dict[str, Any]]] = []
        for i in range(self.num_envs):
            obs, reward, terminated, truncated, info = results[i]
            self._store(i, obs)
            self._rewards[i] = reward
            self._terminations[i] = terminated
            self._truncations[i] = truncated
            if mode == AutoresetMode.SAME_STEP and (terminated or truncated):
                entries.append((i, {"final_obs": obs, "final_info": info}))
            else:
                entries.append((i, info))
        ended = np.logical_or(self._terminations, self._truncations)
        if mode == AutoresetMode.SAME_STEP and ended.any():
            chosen = [int(i) for i in np.flatnonzero(ended)]
            for i, (obs, info) in zip(chosen, self.reset_envs(chosen), strict=True):
                self._store(i, obs)
                entries.append((i, info))
            ended[:] = False
        infos = batch_infos(entries, self.num_envs)
        self._autoreset_envs = ended
        return (self._observations(), np.copy(self._rewards), np.copy(self._terminations),
                np.copy(self._truncations), infos)

    def render(self) -> tuple[Any, ...] | None:
        """The frames of every env (``render_mode="rgb_array"``)."""
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()
