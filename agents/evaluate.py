"""Benchmark table: every policy on N fixed-seed episodes of each scene's evaluation windows.

    python agents/evaluate.py                          # default policies, all scenes, 200 episodes
    python agents/evaluate.py --scenes eth --episodes 50 --policies goal orca agents/policies/eth_none

Policies: ``goal`` (straight at the goal), ``orca`` (ORCA, the robot taking full responsibility),
``stand_still`` (the zero action), ``privileged`` (MPC on everyone's true future from the replay:
an upper bound), ``mpc:<forecaster>[:<option>][@<setting>=<value>,...]`` (MPC on the
observation's forecast clouds, with those ``MpcParams`` settings; a setting may be a preset's
name, e.g. ``mpc:social_implicit@recourse``, the MPC with recourse of docs/planners.md;
forecaster = an env ``predictor.type``: ``social_implicit`` (optional folder of ``<scene>.pt``
weights, e.g. an earlier stage's), ``official``, ``constant_velocity`` (optional noise [m/s],
e.g. ``mpc:constant_velocity:0``), ``static``, ``ground_truth``; or
``none``: the observed velocities extrapolated; or a diagnostic oracle, ``truth_short`` /
``truth_full`` / ``truth_once`` / ``truth_few``: Social-Implicit, except that people observed
for 1-7 frames / all 8 frames / 1 frame / 2-7 frames get their recorded future,
``predictor.truth_for_observed``; option a weight w in [0, 1], ``predictor.truth_weight``:
their samples' errors scaled by 1 - w instead), and PPO policy folders (``model.zip`` +
``config.yml`` holding the observation pipeline it was trained with; a
training run folder works too: its ``best_model.zip`` is used, with a note on stderr). A
Social-Implicit PPO folder followed by ``@truth_short`` or ``@truth_full`` (optionally
``:<weight>``) runs with that oracle in its observation (the policy unchanged: what it would
gain from better forecasts of those people). By default: both
baselines on every scene and every folder under ``agents/policies/`` on its own scene.

Episode ``i`` uses ``reset(seed=seed + i, options={"window": "eval"})`` for every policy, so all
policies face the same start times, starts and goals. ``--pedestrians reactive`` evaluates
with pedestrians who avoid the robot (``pedestrians={"model": "reactive"}``; default
``replay``). Writes ``results.csv``, ``results.json`` and
``results.md`` to ``--out`` and prints the markdown table. Rates come with Wilson 95 % intervals.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from agents.common import (
    POLICIES_DIR,
    RUNS_DIR,
    env_overrides,
    load_yaml,
    parse_planner_set,
    portable,
    weights_fingerprint,
    wrap_pipeline,
)
from crowdenv.envs.sampling import WINDOW_PARTS
from crowdenv.ids import SCENE_ENV_IDS

BASELINES = ("goal", "orca")
PLANNERS = ("stand_still", "privileged")  # env without forecasts, like the baselines
#: the benchmark table's rows without --policies (the shipped PPO folders follow)
DEFAULT_POLICIES = (
    "stand_still", "goal", "orca", "mpc:social_implicit", "mpc:constant_velocity", "mpc:ground_truth",
    "mpc:none", "privileged",
)
#: diagnostic oracles: Social-Implicit, with the recorded future for people observed this many frames
TRUTH_FOR_OBSERVED = {"truth_short": tuple(range(1, 8)), "truth_full": (8,), "truth_once": (1,),
                      "truth_few": tuple(range(2, 8))}
MPC_FORECASTERS = ("social_implicit", "official", "constant_velocity", "static", "ground_truth", "none",
                   *TRUTH_FOR_OBSERVED)
#: the row every other row of a scene is paired with (exact McNemar) in the markdown table
REFERENCE_SPEC = "mpc:constant_velocity"
SCENE_IDS = SCENE_ENV_IDS
PRED_COLUMNS = (("AMD", "pred_amd"), ("AMV", "pred_amv"), ("ADE", "pred_ade"), ("FDE", "pred_fde"),
                ("KDE", "pred_kde"))
FAULT_COLUMNS = (("robot fault", "collision_robot_fault"), ("ped fault", "collision_pedestrian_fault"),
                 ("just appeared", "collision_just_appeared"))
SOCIAL_COLUMNS = (("SPL", "spl", 2), ("min TTC [s]", "min_ttc", 2),
                  ("irregularity [rad/m]", "path_irregularity", 2), ("jerk [m/s³]", "jerk", 1),
                  ("space compl.", "space_compliance", 2))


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
    return parse_planner_set(items, f"policy {spec!r}")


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
    weights files ``<scene>.pt`` used instead of the shipped ones (e.g. an earlier stage's;
    resolved when ``scene`` is given); the settings (:func:`mpc_settings`) are the planner's."""
    mpc_settings(spec)
    parts = spec.partition("@")[0].split(":")
    if parts[0] != "mpc" or len(parts) not in (2, 3) or parts[1] not in MPC_FORECASTERS:
        raise ValueError(f"policy {spec!r}: expected mpc:<forecaster>[:<noise_std>|:<weights folder>] "
                         f"with forecaster one of {MPC_FORECASTERS}")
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
                 else f", weights {option[0]}" if option else "")
        for item in _split_settings(spec.partition("@")[2]) if "@" in spec else []:
            key, _, value = item.partition("=")
            extra += f", {item}" if item in PRESETS else f", {key} {yaml.safe_load(value)}"
        return f"MPC ({p['type']}{extra})"
    from agents.train_ppo import load_hyperparams

    folder, oracle = folder_spec(spec)
    cfg = load_yaml(folder / "config.yml")
    label = f"PPO ({cfg['pipeline']['predictor']['type']}, seed {cfg['seed']}"
    if cfg["pipeline"].get("residual"):
        label += ", residual"
    if cfg["pipeline"].get("actions", "continuous") != "continuous":
        label += f", {cfg['pipeline']['actions']} actions"
    if cfg["pipeline"].get("planner_costs"):
        label += " scored by the MPC's terms"
    label += "".join(f", {k} {v}" for k, v in (cfg["pipeline"].get("planner") or {}).items())
    if cfg.get("hard_starts"):
        label += f", hard starts {cfg['hard_starts']['share']:g}"  # agents/hard_starts.py
    if cfg.get("pretrain") or cfg.get("init_from"):
        label += ", BC"  # warm-started by behaviour cloning (agents/imitation.py)
        expert = (cfg.get("pretrain") or {}).get("expert", "mpc")
        if expert != "mpc":  # the default teacher goes unnamed (the labels of earlier rows)
            label += f" of {expert}"
    if int(cfg["timesteps"]) != int(load_hyperparams(cfg["env_id"])["n_timesteps"]):
        label += f", {int(cfg['timesteps']) // 1000}k steps"  # not the default budget
    if (cfg.get("shipped") or {}).get("note"):
        label += f", {cfg['shipped']['note']}"  # ship.py --note
    if oracle is not None:
        label += f"; {oracle_note(oracle)}"
    return label + ")"


def policy_scene(spec: str) -> str | None:
    """The scene a PPO folder was trained on (``None`` for baselines: any scene)."""
    if is_builtin(spec):
        return None
    return str(load_yaml(folder_spec(spec)[0] / "config.yml")["scene"])


def build(spec: str, scene: str, rerun: Any = None, pedestrians: str = "replay",
          arrivals: dict[str, float] | None = None) -> tuple[Any, Any]:
    """(env, policy) for a spec on ``scene``; ``rerun``: a callable wrapping the raw env;
    ``pedestrians``: ``replay`` or ``reactive`` (the scenario's ``pedestrians.model``);
    ``arrivals``: overrides of the scenario's ``arrivals`` options."""
    scenario = {"pedestrians": {"model": pedestrians}, "arrivals": dict(arrivals or {})}
    import gymnasium as gym

    import crowdenv  # noqa: F401

    env_id = SCENE_IDS[scene]
    if spec in BASELINES:
        env = gym.make(env_id, predictor="none", **scenario)
        if rerun is not None:
            env = rerun(env)
        if spec == "goal":
            from crowdenv.baselines import GoalSeekingPolicy

            return env, GoalSeekingPolicy(env.unwrapped.cfg)
        from agents.baselines import OrcaPolicy

        return env, OrcaPolicy(env.unwrapped.cfg)
    if spec in PLANNERS or spec.startswith("mpc:"):
        from agents.planners import MpcPolicy, PrivilegedPolicy, StandStillPolicy, mpc_params

        predictor = mpc_predictor(spec, scene) if spec.startswith("mpc:") else {"type": "none"}
        env = gym.make(env_id, config={"predictor": predictor}, **scenario)
        if rerun is not None:
            env = rerun(env)
        if spec == "stand_still":
            return env, StandStillPolicy()
        if spec == "privileged":
            return env, PrivilegedPolicy(env)
        source = "velocity" if predictor["type"] == "none" else "samples"
        params = mpc_params(mpc_settings(spec))
        return env, MpcPolicy(env.unwrapped.cfg, params, source=source)
    from stable_baselines3 import PPO

    folder, oracle = folder_spec(spec)
    cfg = load_yaml(folder / "config.yml")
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
    model = PPO.load(checkpoint, device="cpu")
    if model.observation_space != env.observation_space:
        raise ValueError(f"{folder}: the model's observation space differs from its pipeline's")
    return env, model


def evaluate(
    specs: list[str],
    scenes: list[str],
    episodes: int,
    seed: int,
    rerun_path: Path | None = None,
    rerun_episodes: int = 3,
    log: Any = print,
    pedestrians: str = "replay",
    arrivals: dict[str, float] | None = None,
    window: str = "eval",
) -> list[dict[str, Any]]:
    """One summary row per (scene, policy) that applies to the scene (``window``: the episodes'
    start-time windows, ``eval`` (the benchmark) or ``train``)."""
    rows = []
    for scene in scenes:
        for spec in specs:
            if not applies(spec, scene):
                continue
            label = policy_label(spec)
            wrap = None
            if rerun_path is not None:
                single = len(specs) * len(scenes) == 1
                wrap = _recorder(rerun_path, scene, label, rerun_episodes, single=single)
            start = time.perf_counter()
            results = episode_results(spec, scene, range(seed, seed + episodes), wrap, pedestrians, arrivals,
                                      window)
            row = make_row(scene, spec, label, results, time.perf_counter() - start, pedestrians, window)
            rows.append(row)
            log_row(row, log)
    return rows


def applies(spec: str, scene: str) -> bool:
    """Whether ``spec`` is evaluated on ``scene`` (baselines: every scene; PPO: its own)."""
    trained = policy_scene(spec)
    return trained is None or trained == scene


def episode_results(spec: str, scene: str, seeds: Any, wrap: Any = None, pedestrians: str = "replay",
                    arrivals: dict[str, float] | None = None, window: str = "eval") -> list[dict[str, Any]]:
    """Each episode's ``episode_metrics`` of ``spec`` on ``scene``, one episode per seed (on the
    ``window`` start-time windows, default the evaluation ones), in a freshly built env
    (:func:`evaluate_on_ray` runs chunks of seeds through this); ``pedestrians`` and
    ``arrivals``: as in :func:`build`."""
    from agents.metrics import run_episodes

    env, policy = build(spec, scene, wrap, pedestrians, arrivals)
    try:
        return run_episodes(env, policy, seeds, window=window)
    finally:
        env.close()


def make_row(scene: str, spec: str, label: str, results: list[dict[str, Any]], wall: float,
             pedestrians: str = "replay", window: str = "eval") -> dict[str, Any]:
    """The table row of one (scene, policy) from its episodes' metrics (``wall``: [s])."""
    from agents.metrics import PER_EPISODE_KEYS, summarize

    row = {"scene": scene, "policy": label, "spec": spec, "pedestrians": pedestrians, "window": window,
           **summarize(results), "wall_s": wall}
    row["extra_pred_keys"] = sorted({k for r in results for k in r if k.startswith("pred_")})
    # per-episode outcomes (JSON only) for paired comparisons between rows: success, collision and
    # the collision's kind (agents.metrics.FAULT_KEYS, exclusive: at most one is 1 per episode)
    row["per_episode"] = {k: [int(r[k]) for r in results] for k in PER_EPISODE_KEYS}
    return row


def evaluate_on_ray(specs: list[str], scenes: list[str], episodes: int, seed: int, chunk_episodes: int = 50,
                    log: Any = print, progress: bool = True, pedestrians: str = "replay",
                    arrivals: dict[str, float] | None = None, window: str = "eval") -> list[dict[str, Any]]:
    """:func:`evaluate` with episode chunks as Ray tasks: the same rows (``wall_s``: sum of chunks)."""
    import functools

    from agents import evaluate as this  # by module name, also when run as a script (picklable)
    from agents.ray_tasks import shard_episodes

    cells = [(scene, spec) for scene in scenes for spec in specs if applies(spec, scene)]
    run = functools.partial(this.episode_results, pedestrians=pedestrians, arrivals=arrivals, window=window)
    done = shard_episodes(cells, seed, episodes, chunk_episodes, run, progress=progress)
    rows = [make_row(scene, spec, policy_label(spec), *done[scene, spec], pedestrians, window)
            for scene, spec in cells]
    for row in rows:
        log_row(row, log)
    return rows


def log_row(row: dict[str, Any], log: Any = print) -> None:
    log(f"{row['scene']:6s} {row['policy']:28s} success {row['success']:.3f} collision "
        f"{row['collision']:.3f} timeout {row['timeout']:.3f} ({row['wall_s']:.1f} s)")


def _recorder(path: Path, scene: str, label: str, episodes: int, single: bool) -> Any:
    """A function wrapping an env in ``crowdenv.wrappers.RerunRecorder`` (if that exists)."""
    try:
        from crowdenv.wrappers import RerunRecorder
    except ImportError:  # pragma: no cover - the wrapper ships with crowdenv
        print("warning: crowdenv.wrappers.RerunRecorder not available; --rerun ignored", file=sys.stderr)
        return None
    if single:
        target = path
    else:  # one file per (scene, policy): the recorder's entity paths are per env
        tag = "".join(c if c.isalnum() else "_" for c in f"{scene}_{label}").strip("_")
        target = path.with_name(f"{path.stem}_{tag}{path.suffix or '.rrd'}")
    target.parent.mkdir(parents=True, exist_ok=True)

    def wrap(env: Any) -> Any:
        return RerunRecorder(env, target, application_id=f"crowdenv_eval_{scene}", max_episodes=episodes)

    return wrap


def _num(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}f}"


def _rate(row: dict[str, Any], key: str) -> str:
    return f"{row[key]:.2f} [{row[key + '_lo']:.2f}, {row[key + '_hi']:.2f}]"


def paired_p(rows: list[dict[str, Any]], reference: str = REFERENCE_SPEC) -> dict[int, dict[str, float]]:
    """Exact McNemar p of every row against the ``reference`` spec's row of its scene (same
    episodes), for collision and success; rows of scenes without the reference are left out."""
    from agents.compare import OUTCOMES, mcnemar_exact

    ref = {r["scene"]: r for r in rows if r["spec"] == reference and "per_episode" in r}
    out: dict[int, dict[str, float]] = {}
    for i, r in enumerate(rows):
        base = ref.get(r["scene"])
        if base is None or base is r or "per_episode" not in r:
            continue
        if len(base["per_episode"]["collision"]) != len(r["per_episode"]["collision"]):
            continue
        out[i] = {k: mcnemar_exact(r["per_episode"][k], base["per_episode"][k])[2] for k in OUTCOMES}
    return out


def _p(value: float | None) -> str:
    if value is None:
        return "-"
    return "<0.001" if value < 0.001 else f"{value:.3f}"


def markdown(rows: list[dict[str, Any]], episodes: int, seed: int, window: str = "eval") -> str:
    """The results table (rates with Wilson 95 % intervals; exact McNemar p against the scene's
    ``mpc:constant_velocity`` row where there is one)."""
    tests = paired_p(rows)
    head = ("| scene | policy | success | collision | timeout | p (collision) | p (success) "
            "| time to goal [s] | path [m] | min dist [m] | intrusion | "
            + " | ".join(c for c, _ in FAULT_COLUMNS) + " | "
            + " | ".join(c for c, _, _ in SOCIAL_COLUMNS) + " | "
            + " | ".join(c for c, _ in PRED_COLUMNS) + " |")
    lines = [head, "|" + "---|" * (11 + len(FAULT_COLUMNS) + len(SOCIAL_COLUMNS) + len(PRED_COLUMNS))]
    for i, r in enumerate(rows):
        t = tests.get(i, {})
        cells = [
            r["scene"], r["policy"], _rate(r, "success"), _rate(r, "collision"), _rate(r, "timeout"),
            _p(t.get("collision")), _p(t.get("success")),
            _num(r["time_to_goal"], 1), _num(r["path_length"], 1), _num(r["min_distance"], 2),
            _num(r["intrusion_ratio"], 2), *(_num(r.get(k), 2) for _, k in FAULT_COLUMNS),
            *(_num(r.get(k), d) for _, k, d in SOCIAL_COLUMNS), *(_num(r.get(k), 2) for _, k in PRED_COLUMNS),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    windows = "evaluation" if window == "eval" else "training"
    lines.append(f"{episodes} episodes per row ({windows} windows, seeds {seed}..{seed + episodes - 1}); "
                 "rates with Wilson 95 % intervals; p: exact McNemar test against the scene's "
                 "MPC (constant_velocity) row on the same episodes; privileged is an upper bound "
                 "(it reads everyone's true future from the replay); min dist between body "
                 "surfaces (negative: overlap); robot fault / ped fault / just appeared: shares of all "
                 "episodes ending in each kind of collision; SPL, min TTC (episodes with a finite one), "
                 "irregularity, jerk, space compliance: docs/social_metrics.md.")
    return "\n".join(lines)


def write(rows: list[dict[str, Any]], out: Path, episodes: int, seed: int, argv: list[str],
          window: str = "eval") -> None:
    out.mkdir(parents=True, exist_ok=True)
    fields = [k for k in rows[0] if k not in ("extra_pred_keys", "per_episode")] if rows else []
    with open(out / "results.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in fields})
    meta = {"episodes": episodes, "seed": seed, "window": window,
            "command": "python agents/evaluate.py " + " ".join(argv)}
    with open(out / "results.json", "w", encoding="utf-8") as f:
        json.dump({**meta, "rows": rows}, f, indent=2, allow_nan=True)
    (out / "results.md").write_text(markdown(rows, episodes, seed, window) + "\n", encoding="utf-8")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policies", nargs="+", default=None,
                    help="goal, orca, stand_still, privileged, mpc:<forecaster>[:<noise>|:<weights "
                         "folder>][@<setting>=<value>,...] (MpcParams) and/or PPO "
                         "folders (default: the planners and baselines of DEFAULT_POLICIES, then "
                         "agents/policies/*)")
    ap.add_argument("--scenes", nargs="+", choices=sorted(SCENE_IDS), default=list(SCENE_IDS))
    ap.add_argument("--episodes", type=int, default=200, help="episodes per policy and scene")
    ap.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    ap.add_argument("--out", type=Path, default=RUNS_DIR / "eval", help="results folder")
    ap.add_argument("--window", choices=WINDOW_PARTS, default="eval",
                    help="start-time windows of the episodes: eval (the benchmark, default) or train "
                         "(the windows policies are trained on, for diagnosis)")
    ap.add_argument("--pedestrians", choices=("replay", "reactive"), default="replay",
                    help="replayed pedestrians (default) or reactive ones that avoid the robot")
    ap.add_argument("--start-goal-clearance", type=float, default=None, metavar="M",
                    help="arrivals.start_goal_clearance [m]: start and goal this far from where tracks begin")
    ap.add_argument("--intangible-time", type=float, default=None, metavar="S",
                    help="arrivals.intangible_time [s]: contacts in a track's first seconds end no episode")
    ap.add_argument("--rerun", type=Path, default=None, help="record episodes to this .rrd file")
    ap.add_argument("--rerun-episodes", type=int, default=3, help="episodes recorded per row")
    ap.add_argument("--ray", action="store_true",
                    help="shard scenes x policies x episode chunks as Ray tasks (same table as serial)")
    ap.add_argument("--chunk-episodes", type=int, default=50, help="--ray: episodes per task")
    ap.add_argument("--address", default=None,
                    help="--ray: running cluster ('auto', 'ray://host:port'); default a local Ray")
    ap.add_argument("--num-cpus", type=int, default=None, help="--ray, local Ray: CPUs (default all)")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(argv)
    import torch

    torch.set_num_threads(1)
    specs = args.policies or [*DEFAULT_POLICIES, *(str(p) for p in policy_folders())]
    for spec in specs:
        if spec.startswith("mpc:"):
            try:
                mpc_predictor(spec)
            except ValueError as e:
                raise SystemExit(f"--policies: {e}") from None
        elif not is_builtin(spec):
            try:
                folder, _ = folder_spec(spec)
            except ValueError as e:
                raise SystemExit(f"--policies: {e}") from None
            if not (folder / "config.yml").is_file():
                raise SystemExit(f"--policies: {spec!r} is neither a baseline/planner nor a folder "
                                 "with config.yml")
    start = time.perf_counter()
    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    if args.ray:
        if args.rerun is not None:
            raise SystemExit("--rerun records in one process; run it without --ray")
        from agents.ray_tasks import init_ray

        init_ray(args.address, args.num_cpus)
        rows = evaluate_on_ray(specs, args.scenes, args.episodes, args.seed, args.chunk_episodes, log=log,
                               pedestrians=args.pedestrians, arrivals=_arrivals(args), window=args.window)
    else:
        rows = evaluate(specs, args.scenes, args.episodes, args.seed, args.rerun, args.rerun_episodes,
                        log=log, pedestrians=args.pedestrians, arrivals=_arrivals(args), window=args.window)
    for r in rows:  # portable paths in the outputs
        r["spec"] = _relative(r["spec"])
    write(rows, args.out, args.episodes, args.seed, argv, args.window)
    print(markdown(rows, args.episodes, args.seed, args.window))
    wall = time.perf_counter() - start
    print(f"\n{len(rows)} rows in {wall:.0f} s; results in {args.out}", file=sys.stderr)
    return rows


def _arrivals(args: argparse.Namespace) -> dict[str, float]:
    """The ``arrivals`` overrides given on the command line."""
    out = {}
    if args.start_goal_clearance is not None:
        out["start_goal_clearance"] = args.start_goal_clearance
    if args.intangible_time is not None:
        out["intangible_time"] = args.intangible_time
    return out


def _relative(spec: str) -> str:
    if is_builtin(spec):
        return spec
    folder, sep, oracle = spec.partition("@")
    path = portable(folder) if Path(folder).exists() else folder
    return f"{path}{sep}{oracle}"


if __name__ == "__main__":
    main()
