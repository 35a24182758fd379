"""Shared pieces of the agents: env ids, the observation pipeline, YAML helpers.

The observation pipeline is what a PPO policy sees of the env's Dict observation. It is fully
described by a plain mapping (stored in every run's ``config.yml`` and in every shipped policy
folder's ``config.yml``), so that evaluation rebuilds exactly what the policy was trained on:

* ``predictor``: the env's ``predictor`` override (``type``, ``summary``, ...);
* ``keys``: the observation entries kept (:class:`gymnasium.wrappers.FilterObservation`);
* ``scales``: per-key multiplicative factors (:class:`ScaleObservation`), so that every input is
  of order one for the MLP;
* ``residual`` (optional): the policy corrects the MPC's action (:mod:`agents.residual`);
* ``actions`` (optional, default ``continuous``): ``fan``, the policy picks one of the MPC's
  candidate velocities (:mod:`agents.fan_actions`);
* ``planner_costs`` (optional, fan actions only): the observation also holds the MPC's terms for
  every candidate (:mod:`agents.planner_costs`), read by :mod:`agents.scored_fan`.

The ``none`` ablation keeps the same keys and scales minus the two forecast summaries.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from gymnasium import spaces
from gymnasium.wrappers import FilterObservation

from agents.fan_actions import ACTION_MODES, FanActions
from agents.planner_costs import CHOICE_KEY, COSTS_KEY, PlannerCosts
from agents.residual import HINT_KEY, PlannerResidual
from crowdenv.ids import ENV_IDS

AGENTS_DIR = Path(__file__).resolve().parent
POLICIES_DIR = AGENTS_DIR / "policies"
HYPERPARAMS_DIR = AGENTS_DIR / "hyperparams"
#: the folder holding the ``agents`` and ``predictor`` packages (the checkout, or site-packages):
#: shipped paths (forecaster weights, policies) are stored relative to it
PACKAGE_ROOT = AGENTS_DIR.parent
RUNS_DIR = Path("runs")  #: default output folder, relative to the working directory

SCENES = ENV_IDS  #: env id -> scene
PREDICTORS = ("social_implicit", "official", "constant_velocity", "none")

BASE_KEYS = ("robot", "pedestrians", "pedestrian_mask")
FORECAST_KEYS = ("prediction_mean", "prediction_cov")
# robot: vx, vy [m/s], goal dx, dy [m] (/10), radius [m], preferred speed [m/s]
ROBOT_SCALE = (1.0, 1.0, 0.1, 0.1, 1.0, 1.0)
# pedestrian: dx, dy [m] (/5), vx, vy [m/s], radius [m]
PEDESTRIAN_SCALE = (0.2, 0.2, 1.0, 1.0, 1.0)
POSITION_SCALE = 0.2  # [1/m] forecast means
COVARIANCE_SCALE = 0.5  # [1/m^2] forecast covariances


def scene_of(env_id: str) -> str:
    """Scene name of a registered id (with or without the ``crowdenv:`` prefix)."""
    bare = env_id.split(":")[-1]
    if bare not in SCENES:
        raise ValueError(f"unknown env id {env_id!r}; expected one of {sorted(SCENES)}")
    return SCENES[bare]


def pipeline_for(
    predictor: str, residual: bool = False, actions: str = "continuous", planner_costs: bool = False,
    planner: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The default observation pipeline for a PPO policy using forecasts from ``predictor``;
    ``residual``: the policy corrects the MPC's action (:mod:`agents.residual`), which plans on
    the forecast clouds, or on the observed velocities for ``none``; ``actions``: ``continuous``
    velocities or ``fan`` indices (:mod:`agents.fan_actions`); ``planner_costs``: the same MPC's
    terms for every fan candidate join the observation (:mod:`agents.planner_costs`);
    ``planner``: settings of that MPC replacing its defaults (:func:`agents.planners.mpc_params`;
    stored as the pipeline's ``planner`` entry when not empty)."""
    if predictor not in PREDICTORS:
        raise ValueError(f"predictor: expected one of {PREDICTORS}, got {predictor!r}")
    _check_actions(actions, residual, planner_costs)
    if planner and not (residual or planner_costs):
        raise ValueError("planner settings: the pipeline runs no MPC (needs residual or planner_costs)")
    keys = list(BASE_KEYS)
    if residual:
        keys.append(HINT_KEY)
    if planner_costs:
        keys += [COSTS_KEY, CHOICE_KEY]
    scales: dict[str, Any] = {"robot": list(ROBOT_SCALE), "pedestrians": list(PEDESTRIAN_SCALE)}
    pred: dict[str, Any] = {"type": predictor}
    if predictor != "none":
        pred["summary"] = True
        keys += list(FORECAST_KEYS)
        scales["prediction_mean"] = POSITION_SCALE
        scales["prediction_cov"] = COVARIANCE_SCALE
    out: dict[str, Any] = {"predictor": pred, "keys": keys, "scales": scales}
    source = "velocity" if predictor == "none" else "samples"  # what the MPC plans on
    if residual:
        out["residual"] = source
    if planner_costs:
        out["planner_costs"] = source
    if planner:
        out["planner"] = dict(planner)
    if actions != "continuous":
        out["actions"] = actions
    return out


def _check_actions(actions: str, residual: bool, planner_costs: bool = False) -> None:
    if actions not in ACTION_MODES:
        raise ValueError(f"actions: expected one of {ACTION_MODES}, got {actions!r}")
    if actions == "fan" and residual:
        raise ValueError("actions 'fan' and a residual policy exclude each other: a fan index "
                         "is a whole action, not a correction of the planner's")
    if planner_costs and actions != "fan":
        raise ValueError(f"planner_costs: needs actions 'fan' (one cost row per fan candidate), "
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
    """Apply the pipeline's planner residual (``residual``: a :class:`agents.residual.PlannerResidual`
    source, absent or ``None`` for a plain policy), planner terms (``planner_costs``: a
    :class:`agents.planner_costs.PlannerCosts` source), the settings of their MPC (``planner``),
    action mode (``actions``), key filter and
    scaling to a made env."""
    actions = pipeline.get("actions", "continuous")
    _check_actions(actions, bool(pipeline.get("residual")), bool(pipeline.get("planner_costs")))
    planner = pipeline.get("planner")  # settings of the MPC below (absent: its defaults)
    if pipeline.get("residual"):
        env = PlannerResidual(env, pipeline["residual"], planner)
    if pipeline.get("planner_costs"):
        env = PlannerCosts(env, pipeline["planner_costs"], planner)
    if actions == "fan":
        env = FanActions(env)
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
    hard_starts: tuple[Sequence[int], float] | None = None,
) -> Callable[[], gym.Env]:
    """A picklable env constructor for vector envs (workers import ``agents``); ``overrides``:
    scenario keywords merged last (e.g. ``{"reward": {"collision": -1.0}}``); ``hard_starts``:
    (seeds, share) of :class:`agents.hard_starts.HardStarts` around the raw env."""

    def _make() -> gym.Env:
        inner = None
        if hard_starts is not None:
            from agents.hard_starts import HardStarts

            inner = functools.partial(HardStarts, seeds=hard_starts[0], share=hard_starts[1])
        return make_env(env_id, pipeline, window, memo_forecasts, forecaster_path, inner,
                        **dict(overrides or {}))

    return _make


def parse_dotted_set(items: list[str] | None, option: str = "--env-set") -> dict[str, Any]:
    """``["reward.collision=-1", "reward.discomfort_scale=0"]`` -> nested overrides (values
    read as YAML); a clear error naming ``option`` and a malformed item."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key or any(not part for part in key.split(".")):
            raise ValueError(f"{option} {item!r}: expected KEY=VALUE or KEY.SUBKEY=VALUE")
        node = out
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"{option} {item!r}: {part!r} is set to a value already")
        node[leaf] = yaml.safe_load(value)
    return out


def parse_planner_set(items: list[str] | None, option: str = "--planner-set") -> dict[str, Any]:
    """``["safety_margin=0.2", "chance_threshold=0"]`` -> MPC settings (values read as YAML,
    checked by :func:`agents.planners.mpc_params`); an item that is the name of a preset
    (:data:`agents.planners.mpc.PRESETS`, e.g. ``recourse``) gives its settings, and later items
    override them; a clear error naming ``option`` and a malformed item."""
    from agents.planners import mpc_params
    from agents.planners.mpc import PRESETS

    out: dict[str, Any] = {}
    for item in items or []:
        if item in PRESETS:
            out.update({k: list(v) if isinstance(v, tuple) else v for k, v in PRESETS[item].items()})
            continue
        key, sep, value = item.partition("=")
        if not sep or not key or "." in key:
            raise ValueError(f"{option} {item!r}: expected KEY=VALUE (an MpcParams field) or a "
                             f"preset ({', '.join(PRESETS)})")
        out[key] = yaml.safe_load(value)
    mpc_params(out, option)
    return out


def weights_fingerprint(predictor: str, scene: str) -> dict[str, Any] | None:
    """Path and sha256 of the Social-Implicit weights the env loads for ``scene`` (else None)."""
    if predictor != "social_implicit":
        return None
    path = shipped_weights(scene)
    rel = portable(path)
    if not path.is_file():
        return {"path": rel, "sha256": None}
    return {"path": rel, "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}


def shipped_weights(scene: str) -> Path:
    """``predictor/weights/<scene>.pt`` of the installed ``predictor`` package."""
    import predictor

    return Path(predictor.__file__).resolve().parent / "weights" / f"{scene}.pt"


def portable(path: str | Path) -> str:
    """``path`` relative to :data:`PACKAGE_ROOT` when it lies inside it (else relative to the
    working directory when inside that, else unchanged): no machine path in stored configs."""
    p = Path(path).resolve()
    for base in (PACKAGE_ROOT, Path.cwd().resolve()):
        try:
            return p.relative_to(base).as_posix()
        except ValueError:
            continue
    return str(path)


def resolve_portable(path: str | Path) -> Path:
    """Inverse of :func:`portable`: relative paths are looked up under :data:`PACKAGE_ROOT`,
    then the working directory."""
    p = Path(path)
    if p.is_absolute():
        return p
    inside = PACKAGE_ROOT / p
    return inside if inside.exists() else p


def load_yaml(path: str | Path) -> Any:
    with open(path, encoding="utf-8") as f:
        return yaml.safe_load(f)


def save_yaml(data: Any, path: str | Path) -> None:
    with open(path, "w", encoding="utf-8") as f:
        yaml.safe_dump(data, f, sort_keys=False)
