"""The observation pipeline: what a PPO policy sees of the env's Dict observation.

It is fully described by a plain mapping (stored in every run's ``config.yml`` and in every shipped policy
folder's ``config.yml``), so that evaluation rebuilds exactly what the policy was trained on:

* ``predictor``: the env's ``predictor`` override (``type``, ``summary``, ...);
* ``keys``: the observation entries kept (:class:`gymnasium.wrappers.FilterObservation`);
* ``scales``: per-key multiplicative factors (:class:`ScaleObservation`), so that every input is
  of order one for the MLP;
* ``actions`` (optional, default ``continuous``): ``candidates``, the policy picks one of the
  MPC's candidate velocities (:mod:`agents.ppo.candidate_actions`; ``fan``, the name in older
  folders' ``config.yml``, means the same);
* ``planner_costs`` (optional, candidate actions only): the observation also holds the MPC's
  terms for every candidate (:mod:`agents.ppo.planner_features`), read by
  :mod:`agents.ppo.planner_scored`.

The ``none`` ablation keeps the same keys and scales minus the two forecast summaries.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, get_args

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import FilterObservation

from agents.ppo.candidate_actions import ACTION_MODES, CandidateActions, action_mode
from agents.ppo.planner_features import CHOICE_KEY, COSTS_KEY, PlannerFeatures
from crowdenv.envs.config import PredictorType
from crowdenv.ids import ENV_IDS
from predictor.plugins import is_plugin, unknown_forecaster_message

SCENES = ENV_IDS  #: env id -> scene
#: the forecasters a PPO policy may observe: the env's predictor types but the oracle-like ones
PREDICTORS = tuple(t for t in get_args(PredictorType) if t not in ("static", "ground_truth"))

BASE_KEYS = ("robot", "pedestrians", "pedestrian_mask")
FORECAST_KEYS = ("prediction_mean", "prediction_cov")
# robot: vx, vy [m/s], goal dx, dy [m] (/10), radius [m], preferred speed [m/s]
ROBOT_SCALE = (1.0, 1.0, 0.1, 0.1, 1.0, 1.0)
# pedestrian: dx, dy [m] (/5), vx, vy [m/s], radius [m]
PEDESTRIAN_SCALE = (0.2, 0.2, 1.0, 1.0, 1.0)
POSITION_SCALE = 0.2  # [1/m] forecast means
COVARIANCE_SCALE = 0.5  # [1/m^2] forecast covariances
MAP_KEY = "map"  # the scene map's range readings (the -v1 ids)
MAP_SCALE = 0.125  # [1/m] range readings (capped at 8 m)


def scene_of(env_id: str) -> str:
    """Scene name of a registered id (with or without the ``crowdenv:`` prefix)."""
    bare = env_id.split(":")[-1]
    if bare not in SCENES:
        raise ValueError(f"unknown env id {env_id!r}; expected one of {sorted(SCENES)}")
    return SCENES[bare]


def pipeline_for(
    predictor: str, actions: str = "continuous", planner_costs: bool = False,
    planner: Mapping[str, Any] | None = None, scene_map: bool = False,
) -> dict[str, Any]:
    """The default observation pipeline for a PPO policy using forecasts from ``predictor``
    (``scene_map``: also the observation's ``map`` range readings, for the -v1 ids);
    ``actions``: ``continuous`` velocities or ``candidates`` indices
    (:mod:`agents.ppo.candidate_actions`); ``planner_costs``: the MPC's terms for every candidate
    join the observation (:mod:`agents.ppo.planner_features`), that MPC planning on the forecast
    clouds, or on the observed velocities for ``none``; ``planner``: settings of that MPC
    replacing its defaults (:func:`agents.planners.mpc_params`; stored as the pipeline's
    ``planner`` entry when not empty)."""
    if predictor not in PREDICTORS and not is_plugin(predictor):
        raise ValueError(f"predictor: {unknown_forecaster_message(predictor, PREDICTORS)}")
    actions = action_mode(actions)
    _check_actions(actions, planner_costs)
    if planner and not planner_costs:
        raise ValueError("planner settings: the pipeline runs no MPC (needs planner_costs)")
    keys = list(BASE_KEYS) + ([MAP_KEY] if scene_map else [])
    if planner_costs:
        keys += [COSTS_KEY, CHOICE_KEY]
    scales: dict[str, Any] = {"robot": list(ROBOT_SCALE), "pedestrians": list(PEDESTRIAN_SCALE)}
    if scene_map:
        scales[MAP_KEY] = MAP_SCALE
    pred: dict[str, Any] = {"type": predictor}
    if predictor != "none":
        pred["summary"] = True
        keys += list(FORECAST_KEYS)
        scales["prediction_mean"] = POSITION_SCALE
        scales["prediction_cov"] = COVARIANCE_SCALE
    out: dict[str, Any] = {"predictor": pred, "keys": keys, "scales": scales}
    if planner_costs:
        out["planner_costs"] = "velocity" if predictor == "none" else "samples"  # what the MPC plans on
    if planner:
        out["planner"] = dict(planner)
    if actions != "continuous":
        out["actions"] = actions
    return out


def _check_actions(actions: str, planner_costs: bool = False) -> None:
    if actions not in ACTION_MODES:
        raise ValueError(f"actions: expected one of {ACTION_MODES}, got {actions!r}")
    if planner_costs and actions != "candidates":
        raise ValueError(f"planner_costs: needs actions 'candidates' (one cost row per candidate), "
                         f"got actions {actions!r}")


class ScaleObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Multiply Dict entries by fixed factors (a scalar, or a per-feature tuple tiled over the
    entry); the Box bounds are scaled alike. Stateless, so training and evaluation agree."""

    def __init__(self, env: gym.Env, scales: Mapping[str, Any]) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, scales=scales)
        gym.ObservationWrapper.__init__(self, env)
        assert isinstance(env.observation_space, spaces.Dict)
        self._factors: dict[str, np.ndarray] = {}
        entries = dict(env.observation_space.spaces)
        for key, scale in scales.items():
            box = entries[key]
            assert isinstance(box, spaces.Box)
            factor = np.asarray(scale, dtype=np.float32).reshape(-1)
            if box.shape[0] % factor.size:
                raise ValueError(f"scales[{key!r}]: {factor.size} factors do not tile {box.shape}")
            factor = np.tile(factor, box.shape[0] // factor.size)
            self._factors[key] = factor
            entries[key] = spaces.Box(box.low * factor, box.high * factor, dtype=np.float32)
        self.observation_space = spaces.Dict(entries)

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = dict(observation)
        for key, factor in self._factors.items():
            out[key] = (observation[key] * factor).astype(np.float32)
        return out


def env_overrides(
    pipeline: Mapping[str, Any],
    window: str | None = None,
    memo_forecasts: bool = False,
    forecaster_path: str | Path | None = None,
) -> dict[str, Any]:
    """The ``config`` override for ``gym.make``: the pipeline's predictor section, plus the
    default reset window, the training-speed forecast memo (``predictor.memoise``) and the
    Social-Implicit weights file (``predictor.weights``) when given."""
    predictor = dict(pipeline["predictor"])
    if memo_forecasts:
        predictor["memoise"] = True
    if forecaster_path is not None:
        predictor["weights"] = str(forecaster_path)
    config: dict[str, Any] = {"predictor": predictor}
    if window is not None:
        config["window"] = window
    return config


def wrap_pipeline(env: gym.Env, pipeline: Mapping[str, Any]) -> gym.Env:
    """Apply the pipeline's planner terms (``planner_costs``: a
    :class:`agents.ppo.planner_features.PlannerFeatures` source), the settings of their MPC
    (``planner``), action mode (``actions``), key filter and scaling to a made env."""
    if pipeline.get("residual"):
        raise ValueError("pipeline 'residual': residual policies are not part of this version "
                         "(the folders that used them were retired)")
    actions = action_mode(pipeline.get("actions", "continuous"))
    _check_actions(actions, bool(pipeline.get("planner_costs")))
    planner = pipeline.get("planner")  # settings of the MPC below (absent: its defaults)
    if pipeline.get("planner_costs"):
        env = PlannerFeatures(env, pipeline["planner_costs"], planner)
    if actions == "candidates":
        env = CandidateActions(env)
    env = FilterObservation(env, list(pipeline["keys"]))
    return ScaleObservation(env, pipeline["scales"])


def make_env(
    env_id: str,
    pipeline: Mapping[str, Any],
    window: str | None = None,
    memo_forecasts: bool = False,
    forecaster_path: str | Path | None = None,
    inner_wrapper: Callable[[gym.Env], gym.Env] | None = None,
    **kwargs: Any,
) -> gym.Env:
    """One env with the observation pipeline (``window``: default reset window, train/eval;
    ``memo_forecasts``: training-speed forecast memo; ``forecaster_path``: Social-Implicit
    weights to use instead of ``predictor/weights``), all through the env's own config;
    ``inner_wrapper`` wraps the raw env under the pipeline (e.g. expert labels)."""
    import crowdenv  # noqa: F401  (registers the ids)

    config = env_overrides(pipeline, window, memo_forecasts, forecaster_path)
    env = gym.make(env_id.split(":")[-1], config=config, **kwargs)
    if inner_wrapper is not None:
        env = inner_wrapper(env)
    return wrap_pipeline(env, pipeline)


def env_factory(
    env_id: str,
    pipeline: Mapping[str, Any],
    window: str | None = None,
    memo_forecasts: bool = False,
    forecaster_path: str | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Callable[[], gym.Env]:
    """A picklable env constructor for vector envs (workers import ``agents``); ``overrides``:
    scenario keywords merged last (e.g. ``{"reward": {"collision": -1.0}}``)."""

    def _make() -> gym.Env:
        return make_env(env_id, pipeline, window, memo_forecasts, forecaster_path, **dict(overrides or {}))

    return _make
