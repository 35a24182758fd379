"""Benchmark table: every policy on N fixed-seed episodes of each scene's evaluation windows.

    python agents/evaluate.py                          # the leaderboard: all scenes, 200 episodes
    python agents/evaluate.py --scenes eth --episodes 50 --policies goal orca \
        agents/policies/eth_none_seed0

Policies are specs of :mod:`agents.specs` (``goal``, ``orca``, ``stand_still``, ``privileged``,
``mpc:<forecaster>[:<option>][@<setting>=<value>,...]``, a PPO policy folder [``@<oracle>``]).
By default the leaderboard's rows (:func:`agents.specs.leaderboard_specs`): on every scene
stand-still, goal seeking, ORCA, the MPC on constant-velocity forecasts, on ours
(``social_implicit``) and on the true futures (``ground_truth``), the privileged upper bound, then
the scene's shipped PPO folders under ``agents/policies/`` (without forecasts, then with).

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

from agents.files import RUNS_DIR, portable
from agents.specs import (
    build,
    folder_spec,
    is_builtin,
    leaderboard_specs,
    mpc_predictor,
    policy_label,
    policy_scene,
)
from agents.stats import (
    OBSTACLE_KEY,
    PAIRED_OUTCOMES,
    PER_EPISODE_KEYS,
    mcnemar_exact,
    run_episodes,
    summarize,
)
from crowdenv.envs.sampling import WINDOW_PARTS
from crowdenv.ids import SCENE_ENV_IDS, VERSIONS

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
    version: int = 0,
) -> list[dict[str, Any]]:
    """One summary row per (scene, policy) that applies to the scene (``window``: the episodes'
    start-time windows, ``eval`` (the benchmark) or ``train``; ``version``: of the env ids,
    1 = with the scene maps)."""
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
                                      window, version)
            row = make_row(scene, spec, label, results, time.perf_counter() - start, pedestrians, window)
            row["env_version"] = version
            rows.append(row)
            log_row(row, log)
    return rows


def applies(spec: str, scene: str) -> bool:
    """Whether ``spec`` is evaluated on ``scene`` (baselines: every scene; PPO: its own)."""
    trained = policy_scene(spec)
    return trained is None or trained == scene


def episode_results(spec: str, scene: str, seeds: Any, wrap: Any = None, pedestrians: str = "replay",
                    arrivals: dict[str, float] | None = None, window: str = "eval",
                    version: int = 0) -> list[dict[str, Any]]:
    """Each episode's ``episode_metrics`` of ``spec`` on ``scene``, one episode per seed (on the
    ``window`` start-time windows, default the evaluation ones), in a freshly built env
    (:func:`evaluate_on_ray` runs chunks of seeds through this); ``pedestrians`` and
    ``arrivals``: as in :func:`build`."""
    env, policy = build(spec, scene, wrap, pedestrians, arrivals, version)
    try:
        return run_episodes(env, policy, seeds, window=window)
    finally:
        env.close()


def make_row(scene: str, spec: str, label: str, results: list[dict[str, Any]], wall: float,
             pedestrians: str = "replay", window: str = "eval") -> dict[str, Any]:
    """The table row of one (scene, policy) from its episodes' metrics (``wall``: [s])."""
    row = {"scene": scene, "policy": label, "spec": spec, "pedestrians": pedestrians, "window": window,
           **summarize(results), "wall_s": wall}
    row["extra_pred_keys"] = sorted({k for r in results for k in r if k.startswith("pred_")})
    # per-episode outcomes (JSON only) for paired comparisons between rows: success, collision and
    # the collision's kind (agents.stats.FAULT_KEYS, exclusive: at most one is 1 per episode)
    row["per_episode"] = {k: [int(r[k]) for r in results] for k in PER_EPISODE_KEYS}
    return row


def evaluate_on_ray(specs: list[str], scenes: list[str], episodes: int, seed: int, chunk_episodes: int = 50,
                    log: Any = print, progress: bool = True, pedestrians: str = "replay",
                    arrivals: dict[str, float] | None = None, window: str = "eval",
                    version: int = 0) -> list[dict[str, Any]]:
    """:func:`evaluate` with episode chunks as Ray tasks: the same rows (``wall_s``: sum of chunks)."""
    import functools

    from agents import evaluate as this  # by module name, also when run as a script (picklable)
    from agents.ray_tasks import shard_episodes

    cells = [(scene, spec) for scene in scenes for spec in specs if applies(spec, scene)]
    run = functools.partial(this.episode_results, pedestrians=pedestrians, arrivals=arrivals, window=window,
                            version=version)
    done = shard_episodes(cells, seed, episodes, chunk_episodes, run, progress=progress)
    rows = [{**make_row(scene, spec, policy_label(spec), *done[scene, spec], pedestrians, window),
             "env_version": version} for scene, spec in cells]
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
    ref = {r["scene"]: r for r in rows if r["spec"] == reference and "per_episode" in r}
    out: dict[int, dict[str, float]] = {}
    for i, r in enumerate(rows):
        base = ref.get(r["scene"])
        if base is None or base is r or "per_episode" not in r:
            continue
        if len(base["per_episode"]["collision"]) != len(r["per_episode"]["collision"]):
            continue
        out[i] = {k: mcnemar_exact(r["per_episode"][k], base["per_episode"][k])[2] for k in PAIRED_OUTCOMES}
    return out


def _p(value: float | None) -> str:
    if value is None:
        return "-"
    return "<0.001" if value < 0.001 else f"{value:.3f}"


def markdown(rows: list[dict[str, Any]], episodes: int, seed: int, window: str = "eval") -> str:
    """The results table (rates with Wilson 95 % intervals; exact McNemar p against the scene's
    ``mpc:constant_velocity`` row where there is one)."""
    tests = paired_p(rows)
    with_map = any(OBSTACLE_KEY in r for r in rows)  # the envs with a scene map (-v1)
    faults = FAULT_COLUMNS + ((("obstacle", OBSTACLE_KEY),) if with_map else ())
    head = ("| scene | policy | success | collision | timeout | p (collision) | p (success) "
            "| time to goal [s] | path [m] | min dist [m] | intrusion | "
            + " | ".join(c for c, _ in faults) + " | "
            + " | ".join(c for c, _, _ in SOCIAL_COLUMNS) + " | "
            + " | ".join(c for c, _ in PRED_COLUMNS) + " |")
    lines = [head, "|" + "---|" * (11 + len(faults) + len(SOCIAL_COLUMNS) + len(PRED_COLUMNS))]
    for i, r in enumerate(rows):
        t = tests.get(i, {})
        cells = [
            r["scene"], r["policy"], _rate(r, "success"), _rate(r, "collision"), _rate(r, "timeout"),
            _p(t.get("collision")), _p(t.get("success")),
            _num(r["time_to_goal"], 1), _num(r["path_length"], 1), _num(r["min_distance"], 2),
            _num(r["intrusion_ratio"], 2), *(_num(r.get(k), 2) for _, k in faults),
            *(_num(r.get(k), d) for _, k, d in SOCIAL_COLUMNS), *(_num(r.get(k), 2) for _, k in PRED_COLUMNS),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    windows = "evaluation" if window == "eval" else "training"
    lines.append(f"{episodes} episodes per row ({windows} windows, seeds {seed}..{seed + episodes - 1}); "
                 "rates with Wilson 95 % intervals; p: exact McNemar test against the scene's "
                 "MPC (constant_velocity) row on the same episodes; privileged is an upper bound "
                 "(it reads everyone's true future from the replay); min dist between body "
                 "surfaces (negative: overlap); robot fault / ped fault / just appeared"
                 + (" / obstacle" if len(faults) > len(FAULT_COLUMNS) else "")
                 + ": shares of all episodes ending in each kind of collision; SPL, min TTC "
                 "(episodes with a finite one), irregularity, jerk, space compliance: docs/metrics.md.")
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
                         "folders (agents/specs.py; default: the leaderboard's rows)")
    ap.add_argument("--scenes", nargs="+", choices=sorted(SCENE_IDS), default=list(SCENE_IDS))
    ap.add_argument("--episodes", type=int, default=200, help="episodes per policy and scene")
    ap.add_argument("--env-version", type=int, choices=VERSIONS, default=0,
                    help="the env ids' version: 0 open space, 1 with the scene maps' obstacles")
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
    specs = args.policies or leaderboard_specs()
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
                               pedestrians=args.pedestrians, arrivals=_arrivals(args), window=args.window,
                               version=args.env_version)
    else:
        rows = evaluate(specs, args.scenes, args.episodes, args.seed, args.rerun, args.rerun_episodes,
                        log=log, pedestrians=args.pedestrians, arrivals=_arrivals(args), window=args.window,
                        version=args.env_version)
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
