"""Scenario configuration: typed dataclasses loaded from the scenario files.

The files live in the repository's top-level ``scenarios/`` folder, which the package ships as
``crowdenv.scenarios`` (package data, read with :mod:`importlib.resources`):
``defaults.yaml`` holds every key common to all scenes and ``<scene>.yaml`` only what differs.
One merge rule everywhere (:func:`merge`): a deep merge where later sources win key by key,
applied in the order defaults, scene file, ``config=``, keyword overrides. Unknown or missing keys
raise ``ValueError`` naming the key path (e.g. ``reward.collision``).
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import yaml

from crowdenv.data.catalog import SCENE_RECORDINGS
from crowdenv.data.trajectories import ANNOTATION_DT
from predictor.contract import check_num_samples
from predictor.history import OBS_LEN, PRED_LEN
from predictor.plugins import check_forecaster_name

SCENARIO_PACKAGE = "crowdenv.scenarios"  #: where the scenario YAML files are shipped
DEFAULTS_FILE = "defaults.yaml"

Kinematics = Literal["holonomic", "unicycle"]
#: ``social_implicit``: our weights (scene held out); ``official``: the authors' checkpoint for the
#: scene's split; ``constant_velocity``: last velocity plus Gaussian noise (``noise_std``, 0 =
#: deterministic); ``static``: everyone stays where they are; ``ground_truth``: the replay's true
#: future as every sample (see :mod:`crowdenv.envs.forecasts`); ``none``: no forecasts. Any other
#: ``predictor.type`` names a plug-in forecaster (an entry point or ``"package.module:factory"``,
#: see :mod:`predictor.plugins`)
PredictorType = Literal[
    "social_implicit", "official", "constant_velocity", "static", "ground_truth", "none"
]
#: the predictor types that run the Social-Implicit model (ours or the authors' checkpoint)
SOCIAL_IMPLICIT_TYPES = ("social_implicit", "official")
PedestrianModel = Literal["replay", "reactive"]


@dataclass(frozen=True)
class Window:
    """Episodes may start at any time in [start, end] [s] of ``recording`` (from its first frame)."""

    recording: str
    start: float  # [s]
    end: float  # [s]


@dataclass(frozen=True)
class WindowsConfig:
    """Start-time windows; ``train`` for learning, ``eval`` (disjoint) for evaluation."""

    train: tuple[Window, ...]
    eval: tuple[Window, ...]


@dataclass(frozen=True)
class RobotConfig:
    radius: float  # [m]
    max_speed: float  # [m/s]
    preferred_speed: float  # [m/s]
    kinematics: Kinematics
    max_angular_speed: float  # [rad/s], unicycle only


@dataclass(frozen=True)
class SamplingConfig:
    """Start and goal drawn uniformly in ``region`` (xmin, ymin, xmax, ymax) [m]."""

    region: tuple[float, float, float, float]  # [m]
    min_start_goal_distance: float  # [m]
    clearance: float  # [m] free space between robot and pedestrian surfaces at the start
    max_tries: int


@dataclass(frozen=True)
class RewardConfig:
    success: float
    collision: float
    out_of_bounds: float
    discomfort_distance: float  # [m] between surfaces
    discomfort_scale: float  # per [m s]
    progress: float  # per [m] of progress toward the goal


@dataclass(frozen=True)
class ObservationConfig:
    max_pedestrians: int  # K nearest kept
    sensing_range: float  # [m] centre to centre
    history_steps: int  # observed positions, 0.4 s apart (the current one included)
    position_limit: float  # [m] relative positions are clipped to +-this
    velocity_limit: float  # [m/s] velocities are clipped to +-this


@dataclass(frozen=True)
class PredictorConfig:
    """``predictor``; with a plug-in ``type``, keys beyond these go to its factory (``options``)."""

    type: str  # a PredictorType or a plug-in forecaster name
    num_samples: int  # S
    horizon: int  # future steps, 0.4 s apart
    noise_std: float  # [m/s] constant-velocity predictor: std of the per-sample velocity noise
    online_metrics: bool  # compute ADE/FDE/AMD/AMV of each forecast once its future is known
    online_max_components: int  # GMM components the online AMD/AMV fit may use (BIC rule up to this)
    summary: bool  # add per-step mean and covariance of the samples to the observation
    weights: str  # social_implicit: a weights file (.pt); "" = the shipped weights of the scene
    memoise: bool  # reuse the first draw for a repeated input (a training-speed option)
    # a diagnostic oracle: pedestrians observed for one of these frame counts (1..8) get their
    # recorded future instead of the forecast (every sample); () = off
    truth_for_observed: tuple[int, ...]
    # how far the oracle moves their samples to the truth: truth + (1 - w) x (sample - truth),
    # every sample's error scaled by 1 - w (1: the recorded future; 0: the forecast unchanged)
    truth_weight: float
    # a plug-in forecaster's own keys, passed to its factory; always empty for a built-in type
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class PedestriansConfig:
    """``replay``: recorded tracks exactly; ``reactive``: those near the robot avoid it
    (:mod:`crowdenv.sim.avoidance`; the other keys apply to ``reactive`` only)."""

    model: PedestrianModel
    interaction_radius: float  # [m] centre to centre: pedestrians this close to the robot react
    rejoin_time: float  # [s] preferred velocity = recorded + (recorded - own position) / this
    max_speed: float  # [m/s] cap on a simulated pedestrian's speed
    time_horizon: float  # [s] collisions further ahead carry no penalty
    neighbour_distance: float  # [m] centre to centre: other pedestrians a simulated one avoids
    robot_margin: float  # [m] extra clearance a pedestrian keeps from the robot's surface
    avoidance_weight: float  # [m] w of the RVO penalty w / time-to-collision + |v - v_pref|
    rejoin_tolerance: float  # [m] replayed again once this close to the recording
    displace_arrivals: bool  # a track beginning within reach of the robot starts pushed out of it


@dataclass(frozen=True)
class ArrivalsConfig:
    """Pedestrians whose track begins during an episode (0 switches either option off)."""

    start_goal_clearance: float  # [m] start and goal this far from where tracks begin
    intangible_time: float  # [s] contacts in a track's first seconds are counted, not collisions


@dataclass(frozen=True)
class MapConfig:
    """``map``: the scene's static obstacles (:func:`crowdenv.maps.load_map`); off by default."""

    enabled: bool  # obstacles in the simulator, the sampling and the observation's ``map`` entry
    obstacle_clearance: float  # [m] start and goal this far beyond the robot's radius from obstacles
    grid_resolution: float  # [m] occupancy grid of the goal-reachability check
    lidar_beams: int  # range readings over the map only, evenly spaced from the robot's heading
    lidar_range: float  # [m] readings are capped here


@dataclass(frozen=True)
class ScenarioConfig:
    scene: str
    recordings: tuple[str, ...]
    windows: WindowsConfig
    window: Literal["train", "eval"]  # which windows reset() samples from by default
    bounds_margin: float  # [m] the robot is out of bounds beyond the data extent plus this
    pedestrian_radius: float  # [m]
    control_period: float  # [s]
    time_limit: float  # [s]
    intrusion_distance: float  # [m] between surfaces, for the intrusion ratio
    walls: tuple[tuple[float, float, float, float], ...]  # segments (x0, y0, x1, y1) [m]
    robot: RobotConfig
    sampling: SamplingConfig
    reward: RewardConfig
    observation: ObservationConfig
    predictor: PredictorConfig
    pedestrians: PedestriansConfig
    arrivals: ArrivalsConfig
    map: MapConfig
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def max_steps(self) -> int:
        """Control steps in one episode before truncation."""
        return int(round(self.time_limit / self.control_period))


def _convert(tp: Any, value: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ValueError(f"{key}: expected a mapping, got {type(value).__name__}")
        return _build(tp, value, key + ".")
    if origin is Literal:
        if value not in typing.get_args(tp):
            raise ValueError(f"{key}: {value!r} is not one of {typing.get_args(tp)}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{key}: expected a list, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ValueError(f"{key}: expected {len(args)} values, got {len(value)}")
        return tuple(_convert(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if origin in (dict,) or tp is dict:
        if not isinstance(value, dict):
            raise ValueError(f"{key}: expected a mapping")
        return dict(value)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{key}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"{key}: must be finite, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f"{key}: expected a string, got {value!r}")
        return value
    if isinstance(tp, types.UnionType):  # pragma: no cover - not used
        raise TypeError(tp)
    return value


def is_builtin_predictor(kind: object) -> bool:
    """Whether ``kind`` is a built-in ``predictor.type`` (any other string names a plug-in)."""
    return kind in typing.get_args(PredictorType)


def _plugin_options(data: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """A ``predictor`` mapping split into the config's own keys and, for a plug-in type, the
    keys left for its factory (a built-in type keeps them, to be reported as unknown)."""
    if is_builtin_predictor(data.get("type")) or not isinstance(data.get("type"), str):
        return data, {}
    own = {f.name for f in dataclasses.fields(PredictorConfig)} - {"options"}
    return ({k: v for k, v in data.items() if k in own},
            {k: v for k, v in data.items() if k not in own})


def _build(cls: type, data: dict[str, Any], prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in ("extra", "options")}
    options = None
    if cls is PredictorConfig:
        data, options = _plugin_options(data)
    for k in data:
        if k not in fields:
            raise ValueError(f"unknown key {prefix + k!r}; expected one of {sorted(fields)}")
    values = {}
    for name in fields:
        key = prefix + name
        if name not in data:
            raise ValueError(f"missing key {key!r}")
        values[name] = _convert(hints[name], data[name], key)
    if options is not None:
        values["options"] = options
    return cls(**values)


def merge(base: Mapping[str, Any], overrides: Mapping[str, Any], prefix: str = "", *,
          strict: bool = True) -> dict[str, Any]:
    """Deep-merge ``overrides`` onto ``base`` (mappings merge key by key, anything else replaces).

    ``strict``: a key absent from ``base`` is an error naming it (user overrides); otherwise it
    is added (a scene file on top of the defaults)."""
    out = dict(base)
    for k, v in overrides.items():
        if k not in base:
            if strict:
                raise ValueError(f"unknown key {prefix + k!r} in overrides; expected one of {sorted(base)}")
            out[k] = v
        elif isinstance(v, Mapping) and isinstance(base[k], Mapping):
            out[k] = merge(base[k], v, f"{prefix}{k}.", strict=strict)
        else:
            out[k] = v
    return out


def normalise_overrides(overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    """Expand the one shorthand: ``predictor="none"`` means ``predictor={"type": "none"}``."""
    out = dict(overrides or {})
    if isinstance(out.get("predictor"), str):
        out["predictor"] = {"type": out["predictor"]}
    return out


def _read_yaml(name: str) -> dict[str, Any]:
    resource = importlib.resources.files(SCENARIO_PACKAGE) / name
    if not resource.is_file():
        raise ValueError(f"no scenario file {name!r} in {SCENARIO_PACKAGE}")
    data = yaml.safe_load(resource.read_text(encoding="utf-8"))
    if not isinstance(data, dict):
        raise ValueError(f"{SCENARIO_PACKAGE}/{name}: the scenario file must hold a mapping")
    return data


def scenario_dict(scene: str) -> dict[str, Any]:
    """The raw mapping of ``scenarios/<scene>.yaml`` merged onto ``scenarios/defaults.yaml``."""
    if scene not in SCENE_RECORDINGS:
        raise ValueError(f"no scenario for scene {scene!r}; expected one of {sorted(SCENE_RECORDINGS)}")
    return merge(_read_yaml(DEFAULTS_FILE), _read_yaml(f"{scene}.yaml"), strict=False)


def from_dict(data: dict[str, Any]) -> ScenarioConfig:
    """Build and validate a :class:`ScenarioConfig` from a plain mapping."""
    cfg = _build(ScenarioConfig, data, "")
    validate(cfg)
    return cfg


def load_scenario(scene: str, *overrides: Mapping[str, Any] | None) -> ScenarioConfig:
    """The scene's config with each of ``overrides`` (nested mappings, e.g. ``config=`` then the
    keyword overrides of ``gym.make``) deep-merged on top in order, later ones winning."""
    data = scenario_dict(scene)
    for layer in overrides:
        if layer:
            layer = normalise_overrides(layer)
            data = merge(_admit_plugin_keys(data, layer), layer)
    return from_dict(data)


def _admit_plugin_keys(data: dict[str, Any], layer: Mapping[str, Any]) -> dict[str, Any]:
    """``data`` with the keys of a plug-in's own options in ``layer["predictor"]`` added (as
    None), so the strict merge takes them; for a built-in type they stay unknown keys."""
    section = layer.get("predictor")
    if not isinstance(section, Mapping):
        return data
    base = data["predictor"]
    kind = section.get("type", base.get("type"))
    if not isinstance(kind, str) or is_builtin_predictor(kind):
        return data
    new = [k for k in section if k not in base]
    return {**data, "predictor": {**base, **dict.fromkeys(new)}} if new else data


def _positive(value: float, key: str) -> None:
    if not value > 0:
        raise ValueError(f"{key}: must be > 0, got {value}")


def check_forecaster_name_key(kind: str) -> None:
    """``ValueError`` naming ``predictor.type`` (and listing what exists) for an unknown name."""
    try:
        check_forecaster_name(kind, typing.get_args(PredictorType))
    except ValueError as exc:
        raise ValueError(f"predictor.type: {exc}") from None


def validate(cfg: ScenarioConfig) -> None:
    """Cross-field checks; raises ``ValueError`` naming the key."""
    if cfg.scene not in SCENE_RECORDINGS:
        raise ValueError(f"scene: unknown scene {cfg.scene!r}; expected one of {sorted(SCENE_RECORDINGS)}")
    for name in cfg.recordings:
        if name not in SCENE_RECORDINGS[cfg.scene]:
            raise ValueError(f"recordings: {name!r} is not a recording of scene {cfg.scene!r}")
    for part in ("train", "eval"):
        windows = getattr(cfg.windows, part)
        if not windows:
            raise ValueError(f"windows.{part}: at least one window is needed")
        for i, w in enumerate(windows):
            if w.recording not in cfg.recordings:
                raise ValueError(f"windows.{part}[{i}].recording: {w.recording!r} not in recordings")
            if not 0 <= w.start <= w.end:
                raise ValueError(f"windows.{part}[{i}]: need 0 <= start <= end, got {w.start}, {w.end}")
    for key in ("pedestrian_radius", "control_period", "time_limit"):
        _positive(getattr(cfg, key), key)
    ratio = ANNOTATION_DT / cfg.control_period
    inverse = cfg.control_period / ANNOTATION_DT
    if not (abs(ratio - round(ratio)) < 1e-9 or abs(inverse - round(inverse)) < 1e-9):
        raise ValueError(
            f"control_period: must divide {ANNOTATION_DT} s or be a multiple of it, got {cfg.control_period}"
        )
    if abs(cfg.time_limit / cfg.control_period - cfg.max_steps) > 1e-6:
        raise ValueError("time_limit: must be a whole number of control periods")
    for key in ("radius", "max_speed", "preferred_speed", "max_angular_speed"):
        _positive(getattr(cfg.robot, key), f"robot.{key}")
    if cfg.robot.preferred_speed > cfg.robot.max_speed:
        raise ValueError("robot.preferred_speed: must not exceed robot.max_speed")
    x0, y0, x1, y1 = cfg.sampling.region
    if not (x0 < x1 and y0 < y1):
        raise ValueError("sampling.region: need xmin < xmax and ymin < ymax")
    if math.hypot(x1 - x0, y1 - y0) < cfg.sampling.min_start_goal_distance:
        raise ValueError("sampling.min_start_goal_distance: larger than the region's diagonal")
    if cfg.sampling.max_tries < 1:
        raise ValueError("sampling.max_tries: must be >= 1")
    obs = cfg.observation
    if obs.max_pedestrians < 1:
        raise ValueError("observation.max_pedestrians: must be >= 1")
    if obs.history_steps < 2:
        raise ValueError("observation.history_steps: must be >= 2")
    for key in ("sensing_range", "position_limit", "velocity_limit"):
        _positive(getattr(obs, key), f"observation.{key}")
    peds = cfg.pedestrians
    for key in ("interaction_radius", "rejoin_time", "max_speed", "time_horizon", "avoidance_weight",
                "rejoin_tolerance"):
        _positive(getattr(peds, key), f"pedestrians.{key}")
    for key in ("neighbour_distance", "robot_margin"):
        if getattr(peds, key) < 0:
            raise ValueError(f"pedestrians.{key}: must be >= 0, got {getattr(peds, key)}")
    for key in ("start_goal_clearance", "intangible_time"):
        if getattr(cfg.arrivals, key) < 0:
            raise ValueError(f"arrivals.{key}: must be >= 0, got {getattr(cfg.arrivals, key)}")
    m = cfg.map
    if m.lidar_beams < 1:
        raise ValueError(f"map.lidar_beams: must be >= 1, got {m.lidar_beams}")
    for key in ("grid_resolution", "lidar_range"):
        _positive(getattr(m, key), f"map.{key}")
    if m.obstacle_clearance < 0:
        raise ValueError(f"map.obstacle_clearance: must be >= 0, got {m.obstacle_clearance}")
    check_forecaster_name_key(cfg.predictor.type)
    check_num_samples(cfg.predictor.num_samples, "predictor.num_samples")
    if not is_builtin_predictor(cfg.predictor.type) and cfg.predictor.horizon != PRED_LEN:
        raise ValueError(f"predictor.horizon: a plug-in forecaster predicts {PRED_LEN} steps, "
                         f"got {cfg.predictor.horizon}")
    if not 1 <= cfg.predictor.online_max_components <= 4:
        raise ValueError("predictor.online_max_components: must be between 1 and 4")
    if cfg.predictor.horizon < 1:
        raise ValueError("predictor.horizon: must be >= 1")
    if not cfg.predictor.noise_std >= 0:
        raise ValueError(f"predictor.noise_std: must be >= 0 [m/s], got {cfg.predictor.noise_std}")
    bad = [n for n in cfg.predictor.truth_for_observed if not 1 <= n <= OBS_LEN]
    if bad:
        raise ValueError(f"predictor.truth_for_observed: frame counts must be in 1..{OBS_LEN}, got {bad}")
    if not 0.0 <= cfg.predictor.truth_weight <= 1.0:
        raise ValueError(f"predictor.truth_weight: must be in [0, 1], got {cfg.predictor.truth_weight}")
    if cfg.predictor.truth_weight != 1.0 and not cfg.predictor.truth_for_observed:
        raise ValueError("predictor.truth_weight: applies to the oracle's people only; set "
                         "predictor.truth_for_observed too")
    if cfg.predictor.truth_for_observed and cfg.predictor.type in ("ground_truth", "none"):
        raise ValueError("predictor.truth_for_observed: needs a forecaster to replace "
                         f"(predictor.type is {cfg.predictor.type!r})")
    if cfg.predictor.weights and cfg.predictor.type != "social_implicit":
        raise ValueError("predictor.weights: only social_implicit loads a weights file")
    if cfg.predictor.type in SOCIAL_IMPLICIT_TYPES and (
        cfg.predictor.horizon != 12 or obs.history_steps != 8
    ):
        raise ValueError("predictor.horizon / observation.history_steps: Social-Implicit needs 12 and 8")
