"""Train a PPO robot policy (stable-baselines3 ``MultiInputPolicy``) on a CrowdNav env.

    python agents/train_ppo.py                                   # ETH, its recipe (planner_scored)
    python agents/train_ppo.py --recipe behaviour_cloning --predictor none --seed 1

Hyperparameters come from ``agents/hyperparams/ppo.yml`` (keyed by env id: ``default``, then the
env id's recipe or ``--recipe``, then the env id's own settings). The run folder (``--out``,
default ``runs/ppo/<env>_<predictor>_seed<seed>``) gets:

* ``config.yml``: the recipe's name, resolved hyperparameters, CLI arguments, seed, observation
  pipeline, env config;
* ``evaluations.csv``: one row per periodic evaluation on the scenario's *evaluation* windows
  (fixed episode seeds, deterministic actions);
* ``best_model.zip`` (highest evaluation success rate, fewer collisions breaking ties),
  ``final_model.zip``;
* ``train_log``: progress lines and the measured env steps per second;
* ``forecaster.pt`` (``social_implicit`` only): a copy of ``predictor/weights/<scene>.pt`` taken at
  the start, which every training env loads (the run's forecaster is frozen);
* ``curves.png``: success and collision rates against env steps (and the warm start's rounds);
* ``pretrain.csv`` with a warm start: one row per DAgger round;
* ``curves.rrd`` with ``--rerun``: the evaluation curves as rerun scalars.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

from agents.files import (
    HYPERPARAMS_DIR,
    RUNS_DIR,
    load_yaml,
    portable,
    resolve_portable,
    save_yaml,
    shipped_weights,
    weights_fingerprint,
)
from agents.files import recipe as files_recipe
from agents.ppo.batched_vec_env import BATCHED, BatchedVecEnv
from agents.ppo.candidate_actions import ACTION_MODES
from agents.ppo.imitation import EXPERTS, PretrainConfig
from agents.ppo.pipeline import PREDICTORS, env_factory, make_env, pipeline_for, scene_of
from agents.ppo.planner_scored import init_weights_for_planner
from agents.ppo.split_vec_env import AUTO_LOCAL_MAX_CPUS, VEC_ENV_KINDS, build_vec_env, vec_env_kind
from agents.settings import merge, merge_settings, parse_settings
from agents.specs import planner_settings
from crowdenv.envs.config import SOCIAL_IMPLICIT_TYPES
from crowdenv.ids import ENV_ID_VERSIONS
from predictor.plugins import is_plugin, unknown_forecaster_message

HYPERPARAMS = HYPERPARAMS_DIR / "ppo.yml"
EVAL_SEED = 1_000_000  # evaluation-callback episode seeds (disjoint from evaluate.py's 0..N-1)
# keys of the hyperparameter file that are not PPO constructor arguments
RUN_KEYS = ("recipe", "n_timesteps", "n_envs", "policy", "eval_freq", "n_eval_episodes", "pretrain",
            "critic_warmup", "actions", "planner_costs", "planner_scored", "planner")
#: ``policy_kwargs.features_extractor`` names -> SB3 features extractor classes
FEATURES_EXTRACTORS = {"pedestrian_encoder": "agents.ppo.encoder:PedestrianEncoder", "flatten": None}
SCORED_POLICY = "agents.ppo.planner_scored:PlannerScoredPolicy"  #: the policy class of ``planner_costs``


def _import(target: str) -> Any:
    """The object named ``"module:attribute"``."""
    import importlib

    module, attr = target.split(":")
    return getattr(importlib.import_module(module), attr)


def load_hyperparams(env_id: str, path: Path = HYPERPARAMS, recipe: str | None = None,
                     forecaster: str | None = None) -> dict[str, Any]:
    """The settings of ``recipe`` (default: the env id's ``recipe``, else ``default``'s) for
    ``env_id``: ``default``, then ``recipes.<recipe>``, then the env id's other keys, then the
    recipe's tuning for the env id and ``forecaster`` (``<recipe>.yml`` beside ``path``, where it
    has an entry), each deep-merged onto the last. ``recipe`` in the result names the recipe."""
    table = load_yaml(path)
    if not isinstance(table, dict) or "default" not in table:
        raise ValueError(f"{path}: expected a mapping with a 'default' entry")
    recipes = table.get("recipes") or {}
    entry = dict(table.get(env_id.split(":")[-1]) or {})
    name = recipe or entry.pop("recipe", None) or table["default"].get("recipe")
    entry.pop("recipe", None)
    if name not in recipes:
        raise ValueError(f"{path}: no recipe {name!r} under 'recipes' (known: {sorted(recipes)})")
    tuning = {} if forecaster is None else files_recipe(name, env_id, forecaster, folder=path.parent,
                                                          required=False)
    params: dict[str, Any] = {}
    for layer in (table["default"], recipes[name] or {}, entry, tuning):
        params = merge(params, layer, strict=False)
    params["recipe"] = name
    return params


def override_hyperparams(hp: dict[str, Any], items: list[str] | None) -> dict[str, Any]:
    """``hp`` with ``--hp-set`` items (``learning_rate=lin_1.0e-4``, ``planner_scored.weight_scale=60``;
    values read as YAML) merged on top; an error names a key that ``hp`` does not have."""
    return merge_settings(hp, parse_settings(items, "--hp-set"), "--hp-set")


def linear_schedule(initial: float) -> Callable[[float], float]:
    """SB3 schedule falling linearly from ``initial`` (start of training) to 0 (end)."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


SCHEDULED_KEYS = ("learning_rate", "clip_range")


def resolve_policy_kwargs(ppo_kwargs: dict[str, Any]) -> dict[str, Any]:
    """PPO arguments with ``policy_kwargs.features_extractor`` (a name of
    :data:`FEATURES_EXTRACTORS`) turned into SB3's ``features_extractor_class``."""
    out = dict(ppo_kwargs)
    kwargs = dict(out.get("policy_kwargs") or {})
    name = kwargs.pop("features_extractor", None)
    if name is not None:
        if name not in FEATURES_EXTRACTORS:
            raise ValueError(f"hyperparameter policy_kwargs.features_extractor: expected one of "
                             f"{sorted(FEATURES_EXTRACTORS)}, got {name!r}")
        target = FEATURES_EXTRACTORS[name]
        if target is not None:
            kwargs["features_extractor_class"] = _import(target)
    out["policy_kwargs"] = kwargs
    return out


def resolve_schedules(ppo_kwargs: dict[str, Any]) -> dict[str, Any]:
    """PPO arguments with rl-zoo style ``"lin_<value>"`` strings turned into linear schedules
    (so a longer run anneals over its whole budget); other strings are an error naming the key."""
    out = dict(ppo_kwargs)
    for key in SCHEDULED_KEYS:
        value = out.get(key)
        if isinstance(value, str):
            out[key] = linear_schedule(_lin_value(key, value))
    return out


def ppo_arguments(hp: dict[str, Any]) -> dict[str, Any]:
    """The ``PPO(...)`` keyword arguments of resolved hyperparameters ``hp`` (:func:`load_hyperparams`):
    the run keys dropped, schedules and the features extractor resolved."""
    return resolve_policy_kwargs(resolve_schedules({k: v for k, v in hp.items() if k not in RUN_KEYS}))


def _lin_value(key: str, value: str) -> float:
    """The number of a ``"lin_<number>"`` hyperparameter; a clear error naming ``key`` otherwise."""
    try:
        if value.startswith("lin_"):
            return float(value[4:])
    except ValueError:
        pass
    raise ValueError(f"hyperparameter {key!r}: expected a number or 'lin_<number>', got {value!r}")


def machine_record() -> dict[str, Any]:
    """What a bit-for-bit rerun needs to match: the package versions and the CPU (numpy's
    OpenBLAS picks its float32 kernels by CPU type, see README "Reproducibility")."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    versions = {}
    for name in ("numpy", "torch", "stable-baselines3", "gymnasium", "numba", "pymunk", "scipy"):
        try:
            versions[name] = version(name)
        except PackageNotFoundError:
            versions[name] = None
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    blas = None
    try:
        from threadpoolctl import threadpool_info

        blas = next((f"{i.get('internal_api')} {i.get('version')} {i.get('architecture')}"
                     for i in threadpool_info() if i.get("user_api") == "blas"), None)
    except ImportError:
        pass
    return {"python": platform.python_version(), "packages": versions, "cpu": cpu, "blas": blas,
            "cpu_count": os.cpu_count()}


def default_predictor(scene: str) -> str:
    """``social_implicit`` when ``predictor/weights/<scene>.pt`` exists, else ``constant_velocity``."""
    return "social_implicit" if shipped_weights(scene).is_file() else "constant_velocity"


def predictor_name(name: str) -> str:
    """``--predictor``: a built-in forecaster, ``auto`` or a plug-in name (not loaded here)."""
    if name == "auto" or name in PREDICTORS or is_plugin(name):
        return name
    raise argparse.ArgumentTypeError(unknown_forecaster_message(name, (*PREDICTORS, "auto")))


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="CrowdNav-ETH-v0", help="registered env id")
    ap.add_argument("--recipe", default=None,
                    help="a recipe of --hyperparams' 'recipes' (default: the env id's, e.g. ETH's "
                    "planner_scored; behaviour_cloning: continuous velocities, the MPC cloned first)")
    ap.add_argument("--timesteps", type=int, default=None, help="env steps (default: ppo.yml)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-envs", type=int, default=None, help="envs (default: one per core; see --vec-env)")
    ap.add_argument(
        "--predictor", type=predictor_name, default="auto",
        help=f"forecaster whose mean/covariance the policy sees: one of {', '.join(PREDICTORS)}, auto, "
        "or a plug-in forecaster (an installed entry point's name or package.module:factory, "
        "with its factory's options in brackets if any: kalman[q=0.04,r=1e-4]) "
        "('official': the authors' Social-Implicit checkpoint from the data folder, never copied into "
        "the run; 'none': the no-forecast ablation; 'auto': social_implicit if its weights for the "
        "scene exist, else constant_velocity)",
    )
    ap.add_argument("--out", type=Path, default=None, help="run folder")
    ap.add_argument("--vec-env", choices=("auto", *VEC_ENV_KINDS, BATCHED), default="auto",
                    help="split: env 0 steps in this process, the others in workers; local: all in "
                         "this process; subproc: SB3's SubprocVecEnv; auto: local on machines with "
                         f"at most {AUTO_LOCAL_MAX_CPUS} CPUs (faster there), else split. The same "
                         "results, bit for bit, with each. batched: the native vector env "
                         "(crowdenv.vector: all in this process, one forecast call per step for "
                         "all envs; Social-Implicit samples equal to about 1e-5 m, so its runs "
                         "differ from the others'; reproducible; a warm start's expert envs run local)")
    ap.add_argument("--eval-freq", type=int, default=None, help="env steps between evaluations")
    ap.add_argument("--eval-episodes", type=int, default=None, help="episodes per evaluation")
    ap.add_argument(
        "--memo-forecasts", choices=("auto", "on", "off"), default="auto",
        help="memoise forecasts in the training envs (auto: on for social_implicit and official)",
    )
    ap.add_argument(
        "--forecaster-weights", type=Path, default=None,
        help="social_implicit: weights file to freeze for this run (default predictor/weights/<scene>.pt)",
    )
    ap.add_argument(
        "--pretrain", choices=("auto", "bc", "none"), default="auto",
        help="warm start before PPO: 'bc' (behaviour cloning with DAgger rounds, agents/ppo/imitation.py), "
        "'none', or 'auto' (ppo.yml's pretrain.method)",
    )
    ap.add_argument("--expert", choices=EXPERTS, default=None,
                    help="warm-start expert (default: ppo.yml's pretrain.expert)")
    ap.add_argument("--pretrain-rounds", type=int, default=None, help="DAgger rounds (default: ppo.yml)")
    ap.add_argument("--pretrain-steps", type=int, default=None,
                    help="env steps per DAgger round, all envs together (default: ppo.yml)")
    ap.add_argument("--critic-warmup", type=int, default=None,
                    help="PPO rollouts with the actor frozen after the warm start (default: ppo.yml)")
    ap.add_argument("--actions", choices=("auto", *ACTION_MODES), default="auto",
                    help="'continuous' velocities, or 'candidates': one of the MPC's candidate velocities "
                    "(agents/ppo/candidate_actions.py; cloned by classification); auto: ppo.yml's actions")
    ap.add_argument("--planner-costs", choices=("auto", "on", "off"), default="auto",
                    help="with candidate actions: the observation holds the MPC's terms for every "
                    "candidate (agents/ppo/planner_features.py) and the policy scores the candidates "
                    "from them, starting as the MPC (agents/ppo/planner_scored.py), so --pretrain auto "
                    "means none; auto: ppo.yml's planner_costs")
    ap.add_argument("--init-from", type=Path, default=None,
                    help="start from this model's policy (e.g. another run's pretrained_model.zip) "
                    "instead of a warm start")
    ap.add_argument("--planner-set", action="append", default=None, metavar="KEY=VALUE",
                    help="a setting of the MPC inside the pipeline (planner features), repeatable, "
                    "e.g. safety_margin=0.2 (agents.planners.MpcParams; the candidates are fixed); "
                    "stored in the run's pipeline")
    ap.add_argument("--env-set", action="append", default=None, metavar="KEY=VALUE",
                    help="scenario override for the training envs, repeatable "
                    "(e.g. reward.collision=-1.0); evaluation uses the scenario as it is")
    ap.add_argument("--hyperparams", type=Path, default=HYPERPARAMS)
    ap.add_argument("--hp-set", action="append", default=None, metavar="KEY=VALUE",
                    help="hyperparameter override on top of --hyperparams, repeatable (values read "
                    "as YAML), e.g. learning_rate=lin_1.0e-4; the run's config.yml holds the result")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--rerun", action="store_true", help="also log the curves to <out>/curves.rrd")
    return ap.parse_args(argv)


class Tee:
    """Print to stdout and append to the run's ``train_log``."""

    def __init__(self, path: Path) -> None:
        self.file: TextIO = open(path, "a", encoding="utf-8")  # noqa: SIM115

    def __call__(self, message: str) -> None:
        print(message, flush=True)
        self.file.write(message + "\n")
        self.file.flush()


@dataclasses.dataclass(frozen=True)
class RunSettings:
    """What a run trains, resolved from ``ppo.yml`` and the flags (:func:`resolve_run`)."""

    env_id: str
    hp: dict[str, Any]  #: the recipe's settings with ``--hp-set`` on top (``hp["recipe"]``: its name)
    timesteps: int  #: PPO env steps after the warm start
    n_envs: int
    eval_freq: int  #: env steps, all envs together, between evaluations
    eval_episodes: int
    actions: str
    planner_costs: bool
    pipeline: dict[str, Any]
    memo: bool
    pretrain: PretrainConfig | None  #: ``None``: no warm start
    warm: bool  #: the policy starts as something better than random (a warm start or the planner)
    critic_warmup: int  #: PPO rollouts with the actor frozen


def resolve_run(args: argparse.Namespace) -> RunSettings:
    """The settings of a run from parsed flags, without building an env or a model; resolves
    ``args.predictor`` ``auto`` in place. Every default comes from ``--hyperparams``."""
    env_id = args.env.split(":")[-1]
    scene_of(env_id)
    if args.predictor == "auto":
        args.predictor = default_predictor(scene_of(env_id))
    hp = override_hyperparams(load_hyperparams(env_id, args.hyperparams, args.recipe, args.predictor),
                              args.hp_set)
    if args.forecaster_weights is not None and args.predictor != "social_implicit":
        raise SystemExit(f"--forecaster-weights: only --predictor social_implicit loads a weights file "
                         f"(got --predictor {args.predictor})")
    actions = str(hp.get("actions", "continuous")) if args.actions == "auto" else args.actions
    planner_costs = args.planner_costs == "on" or (
        args.planner_costs == "auto" and bool(hp.get("planner_costs", False)))
    pipeline = pipeline_for(args.predictor, actions=actions, planner_costs=planner_costs,
                            planner=pipeline_planner(hp, args.planner_set),
                            scene_map=ENV_ID_VERSIONS[env_id] >= 1)
    # a planner-scored policy starts as its planner: no warm start unless asked for (--pretrain bc)
    skip_pretrain = args.init_from is not None or (planner_costs and args.pretrain == "auto")
    pretrain_cfg = None if skip_pretrain else pretrain_config(hp, args)
    # planner-scored policies start as the planner: warm without a warm start
    warm = pretrain_cfg is not None or args.init_from is not None or planner_costs
    return RunSettings(
        env_id=env_id,
        hp=hp,
        timesteps=int(args.timesteps if args.timesteps is not None else hp["n_timesteps"]),
        n_envs=int(args.n_envs if args.n_envs is not None else hp["n_envs"]) or (os.cpu_count() or 1),
        eval_freq=int(args.eval_freq if args.eval_freq is not None else hp["eval_freq"]),
        eval_episodes=int(args.eval_episodes if args.eval_episodes is not None else hp["n_eval_episodes"]),
        actions=actions,
        planner_costs=planner_costs,
        pipeline=pipeline,
        memo=args.memo_forecasts == "on" or (
            args.memo_forecasts == "auto" and args.predictor in SOCIAL_IMPLICIT_TYPES),
        pretrain=pretrain_cfg,
        warm=warm,
        critic_warmup=int(args.critic_warmup if args.critic_warmup is not None
                          else hp.get("critic_warmup", 0)) if warm else 0,
    )


def main(argv: list[str] | None = None) -> Path:
    args = parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.ppo.callbacks import EvalOnWindows

    run = resolve_run(args)
    env_id, hp, pipeline, pretrain_cfg = run.env_id, run.hp, run.pipeline, run.pretrain
    timesteps, n_envs, eval_freq, eval_episodes = run.timesteps, run.n_envs, run.eval_freq, run.eval_episodes
    planner_costs, memo, warm, critic_warmup = run.planner_costs, run.memo, run.warm, run.critic_warmup
    predictor_label = args.predictor.replace(":", "-")  # an import path's colon kept out of the path
    out = args.out or RUNS_DIR / "ppo" / f"{env_id}_{predictor_label}_seed{args.seed}"
    out.mkdir(parents=True, exist_ok=True)
    log = Tee(out / "train_log")
    probe = make_env(env_id, pipeline)
    env_config = _plain(probe.unwrapped.cfg)
    probe.close()
    ppo_kwargs = {k: v for k, v in hp.items() if k not in RUN_KEYS}
    env_set = parse_settings(args.env_set, "--env-set")
    config = {
        "algo": "ppo",
        "recipe": hp["recipe"],
        "env_id": env_id,
        "scene": scene_of(env_id),
        "seed": args.seed,
        "timesteps": timesteps,
        "n_envs": n_envs,
        "vec_env": BATCHED if args.vec_env == BATCHED else vec_env_kind(args.vec_env, n_envs),
        "eval_freq": eval_freq,
        "n_eval_episodes": eval_episodes,
        "eval_seed": EVAL_SEED,
        "policy": SCORED_POLICY if planner_costs else hp["policy"],
        "hyperparams": ppo_kwargs,
        "planner_scored": planner_scored_settings(hp, pipeline) if planner_costs else None,
        "pretrain": dataclasses.asdict(pretrain_cfg) if pretrain_cfg else None,
        # the clouds an mpc expert of a policy without forecasts planned on (expert_pipeline)
        "expert_forecaster_weights": (
            weights_fingerprint("social_implicit", scene_of(env_id))
            if pretrain_cfg and expert_pipeline(pipeline, pretrain_cfg) is not pipeline else None
        ),
        "critic_warmup": critic_warmup,
        "init_from": portable(args.init_from) if args.init_from is not None else None,
        "env_set": env_set,
        "pipeline": pipeline,
        "memo_forecasts": memo,
        "forecaster_weights": weights_fingerprint(args.predictor, scene_of(env_id)),
        "cli": {k: (portable(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        "env_config": env_config,
        "machine": machine_record(),
    }
    save_yaml(config, out / "config.yml")

    bundled = None
    if config["forecaster_weights"] and config["forecaster_weights"]["sha256"]:
        # freeze the forecaster for this run: every env loads the run folder's copy
        bundled = str(out / "forecaster.pt")
        source = args.forecaster_weights or resolve_portable(config["forecaster_weights"]["path"])
        shutil.copyfile(source, bundled)
        config["forecaster_weights"]["path"] = portable(source)
        config["forecaster_weights"]["sha256"] = _sha256(Path(bundled))
        config["forecaster_weights"]["copy"] = "forecaster.pt"
        save_yaml(config, out / "config.yml")

    set_random_seed(args.seed)
    fns = [env_factory(f"crowdenv:{env_id}", pipeline, "train", memo, bundled, env_set)
           for _ in range(n_envs)]
    if args.vec_env == BATCHED:
        vec = BatchedVecEnv(f"crowdenv:{env_id}", n_envs, pipeline, "train", memo, bundled, env_set)
    else:
        vec = build_vec_env(fns, args.vec_env)
    vec = VecMonitor(vec)
    policy: Any = hp["policy"]
    ppo_args = ppo_arguments(hp)
    if planner_costs:  # the scored policy class and its head's settings (agents/ppo/planner_scored.py)
        policy = _import(SCORED_POLICY)
        ppo_args["policy_kwargs"].update(config["planner_scored"])
    model = PPO(policy, vec, seed=args.seed, verbose=0, device="cpu", **ppo_args)
    rerun_path = out / "curves.rrd" if args.rerun else None
    callback = EvalOnWindows(
        make_env(env_id, pipeline, "eval", memo, bundled, **env_set),
        out,
        eval_freq=max(1, eval_freq // n_envs),
        n_episodes=eval_episodes,
        seed=EVAL_SEED,
        log=log,
        rerun_path=rerun_path,
    )
    pretrain_s = 0.0
    if pretrain_cfg is not None:
        from agents.ppo.imitation import labelled_env_factory, pretrain

        log(f"warm start: behaviour cloning of the {pretrain_cfg.expert} expert, "
            f"{pretrain_cfg.rounds} DAgger rounds of {pretrain_cfg.steps_per_round} env steps")
        start = time.perf_counter()
        labelled = [labelled_env_factory(f"crowdenv:{env_id}", expert_pipeline(pipeline, pretrain_cfg),
                                         pretrain_cfg.expert, "train", memo, bundled, env_set)
                    for _ in range(n_envs)]
        pvec = build_vec_env(labelled, "local" if args.vec_env == BATCHED else args.vec_env)
        pretrain(model, pvec, pretrain_cfg, args.seed, out, log, progress_bar=not args.no_progress)
        pvec.close()
        pretrain_s = time.perf_counter() - start
        model.save(out / "pretrained_model.zip")
        log(f"warm start done in {pretrain_s:.1f} s -> pretrained_model.zip")
    if args.init_from is not None:
        model.set_parameters(str(args.init_from), exact_match=True, device="cpu")
        log(f"policy initialised from {args.init_from}")
    if warm:
        callback.init_callback(model)
        callback.evaluate_now(0)
        callback.restart_clock()
    log(f"training {env_id} predictor={args.predictor} seed={args.seed} for {timesteps} steps "
        f"with {n_envs} envs ({config['vec_env']} vector env) -> {out}")
    callbacks: list[Any] = [callback]
    if critic_warmup:
        from agents.ppo.callbacks import FreezeActor

        callbacks.append(FreezeActor(critic_warmup, log))
    start = time.perf_counter()
    model.learn(timesteps, callback=callbacks, progress_bar=not args.no_progress)
    wall = time.perf_counter() - start
    model.save(out / "final_model.zip")
    callback.evaluate_now(model.num_timesteps, final=True)
    callback.close()
    vec.close()
    train_time = wall - callback.eval_time
    log(f"done: {model.num_timesteps} env steps in {wall:.1f} s wall "
        f"({callback.eval_time:.1f} s of it evaluating); "
        f"{model.num_timesteps / wall:.0f} env steps/s overall, "
        f"{model.num_timesteps / max(train_time, 1e-9):.0f} env steps/s excluding evaluation")
    config["result"] = {
        "env_steps": int(model.num_timesteps),
        "wall_s": round(wall, 1),
        "eval_s": round(callback.eval_time, 1),
        "env_steps_per_s": round(model.num_timesteps / wall, 1),
        "env_steps_per_s_excluding_eval": round(model.num_timesteps / max(train_time, 1e-9), 1),
        "pretrain_s": round(pretrain_s, 1),
        "best": callback.best,
    }
    save_yaml(config, out / "config.yml")
    from agents.ppo.curves import plot_run

    plot_run(out, f"{env_id}, predictor {args.predictor}, seed {args.seed}")
    return out


def pipeline_planner(hp: dict[str, Any], items: list[str] | None) -> dict[str, Any]:
    """The pipeline's MPC settings: ``ppo.yml``'s ``planner`` with the ``--planner-set`` items on
    top; a clear error naming a setting that :func:`agents.planners.mpc_params` refuses."""
    from agents.planners import mpc_params

    settings = {**(hp.get("planner") or {}), **planner_settings(items)}
    mpc_params(settings, "hyperparameter planner")
    return settings


def planner_scored_settings(hp: dict[str, Any], pipeline: dict[str, Any]) -> dict[str, Any]:
    """The planner-scored head's settings: ``ppo.yml``'s ``planner_scored`` entry, with its initial
    weights matched to the pipeline's planner settings (a ``risk_weight`` rescales the risk's)."""
    settings = dict(hp.get("planner_scored") or {})
    if pipeline.get("planner"):
        settings["init_weights"] = init_weights_for_planner(settings.get("init_weights"), pipeline["planner"])
    return settings


def pretrain_config(hp: dict[str, Any], args: argparse.Namespace) -> PretrainConfig | None:
    """The warm-start settings: ppo.yml's ``pretrain`` section with the CLI flags on top
    (``None``: no warm start)."""
    section = dict(hp.get("pretrain") or {})
    method = section.pop("method", "none")
    if args.pretrain != "auto":
        method = args.pretrain
    if method == "none":
        return None
    if method != "bc":
        raise ValueError(f"hyperparameter pretrain.method: expected 'bc' or 'none', got {method!r}")
    for key, value in (("expert", args.expert), ("rounds", args.pretrain_rounds),
                       ("steps_per_round", args.pretrain_steps)):
        if value is not None:
            section[key] = value
    known = {f.name for f in dataclasses.fields(PretrainConfig)}
    unknown = sorted(set(section) - known)
    if unknown:
        raise ValueError(f"hyperparameter pretrain: unknown keys {unknown}; expected {sorted(known)}")
    return PretrainConfig(**section)


def expert_pipeline(pipeline: dict[str, Any], cfg: PretrainConfig) -> dict[str, Any]:
    """The pipeline of the warm start's labelled envs: the policy's own, except that an ``mpc``
    expert of a policy without forecasts plans on Social-Implicit clouds the policy never sees
    (the pipeline's key filter drops them)."""
    if cfg.expert == "mpc" and pipeline["predictor"]["type"] == "none":
        return {**pipeline, "predictor": {"type": "social_implicit"}}
    return pipeline


def _sha256(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def _plain(obj: Any) -> Any:
    """Dataclasses/tuples -> plain dicts/lists (for YAML)."""
    import dataclasses

    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


if __name__ == "__main__":
    main()
