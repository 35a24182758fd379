"""Training and evaluation grids (scenes x forecasters x seeds) as Ray tasks.

    python -m agents.tools.sweep --scenes eth hotel --predictors social_implicit none --seeds 0 1
    python -m agents.tools.sweep --config grid.yml --address auto          # on a running Ray cluster
    python -m agents.tools.sweep --report runs/sweep                       # reprint, no retraining

Every trial trains with ``agents/train_ppo.py`` (any of its options can be added: they are
passed on to every trial, e.g. ``--eval-freq 40000``) and is then evaluated on the benchmark's
episodes (``agents/evaluate.py``: episode i = ``reset(seed=table_seed + i)`` on the evaluation
windows, ``--table-episodes`` of them), in its own folder ``<out>/trials/<scene>_<predictor>_seed<seed>/``.
The baselines (goal seeking, ORCA, stand still) are evaluated on the same episodes of every scene
(``<out>/baselines/``). Each trial is a Ray task declaring ``--n-envs`` CPUs (default 1: one env
process per trial, so a 2-CPU machine runs two trials at once); each baseline one CPU.

Restartable: a trial or baseline whose ``result.json`` exists is skipped; an unfinished one is
cleared and run again. A failed trial is reported with the end of its ``trial.log`` and does not
stop the others (the exit status is then 1). At the end ``<out>/results.{md,csv,json}`` hold the
aggregated table (seeds pooled, Wilson 95 % intervals, exact McNemar tests of each variant
against the ``none`` ablation and against ORCA) and ``<out>/curves_<scene>.png`` the learning
curves. On a cluster, ``--out`` must be on storage every node mounts at the same path (e.g.
NFS), and every node needs the project installed and the data (``CROWDNAV_DATA_DIR`` is passed on).

A YAML grid (``--config``) may hold ``scenes``, ``predictors``, ``seeds``, ``scene_seeds`` (a
mapping scene -> seeds replacing ``seeds`` for that scene), ``timesteps``,
``table_episodes``, ``table_seed``, ``baselines`` and ``train_args`` (a list of
``train_ppo.py`` arguments); flags given on the command line win.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path
from typing import Any

from agents.evaluate import SCENE_IDS
from agents.files import RUNS_DIR, load_yaml, save_yaml
from agents.ppo.pipeline import PREDICTORS
from agents.specs import BASELINES, is_builtin, mpc_predictor
from agents.tools.sweep_grid import baseline_specs, n_envs, trial_specs
from agents.tools.trial import RESULT, SPEC, write_json_atomic
from predictor.plugins import is_plugin, unknown_forecaster_message

DEFAULT_PREDICTORS = ("social_implicit", "none")
GRID_KEYS = ("scenes", "predictors", "seeds", "scene_seeds", "timesteps", "table_episodes", "table_seed",
             "baselines", "train_args")
# train_ppo.py options the sweep sets itself
OWN_TRAIN_OPTIONS = ("--env", "--seed", "--predictor", "--out", "--timesteps", "--no-progress")
PATH_TRAIN_OPTIONS = ("--hyperparams", "--forecaster-weights")  # train_ppo.py options naming files


def parse_args(argv: list[str] | None = None) -> tuple[argparse.Namespace, list[str]]:
    """The sweep's own options and the ``train_ppo.py`` options passed on to every trial."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False,
                                 epilog="Other options are passed on to agents/train_ppo.py.")
    ap.add_argument("--config", type=Path, default=None, help="YAML grid (flags override it)")
    ap.add_argument("--scenes", nargs="+", choices=sorted(SCENE_IDS), default=None)
    ap.add_argument("--predictors", nargs="+", default=None, metavar="PREDICTOR",
                    help=f"the trials' train_ppo.py --predictor values: {', '.join(PREDICTORS)} or a "
                    "plug-in forecaster (an entry point's name or package.module:factory, options in "
                    "brackets: kalman[q=0.04])")
    ap.add_argument("--seeds", nargs="+", type=int, default=None)
    ap.add_argument("--timesteps", type=int, default=None, help="env steps per trial (default ppo.yml)")
    ap.add_argument("--table-episodes", type=int, default=None, help="evaluation episodes (default 200)")
    ap.add_argument("--table-seed", type=int, default=None, help="episode i uses table_seed + i (default 0)")
    ap.add_argument("--baselines", nargs="*", default=None,
                    help="baselines and planners evaluated per scene (agents/evaluate.py specs such as "
                    "goal, orca, mpc:social_implicit; default " + " ".join(BASELINES) + ")")
    ap.add_argument("--out", type=Path, default=RUNS_DIR / "sweep", help="sweep folder")
    ap.add_argument("--address", default=None, help="running Ray cluster: 'auto' or 'ray://host:port'")
    ap.add_argument("--num-cpus", type=int, default=None, help="local Ray's CPUs (default: all)")
    ap.add_argument("--no-progress", action="store_true", help="no progress display")
    ap.add_argument("--report", type=Path, default=None, metavar="FOLDER",
                    help="only rebuild and print the table and plots of a sweep folder")
    return ap.parse_known_args(argv)


def resolve_grid(args: argparse.Namespace, passthrough: list[str]) -> dict[str, Any]:
    """The grid from ``--config`` with the command-line flags on top, checked."""
    grid: dict[str, Any] = {}
    if args.config is not None:
        grid = load_yaml(args.config) or {}
        if not isinstance(grid, dict):
            raise SystemExit(f"{args.config}: expected a mapping of {GRID_KEYS}")
        unknown = sorted(set(grid) - set(GRID_KEYS))
        if unknown:
            raise SystemExit(f"{args.config}: unknown key(s) {unknown}; expected some of {GRID_KEYS}")
    for key in GRID_KEYS[:-1]:
        if getattr(args, key, None) is not None:  # scene_seeds: YAML only
            grid[key] = getattr(args, key)
    grid.setdefault("scenes", ["eth"])
    grid.setdefault("predictors", list(DEFAULT_PREDICTORS))
    grid.setdefault("seeds", [0])
    grid.setdefault("timesteps", None)
    grid.setdefault("table_episodes", 200)
    grid.setdefault("table_seed", 0)
    grid.setdefault("baselines", list(BASELINES))
    grid["train_args"] = [str(a) for a in grid.get("train_args") or []] + passthrough
    for scene in grid["scenes"]:
        if scene not in SCENE_IDS:
            raise SystemExit(f"scenes: unknown scene {scene!r}; expected one of {sorted(SCENE_IDS)}")
    for pred in grid["predictors"]:
        if pred not in PREDICTORS and not is_plugin(pred):
            raise SystemExit(f"predictors: {unknown_forecaster_message(str(pred), PREDICTORS)}")
    for policy in grid["baselines"]:
        if not is_builtin(policy):
            raise SystemExit(f"baselines: unknown baseline {policy!r}; expected agents/evaluate.py "
                             f"baseline or planner specs ({', '.join(BASELINES)}, mpc:<forecaster>, ...)")
        if policy.startswith("mpc:"):
            try:
                mpc_predictor(policy)
            except ValueError as err:
                raise SystemExit(f"baselines: {err}") from None
    for key in ("scenes", "predictors", "seeds"):
        if not grid[key] or len(set(grid[key])) != len(grid[key]):
            raise SystemExit(f"{key}: expected a non-empty list without repeats, got {grid[key]}")
    per_scene = grid.get("scene_seeds") or {}
    if not isinstance(per_scene, dict) or any(
        scene not in grid["scenes"] or not isinstance(seeds, list) or not seeds
        or len(set(seeds)) != len(seeds) for scene, seeds in per_scene.items()
    ):
        raise SystemExit(f"scene_seeds: expected a mapping of the grid's scenes to non-empty seed lists "
                         f"without repeats, got {per_scene}")
    grid["scene_seeds"] = {scene: [int(s) for s in seeds] for scene, seeds in per_scene.items()}
    if int(grid["table_episodes"]) < 1:
        raise SystemExit(f"table_episodes: expected >= 1, got {grid['table_episodes']}")
    for arg in grid["train_args"]:
        if arg.split("=")[0] in OWN_TRAIN_OPTIONS:
            raise SystemExit(f"{arg}: set by the sweep (use --scenes/--predictors/--seeds/--timesteps)")
    from agents.train_ppo import parse_args as train_parse

    train_parse(grid["train_args"])  # unknown or malformed train_ppo options fail here, clearly
    grid["train_args"] = absolute_paths(grid["train_args"])
    return grid


def absolute_paths(train_args: list[str]) -> list[str]:
    """``train_args`` with the values of the file options made absolute: trials run in their own
    folder (as cwd), possibly on another node."""
    out = list(train_args)
    for i, arg in enumerate(out):
        name, eq, value = arg.partition("=")
        if name not in PATH_TRAIN_OPTIONS:
            continue
        if eq:
            out[i] = f"{name}={Path(value).resolve()}"
        elif i + 1 < len(out):
            out[i + 1] = str(Path(out[i + 1]).resolve())
    return out


def prepare(folder: Path, spec: dict[str, Any]) -> bool:
    """``True`` if the task in ``folder`` must run (its folder is then fresh, with ``trial.yml``);
    ``False`` if it finished before with the same spec. A finished task with another spec is an
    error: one sweep folder never mixes settings."""
    if (folder / RESULT).is_file():
        old = load_yaml(folder / SPEC) if (folder / SPEC).is_file() else None
        if old != spec:
            raise SystemExit(f"{folder} finished with other settings ({folder / SPEC}); "
                             "use another --out or delete that folder")
        return False
    if folder.exists():
        shutil.rmtree(folder)  # an unfinished or failed earlier attempt
    folder.mkdir(parents=True)
    save_yaml(spec, folder / SPEC)
    return True


def run_sweep(grid: dict[str, Any], out: Path, address: str | None = None, num_cpus: int | None = None,
              progress: bool = True, command: str = "") -> dict[str, Any]:
    """Run every unfinished trial and baseline of ``grid`` in ``out``; write the report.
    Returns counts (``done``, ``skipped``, ``failed``), the failed names and the report rows."""
    from agents.evaluate import episode_results
    from agents.ray_tasks import Job, call, init_ray, run_tasks, trial_task

    out = out.resolve()  # tasks may run on other nodes: the same (shared) absolute path
    out.mkdir(parents=True, exist_ok=True)
    save_yaml({"grid": grid, "command": command}, out / "sweep.yml")
    trials, baselines = trial_specs(grid), baseline_specs(grid)
    todo_trials = [s for s in trials if prepare(out / "trials" / s["name"], s)]
    todo_base = [s for s in baselines if prepare(out / "baselines" / s["name"], s)]
    skipped = len(trials) + len(baselines) - len(todo_trials) - len(todo_base)
    if todo_trials or todo_base:
        init_ray(address, num_cpus)
    cpus = n_envs(grid["train_args"])
    task = trial_task(cpus)
    jobs = [Job(s["name"], lambda b, s=s: task.remote(b, s["name"], str(out / "trials" / s["name"])),
                meta={"kind": "trial", "folder": out / "trials" / s["name"]}) for s in todo_trials]
    for s in todo_base:
        seeds = list(range(s["table"]["seed"], s["table"]["seed"] + s["table"]["episodes"]))
        jobs.append(Job(s["name"], lambda b, s=s, seeds=seeds: call.remote(
            b, s["name"], episode_results, s["policy"], s["scene"], seeds),
            meta={"kind": "baseline", "spec": s, "folder": out / "baselines" / s["name"]}))

    def finished(job: Job) -> None:
        if job.error is None and job.meta["kind"] == "baseline":
            write_json_atomic({"baseline": job.meta["spec"], "episodes": job.result["value"],
                               "wall_s": job.result["wall_s"]}, job.meta["folder"] / RESULT)
        if job.error is not None:
            tail = (job.result or {}).get("log_tail", "") if isinstance(job.result, dict) else ""
            print(f"\nFAILED {job.key}: {job.error}" + (f"\n{tail}" if tail else ""), file=sys.stderr,
                  flush=True)

    if skipped:
        print(f"skipping {skipped} finished task(s) in {out}", file=sys.stderr)
    if jobs:
        run_tasks(jobs, "sweep", progress=progress, on_done=finished)
    failed = [j.key for j in jobs if j.error is not None]
    from agents.tools.sweep_report import report

    rows = report(out)
    return {"done": len(jobs) - len(failed), "skipped": skipped, "failed": failed, "rows": rows}


def main(argv: list[str] | None = None) -> dict[str, Any] | None:
    argv = sys.argv[1:] if argv is None else argv
    args, passthrough = parse_args(argv)
    if args.report is not None:
        if passthrough:
            raise SystemExit(f"--report takes no other options, got {passthrough}")
        from agents.tools.sweep_report import report

        report(args.report)
        return None
    grid = resolve_grid(args, passthrough)
    summary = run_sweep(grid, args.out, args.address, args.num_cpus, progress=not args.no_progress,
                        command="python -m agents.tools.sweep " + " ".join(argv))
    print(f"\n{summary['done']} task(s) done, {summary['skipped']} skipped, {len(summary['failed'])} failed"
          + (f": {', '.join(summary['failed'])}" if summary["failed"] else "") + f"; results in {args.out}",
          file=sys.stderr)
    if summary["failed"]:
        raise SystemExit(1)
    return summary


if __name__ == "__main__":
    main()
