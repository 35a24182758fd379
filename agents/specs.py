"""The policy-spec grammar: one string names a policy; :func:`build` turns it into (env, policy).

Specs:

* ``goal`` (straight at the goal), ``orca`` (ORCA, the robot taking full responsibility),
  ``stand_still`` (the zero action): the baselines of :mod:`agents.baselines`;
* ``privileged``: the MPC on everyone's true future from the replay (an upper bound);
* ``mpc:<forecaster>[:<option>][@<setting>=<value>,...]``: the MPC on the observation's forecast
  clouds, with those :class:`~agents.planners.MpcParams` settings (a setting may be a preset's
  name, e.g. ``mpc:social_implicit@contingency``). The forecaster is an env ``predictor.type``
  (``social_implicit``, with an optional folder of ``<scene>.pt`` weights; ``official``;
  ``constant_velocity``, with an optional noise std [m/s], e.g. ``mpc:constant_velocity:0``;
  ``static``; ``ground_truth``), a diagnostic oracle of :data:`TRUTH_FOR_OBSERVED`
  (Social-Implicit, except that people observed for so many frames get their recorded future;
  option: a weight w in [0, 1], their samples' errors scaled by 1 - w instead), or a plug-in
  forecaster (:mod:`predictor.plugins`): an installed entry point's name or an import path,
  ``mpc:package.module:factory``, built with its factory's defaults or with the options in
  brackets after the name, ``mpc:kalman[q=0.04,r=1e-4]@contingency``;
* a PPO policy folder (``model.zip`` + ``config.yml`` holding the observation pipeline it was
  trained with; a training run folder works too: its ``best_model.zip`` is used, with a note on
  stderr), optionally followed by ``@<oracle>[:<weight>]`` for a Social-Implicit policy: that
  oracle in its observation, the policy unchanged.

Only load policy folders you trust: an SB3 ``model.zip`` runs pickled code when it is loaded.
"""

from __future__ import annotations

import base64
import io
import json
import pickle
import sys
import zipfile
from pathlib import Path
from typing import Any, get_args

from agents.files import POLICIES_DIR, load_yaml, weights_fingerprint
from agents.ppo.candidate_actions import action_mode
from agents.ppo.pipeline import env_overrides, wrap_pipeline
from agents.settings import parse_settings
from crowdenv.envs.config import PredictorType
from crowdenv.ids import SCENE_ENV_IDS_BY_VERSION
from predictor.plugins import (
    installed_plugins,
    is_import_path,
    parse_forecaster_name,
    unknown_forecaster_message,
)

BASELINES = ("goal", "orca", "stand_still")  #: env without forecasts
PLANNERS = ("privileged",)  #: env without forecasts; reads the replay
#: diagnostic oracles: Social-Implicit, with the recorded future for people observed this many frames
TRUTH_FOR_OBSERVED = {"truth_short": tuple(range(1, 8)), "truth_full": (8,), "truth_once": (1,),
                      "truth_few": tuple(range(2, 8))}
#: what ``mpc:<forecaster>`` may name: every env predictor type that forecasts, and the oracles
#: (``none`` is not one: the MPC on the observed velocities is ``mpc:constant_velocity:0``)
MPC_FORECASTERS = (*(t for t in get_args(PredictorType) if t != "none"), *TRUTH_FOR_OBSERVED)
#: the benchmark's leaderboard rows of every scene, before the scene's shipped PPO folders
LEADERBOARD = ("stand_still", "goal", "orca", "mpc:constant_velocity", "mpc:social_implicit",
               "mpc:ground_truth", "privileged")
#: ``policy:`` entries of older ``config.yml`` files -> the policy class now
RENAMED_POLICIES = {
    "agents.scored_fan:PlannerScoredFanPolicy": "agents.ppo.planner_scored:PlannerScoredPolicy",
}
#: classes pickled in older ``model.zip`` files under other names -> where they live now
RENAMED_CLASSES = {
    ("agents.scored_fan", "PlannerScoredFanPolicy"): ("agents.ppo.planner_scored", "PlannerScoredPolicy"),
    ("agents.encoder", "PedestrianEncoder"): ("agents.ppo.encoder", "PedestrianEncoder"),
}


def planner_settings(items: list[str] | None, option: str = "--planner-set") -> dict[str, Any]:
    """``["safety_margin=0.2", "chance_threshold=0"]`` -> MPC settings (values read as YAML,
    checked by :func:`agents.planners.mpc_params`); an item that is the name of a preset
    (:data:`agents.planners.mpc.PRESETS`, e.g. ``contingency``) gives its settings, and later
    items override them; a clear error naming ``option`` and a malformed item."""
    from agents.planners import mpc_params
    from agents.planners.mpc import PRESETS

    out = parse_settings(items, option, nested=False, presets=PRESETS)
    mpc_params(out, option)
    return out


def oracle_override(name: str, option: str | None, spec: str) -> dict[str, Any]:
    """The env ``predictor`` keys of the oracle ``name`` (:data:`TRUTH_FOR_OBSERVED`) with an
    optional weight ``option`` in [0, 1] (``predictor.truth_weight``; default 1, the truth)."""
    out: dict[str, Any] = {"truth_for_observed": list(TRUTH_FOR_OBSERVED[name])}
    if option is not None:
        try:
            weight = float(option)
        except ValueError:
            raise ValueError(f"policy {spec!r}: {name}'s weight {option!r} is not a number") from None
        if not 0.0 <= weight <= 1.0:
            raise ValueError(f"policy {spec!r}: {name}'s weight must be in [0, 1], got {weight:g}")
        out["truth_weight"] = weight
    return out


def oracle_note(override: dict[str, Any]) -> str:
    """Label words of an oracle override (:func:`oracle_override`)."""
    counts = override["truth_for_observed"]
    frames = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
    weight = override.get("truth_weight", 1.0)
    what = "true futures" if weight == 1.0 else f"forecast errors x{1.0 - weight:g}"
    return f"{what} for people seen {frames} frame{'' if frames == '1' else 's'}"


def folder_spec(spec: str) -> tuple[Path, dict[str, Any] | None]:
    """(folder, oracle override or None) of a PPO spec ``<folder>[@<oracle>[:<weight>]]``, oracle
    one of :data:`TRUTH_FOR_OBSERVED`; ``ValueError`` for another suffix."""
    path, sep, tail = spec.partition("@")
    if not sep:
        return Path(path), None
    name, colon, option = tail.partition(":")
    if name not in TRUTH_FOR_OBSERVED:
        raise ValueError(f"policy {spec!r}: after '@' a PPO folder takes one of "
                         f"{tuple(TRUTH_FOR_OBSERVED)}[:<weight>], got {tail!r}")
    return Path(path), oracle_override(name, option if colon else None, spec)


def is_builtin(spec: str) -> bool:
    """A baseline or planner spec (not a PPO folder)."""
    return spec in BASELINES or spec in PLANNERS or spec.startswith("mpc:")


def mpc_settings(spec: str) -> dict[str, Any]:
    """The planner settings of an ``mpc:...@key=value,key=value`` spec (values read as YAML, a
    list in brackets: ``second_speeds=[0.5,1.0]``; checked by :func:`agents.planners.mpc_params`);
    ``{}`` without ``@``."""
    _, sep, tail = spec.partition("@")
    if not sep:
        return {}
    try:
        items = _split_settings(tail)
    except ValueError as err:
        raise ValueError(f"policy {spec!r}: {err}") from None
    return planner_settings(items, f"policy {spec!r}")


def _split_settings(tail: str) -> list[str]:
    """``"a=1,b=[2,3]"`` -> ``["a=1", "b=[2,3]"]``: the commas outside brackets separate;
    unbalanced brackets are an error."""
    items, depth, start = [], 0, 0
    for i, ch in enumerate(tail):
        depth += (ch == "[") - (ch == "]")
        if depth < 0:
            break
        if ch == "," and depth == 0:
            items.append(tail[start:i])
            start = i + 1
    if depth != 0:
        raise ValueError(f"unbalanced brackets in the settings {tail!r}")
    return [*items, tail[start:]]


def mpc_predictor(spec: str, scene: str | None = None) -> dict[str, Any]:
    """The env ``predictor`` override of an ``mpc:<forecaster>[:<option>][@<settings>]`` spec: the
    option is the noise std [m/s] of ``constant_velocity``, or for ``social_implicit`` a folder of
    weights files ``<scene>.pt`` used instead of the shipped ones (resolved when ``scene`` is
    given); the settings (:func:`mpc_settings`) are the planner's."""
    mpc_settings(spec)
    parts = spec.partition("@")[0].split(":")
    if parts[0] == "mpc" and len(parts) == 2 and parts[1] == "none":
        raise ValueError(f"policy {spec!r}: the MPC on the observed velocities is mpc:constant_velocity:0")
    try:
        plugin = _plugin_name(parts)
    except ValueError as err:
        raise ValueError(f"policy {spec!r}: {err}") from None
    if plugin is not None:
        return {"type": plugin}
    if parts[0] != "mpc" or len(parts) not in (2, 3) or parts[1] not in MPC_FORECASTERS:
        raise ValueError(f"policy {spec!r}: expected mpc:<forecaster>[:<noise_std>|:<weights folder>] "
                         f"with forecaster one of {MPC_FORECASTERS}, an installed plug-in or an import "
                         f"path; {unknown_forecaster_message(':'.join(parts[1:]), MPC_FORECASTERS)}")
    if parts[1] in TRUTH_FOR_OBSERVED:
        return {"type": "social_implicit",
                **oracle_override(parts[1], parts[2] if len(parts) == 3 else None, spec)}
    override: dict[str, Any] = {"type": parts[1]}
    if len(parts) == 3 and parts[1] == "social_implicit":
        folder = Path(parts[2])
        if not folder.is_dir():
            raise ValueError(f"policy {spec!r}: weights folder {folder} does not exist")
        if scene is not None:
            weights = folder / f"{scene}.pt"
            if not weights.is_file():
                raise ValueError(f"policy {spec!r}: no weights file {weights} for scene {scene!r}")
            override["weights"] = str(weights)
    elif len(parts) == 3:
        if parts[1] != "constant_velocity":
            raise ValueError(f"policy {spec!r}: a noise level applies to constant_velocity only "
                             "(a weights folder to social_implicit)")
        try:
            override["noise_std"] = float(parts[2])
        except ValueError:
            raise ValueError(f"policy {spec!r}: noise_std {parts[2]!r} is not a number") from None
    if parts[1] in ("ground_truth", "static"):
        override["num_samples"] = 1  # deterministic: one sample carries everything
    return override


def _plugin_name(parts: list[str]) -> str | None:
    """The plug-in forecaster an ``mpc:`` spec's ``:``-separated parts name (an entry point, or
    the import path ``module:factory`` spread over two parts, either with its factory's options
    in brackets: :func:`predictor.plugins.parse_forecaster_name`), or None."""
    if parts[0] != "mpc" or len(parts) not in (2, 3) or parts[1] in MPC_FORECASTERS:
        return None
    name = ":".join(parts[1:])
    base, _ = parse_forecaster_name(name)
    if len(parts) == 3 and is_import_path(base):
        return name
    if len(parts) == 2 and base in installed_plugins():
        return name
    return None


def policy_folders(root: Path = POLICIES_DIR) -> list[Path]:
    """Shipped PPO policy folders (each with ``config.yml`` and ``model.zip``), sorted."""
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if (p / "config.yml").is_file() and (p / "model.zip").is_file())


def _folder_model(folder: Path) -> Path:
    for name in ("model.zip", "best_model.zip", "final_model.zip"):
        if (folder / name).is_file():
            return folder / name
    raise FileNotFoundError(f"{folder}: no model.zip, best_model.zip or final_model.zip")


def read_config(folder: Path, spec: str | None = None) -> dict[str, Any]:
    """The ``config.yml`` of a PPO policy folder, with the names older folders used read as
    today's (``actions: fan`` -> ``candidates``, the ``scored_fan`` entry -> ``planner_scored``,
    the policy class); a clear error when ``folder`` is not a policy folder."""
    path = folder / "config.yml"
    if not path.is_file():
        raise ValueError(f"policy {spec or str(folder)!r}: neither {', '.join(BASELINES + PLANNERS)}, "
                         "an mpc:<forecaster> spec nor a policy folder with config.yml")
    cfg = load_yaml(path)
    pipeline = cfg["pipeline"]
    if "actions" in pipeline:
        pipeline["actions"] = action_mode(pipeline["actions"])
    if "scored_fan" in cfg:
        cfg["planner_scored"] = cfg.pop("scored_fan")
    cfg["policy"] = RENAMED_POLICIES.get(cfg.get("policy"), cfg.get("policy"))
    return cfg


def policy_label(spec: str) -> str:
    """Row label of a policy spec."""
    if spec == "goal":
        return "goal-seeking"
    if spec == "orca":
        return "ORCA"
    if spec == "stand_still":
        return "stand-still"
    if spec == "privileged":
        return "privileged (upper bound)"
    if spec.startswith("mpc:"):
        from agents.planners.mpc import PRESETS

        p, option = mpc_predictor(spec), spec.partition("@")[0].split(":")[2:]
        extra = (f", {oracle_note(p)}" if "truth_for_observed" in p
                 else f", noise {p['noise_std']:g} m/s" if "noise_std" in p
                 else f", weights {option[0]}" if option and p["type"] == "social_implicit" else "")
        for item in _split_settings(spec.partition("@")[2]) if "@" in spec else []:
            if item in PRESETS:
                extra += f", {item}"
                continue
            ((key, value),) = parse_settings([item], f"policy {spec!r}", nested=False).items()
            extra += f", {key} {value}"
        return f"MPC ({p['type']}{extra})"
    folder, oracle = folder_spec(spec)
    cfg = read_config(folder, spec)
    pipeline = cfg["pipeline"]
    label = f"PPO ({pipeline['predictor']['type']}, seed {cfg['seed']}"
    if pipeline.get("planner_costs"):
        label += ", planner-scored"
    elif pipeline.get("actions", "continuous") != "continuous":
        label += ", candidate actions"
    label += "".join(f", {k} {v}" for k, v in (pipeline.get("planner") or {}).items())
    if cfg.get("pretrain") or cfg.get("init_from"):
        label += ", BC"  # warm-started by behaviour cloning (agents/ppo/imitation.py)
        expert = (cfg.get("pretrain") or {}).get("expert", "mpc")
        if expert != "mpc":  # the default teacher goes unnamed
            label += f" of {expert}"
    steps = int(cfg["timesteps"])
    label += f", {steps // 1000}k steps" if steps % 1000 == 0 else f", {steps} steps"
    if (cfg.get("shipped") or {}).get("note"):
        label += f", {cfg['shipped']['note']}"  # ship.py --note
    if oracle is not None:
        label += f"; {oracle_note(oracle)}"
    return label + ")"


def policy_scene(spec: str) -> str | None:
    """The scene a PPO folder was trained on (``None`` for baselines: any scene)."""
    if is_builtin(spec):
        return None
    return str(read_config(folder_spec(spec)[0], spec)["scene"])


def build(spec: str, scene: str, rerun: Any = None, pedestrians: str = "replay",
          arrivals: dict[str, float] | None = None, version: int = 0) -> tuple[Any, Any]:
    """(env, policy) for a spec on ``scene``; ``rerun``: a callable wrapping the raw env;
    ``pedestrians``: ``replay`` or ``reactive`` (the scenario's ``pedestrians.model``);
    ``arrivals``: overrides of the scenario's ``arrivals`` options; ``version``: of the env id
    (1: with the scene map)."""
    scenario = {"pedestrians": {"model": pedestrians}, "arrivals": dict(arrivals or {})}
    import gymnasium as gym

    import crowdenv  # noqa: F401

    env_id = SCENE_ENV_IDS_BY_VERSION[version][scene]
    if spec in ("goal", "orca"):
        env = gym.make(env_id, predictor="none", **scenario)
        if rerun is not None:
            env = rerun(env)
        from agents.baselines import GoalSeekingPolicy, OrcaPolicy

        return env, (GoalSeekingPolicy if spec == "goal" else OrcaPolicy)(env.unwrapped.cfg)
    if spec in BASELINES or spec in PLANNERS or spec.startswith("mpc:"):
        from agents.baselines import StandStillPolicy
        from agents.planners import MpcPolicy, PrivilegedPolicy, mpc_params

        predictor = mpc_predictor(spec, scene) if spec.startswith("mpc:") else {"type": "none"}
        env = gym.make(env_id, config={"predictor": predictor}, **scenario)
        if rerun is not None:
            env = rerun(env)
        if spec == "stand_still":
            return env, StandStillPolicy()
        if spec == "privileged":
            return env, PrivilegedPolicy(env)
        params = mpc_params(mpc_settings(spec))
        return env, MpcPolicy(env.unwrapped.cfg, params, source="samples")
    folder, oracle = folder_spec(spec)
    cfg = read_config(folder, spec)
    if cfg["scene"] != scene:
        raise ValueError(f"{folder}: trained on {cfg['scene']!r}, not {scene!r}")
    pipeline = cfg["pipeline"]
    if oracle is not None and pipeline["predictor"]["type"] != "social_implicit":
        raise ValueError(f"policy {spec!r}: the oracle needs a social_implicit policy, this one "
                         f"observes {pipeline['predictor']['type']!r}")
    bundled = folder / "forecaster.pt"
    trained_with = cfg.get("forecaster_weights")
    now = weights_fingerprint(pipeline["predictor"]["type"], scene)
    if not bundled.is_file() and trained_with and now and trained_with.get("sha256") != now.get("sha256"):
        print(f"warning: {folder} was trained with {trained_with['path']} sha256 "
              f"{str(trained_with.get('sha256'))[:12]}, the env now loads {str(now.get('sha256'))[:12]}",
              file=sys.stderr)
    weights = bundled if bundled.is_file() else None  # the forecaster this policy was trained with
    config = env_overrides(pipeline, forecaster_path=weights)
    if oracle is not None:
        config["predictor"].update(oracle)
    env = gym.make(env_id, config=config, **scenario)
    if rerun is not None:
        env = rerun(env)
    env = wrap_pipeline(env, pipeline)
    checkpoint = _folder_model(folder)
    if checkpoint.name == "best_model.zip":  # a run folder: say which checkpoint the row is
        print(f"note: {folder}: evaluating best_model.zip, the checkpoint chosen by the training-time "
              "evaluations on the evaluation windows; ship.py --which final gives the final one",
              file=sys.stderr)
    model = load_ppo(checkpoint)
    if model.observation_space != env.observation_space:
        raise ValueError(f"{folder}: the model's observation space differs from its pipeline's")
    return env, model


def load_ppo(checkpoint: str | Path) -> Any:
    """An SB3 PPO model from ``checkpoint`` on the CPU; the classes that older files pickled under
    other names (:data:`RENAMED_CLASSES`) are given to SB3 as ``custom_objects``."""
    from stable_baselines3 import PPO

    return PPO.load(checkpoint, device="cpu", custom_objects=_renamed_objects(Path(checkpoint)))


class _RenamingUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        module, name = RENAMED_CLASSES.get((module, name), (module, name))
        return super().find_class(module, name)


def _renamed_objects(checkpoint: Path) -> dict[str, Any]:
    """The saved entries of ``checkpoint`` (its ``data`` file) that name a renamed class, read
    with the new names."""
    with zipfile.ZipFile(checkpoint) as archive:
        data = json.loads(archive.read("data").decode("utf-8"))
    old = {module.encode() for module, _ in RENAMED_CLASSES}
    out = {}
    for key, value in data.items():
        if not isinstance(value, dict) or ":serialized:" not in value:
            continue
        raw = base64.b64decode(value[":serialized:"].encode())
        if any(module in raw for module in old):
            out[key] = _RenamingUnpickler(io.BytesIO(raw)).load()
    return out


def make_env_and_policy(spec: str, scene: str, rerun: Any = None, pedestrians: str = "replay",
                        arrivals: dict[str, float] | None = None) -> tuple[Any, Any]:
    """(env, policy) of ``spec`` on ``scene``: the public name of :func:`build`."""
    return build(spec, scene, rerun, pedestrians, arrivals)


def load_policy(spec: str, scene: str, **kwargs: Any) -> Any:
    """The policy of ``spec`` on ``scene`` (anything with an SB3-style ``predict``); its env is
    built and closed (use :func:`build` to keep it)."""
    env, policy = build(spec, scene, **kwargs)
    env.close()
    return policy


def leaderboard_specs(scene: str | None = None, root: Path = POLICIES_DIR) -> list[str]:
    """The leaderboard's rows: :data:`LEADERBOARD`, then the shipped PPO folders (of ``scene``
    only, when given), those without forecasts before those with, by seed."""
    folders = [p for p in policy_folders(root) if scene is None or policy_scene(str(p)) == scene]
    folders.sort(key=lambda p: (policy_scene(str(p)), _observes_forecasts(p), _seed(p), p.name))
    return [*LEADERBOARD, *(str(p) for p in folders)]


def _observes_forecasts(folder: Path) -> bool:
    return load_yaml(folder / "config.yml")["pipeline"]["predictor"]["type"] != "none"


def _seed(folder: Path) -> int:
    return int(load_yaml(folder / "config.yml")["seed"])
