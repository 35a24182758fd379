"""The closed-loop forecaster leaderboard: forecasters ranked by what they do for a robot.

    pip install ./examples/kalman_forecaster                      # the Kalman entry
    python -m agents.forecaster_leaderboard --ray --num-cpus 2    # every entry, every scene
    python -m agents.forecaster_leaderboard --forecaster my_pkg.forecasts:make --scenes eth

For every entry (:data:`ENTRIES`, then each ``--forecaster``: an installed plug-in's name or an
import path ``package.module:factory``) and every scene:

* **offline**: the Table-1 protocol (:func:`predictor.evaluation.table1.evaluate_model`) on the
  scene's test windows: best-of-20 ADE/FDE [m] on every window, AMD/AMV and KDE NLL [nats] from
  1000 samples on at most ``--max-dist-scenes`` evenly spaced windows;
* **online**: the online protocol (:func:`predictor.evaluation.online.evaluate_online`, histories
  padded as the env pads them), pooled over the points of at most ``--max-online-scenes`` evenly
  spaced annotation steps, with the coverage of the 50 % and 90 % regions;
* **closed loop**: the MPC planner (``mpc:<forecaster>``) and the contingency planner
  (``mpc:<forecaster>@contingency``) on the benchmark's episodes (``--episodes``, default 200),
  replayed and reactive pedestrians.

The forecaster is built by the env's own factory (:func:`crowdenv.envs.forecasts.make_forecaster`),
so the offline, online and closed-loop numbers judge the same object. Writes ``results.json``,
``leaderboard.md`` and ``leaderboard.png`` to ``--out``; :mod:`agents.forecaster_report` makes the
tables (Wilson intervals, exact McNemar against constant velocity, within-scene Spearman
correlations of every forecast metric with the closed-loop collision rate).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, get_args

from agents.files import RUNS_DIR
from crowdenv.envs.config import PedestrianModel
from crowdenv.ids import SCENE_ENV_IDS

SCENES = tuple(SCENE_ENV_IDS)  #: the benchmark's scenes
SETTINGS: tuple[str, ...] = get_args(PedestrianModel)  #: pedestrian settings of the closed-loop runs
PLANNERS = {"mpc": "", "contingency": "@contingency"}  #: planner -> its spec's suffix
REFERENCE = "constant_velocity"  #: the entry every other is paired with (exact McNemar)
OFFLINE_KEYS = ("ade", "fde", "amd", "amv", "kde")
ONLINE_KEYS = (*OFFLINE_KEYS, "cover50", "cover90")
DEFAULT_MAX_DIST_SCENES = 150  #: offline AMD/AMV/KDE windows per scene (ADE/FDE: all)
DEFAULT_MAX_ONLINE_SCENES = 250  #: online annotation steps per scene
CHUNK_EPISODES = 50  #: closed-loop episodes per task
_UNIT_VERSION = 1  #: part of every cached unit's key; raise it when a unit's result changes


@dataclass(frozen=True)
class LeaderboardEntry:
    """One forecaster of the leaderboard.

    ``predictor``: the env ``predictor.type`` (a built-in or a plug-in name) the planners run on;
    ``clouds``: ``samples`` (every metric), ``points`` (deterministic clouds: ADE/FDE only; the
    distribution metrics are undefined for a single point) or ``truth`` (the recorded future:
    exact by construction, no forecast metric is computed).
    """

    key: str
    label: str
    predictor: str
    clouds: str = "samples"


ENTRIES = (
    LeaderboardEntry("ground_truth", "true futures (oracle)", "ground_truth", "truth"),
    LeaderboardEntry("social_implicit", "Social-Implicit, ours as shipped", "social_implicit"),
    LeaderboardEntry("social_implicit_model", "Social-Implicit, ours, the model alone",
                     "social_implicit_model"),
    LeaderboardEntry("official", "Social-Implicit, the authors' checkpoints", "official"),
    LeaderboardEntry("social_stgcnn", "Social-STGCNN, the authors' checkpoints", "social_stgcnn"),
    LeaderboardEntry("constant_velocity", "constant velocity (0.3 m/s noise)", "constant_velocity"),
    LeaderboardEntry("kalman", "Kalman filter (examples/kalman_forecaster)", "kalman"),
    LeaderboardEntry("none", "no forecasts (people held where they are)", "static", "points"),
)


def entries_for(names: list[str] | None, extra: list[str]) -> list[LeaderboardEntry]:
    """The entries named (default all of :data:`ENTRIES`) and one per plug-in name in ``extra``;
    a clear error for an unknown name or a missing plug-in."""
    from crowdenv.envs.config import is_builtin_predictor
    from predictor.plugins import is_plugin, unknown_forecaster_message

    known = {e.key: e for e in ENTRIES}
    out = []
    for name in names or list(known):
        if name not in known:
            raise ValueError(f"--entries: unknown entry {name!r}; expected some of {sorted(known)}")
        out.append(known[name])
    for name in extra:
        if name in known or any(e.predictor == name for e in out):
            raise ValueError(f"--forecaster {name!r}: already an entry")
        if not is_plugin(name):
            raise ValueError(f"--forecaster: {unknown_forecaster_message(name)}")
        out.append(LeaderboardEntry(name, name, name))
    for e in out:
        if e.clouds != "truth" and not is_builtin_predictor(e.predictor) and not is_plugin(e.predictor):
            hint = " (pip install ./examples/kalman_forecaster)" if e.key == "kalman" else ""
            raise ValueError(f"entry {e.key!r}: forecaster {e.predictor!r} is not installed{hint}; "
                             "leave it out with --entries")
    return out


# --- the units of work (module-level: Ray pickles them by reference) -------------------------
def env_forecaster(predictor: str, scene: str) -> Any:
    """The forecaster an env of ``scene`` with ``predictor.type = predictor`` uses (plug-ins
    wrapped in the env's output check)."""
    from crowdenv.envs.config import load_scenario
    from crowdenv.envs.forecasts import make_forecaster

    cfg = load_scenario(scene, {"predictor": {"type": predictor}}).predictor
    return make_forecaster(cfg, scene)


def _finite(value: float) -> float | None:
    return float(value) if value is not None and math.isfinite(value) else None


def offline_unit(predictor: str, clouds: str, scene: str, max_dist_scenes: int) -> dict[str, Any]:
    """The Table-1 metrics of one forecaster (``clouds``: ``samples`` or ``points``) on
    ``scene``'s test windows (``None``: undefined)."""
    from predictor.evaluation.budget import DEFAULT_BUDGET, SampleBudget
    from predictor.evaluation.table1 import evaluate_model
    from predictor.windows import load_scenes

    scenes = load_scenes(scene, "test")
    stride = max(1, math.ceil(len(scenes) / max_dist_scenes)) if max_dist_scenes > 0 else 1
    budget = DEFAULT_BUDGET if clouds == "samples" else SampleBudget(dist_samples=0)
    r = evaluate_model(env_forecaster(predictor, scene), scenes, budget, scene_stride=stride, name=predictor)
    return {**{k: _finite(v) for k, v in zip(OFFLINE_KEYS, r.row(), strict=True)}, "agents": r.agents,
            "dist_windows": r.scenes, "windows": len(scenes)}


def online_unit(predictor: str, clouds: str, scene: str, max_scenes: int) -> dict[str, Any]:
    """The online protocol's pooled metrics of one forecaster on ``scene``'s recordings."""
    from predictor.evaluation.budget import DEFAULT_BUDGET, SampleBudget
    from predictor.evaluation.online import evaluate_online, load_points

    points = load_points(scene, "test")
    steps = points.num_scenes
    if max_scenes > 0:
        points = points.every_nth_scene(max(1, math.ceil(steps / max_scenes)))
    budget = DEFAULT_BUDGET if clouds == "samples" else SampleBudget(dist_samples=0)
    res = evaluate_online(points, env_forecaster(predictor, scene).predict, budget)["all"]
    return {**{k: _finite(res[k]) for k in ONLINE_KEYS}, "points": len(points),
            "steps": points.num_scenes, "recorded_steps": steps}


def closed_loop_unit(spec: str, scene: str, seeds: list[int], pedestrians: str) -> list[dict[str, Any]]:
    """Each episode's ``episode_metrics`` of the planner ``spec``
    (:func:`agents.evaluate.episode_results`)."""
    from agents.evaluate import episode_results

    return episode_results(spec, scene, seeds, None, pedestrians)


@dataclass
class Unit:
    """One task: ``fn(*args)``; ``cell`` says where its result goes; ``cost`` orders the queue."""

    cell: tuple[str, ...]
    fn: Callable[..., Any]
    args: tuple[Any, ...]
    cost: float = 1.0

    @property
    def key(self) -> str:
        text = json.dumps([_UNIT_VERSION, self.fn.__name__, list(self.args)])
        return hashlib.sha256(text.encode()).hexdigest()[:20]


#: rough relative cost of a scene's units (the densest scene first, so no long task is last)
SCENE_COST = {"univ": 6.0, "zara2": 2.5, "eth": 2.0, "zara1": 1.5, "hotel": 1.0}


def plan(entries: list[LeaderboardEntry], scenes: list[str], episodes: int, seed: int,
         max_dist_scenes: int, max_online_scenes: int) -> list[Unit]:
    """Every unit of the leaderboard, the costliest first."""
    from agents.ray_tasks import chunks

    units = []
    for e in entries:
        for scene in scenes:
            w = SCENE_COST.get(scene, 2.0)
            if e.clouds != "truth":
                units.append(Unit((e.key, scene, "offline"), offline_unit,
                                  (e.predictor, e.clouds, scene, max_dist_scenes), 4 * w))
                units.append(Unit((e.key, scene, "online"), online_unit,
                                  (e.predictor, e.clouds, scene, max_online_scenes), 5 * w))
            for planner, suffix in PLANNERS.items():
                for setting in SETTINGS:
                    spec = f"mpc:{e.predictor}{suffix}"
                    for k, part in enumerate(chunks(seed, episodes, CHUNK_EPISODES)):
                        units.append(Unit((e.key, scene, planner, setting, str(k)), closed_loop_unit,
                                          (spec, scene, part, setting),
                                          w * (2.5 if planner == "contingency" else 1.0)))
    return sorted(units, key=lambda u: -u.cost)


def run_units(units: list[Unit], cache: Path, reuse: bool, use_ray: bool, log: Callable[[str], None]) -> dict:
    """Each unit's result by cell, computed serially or as 1-CPU Ray tasks and written to
    ``cache`` (with ``reuse``: read from there where a unit of the same key ran before); the
    wall times [s] by cell."""
    results: dict[tuple[str, ...], Any] = {}
    walls: dict[tuple[str, ...], float] = {}
    todo = []
    for u in units:
        path = cache / f"{u.key}.json"
        if reuse and path.is_file():
            got = json.loads(path.read_text(encoding="utf-8"))
            results[u.cell], walls[u.cell] = got["value"], got["wall_s"]
        else:
            todo.append(u)
    log(f"{len(units)} units, {len(units) - len(todo)} from the cache")

    def keep(u: Unit, value: Any, wall: float) -> None:
        results[u.cell], walls[u.cell] = value, wall
        cache.mkdir(parents=True, exist_ok=True)
        tmp = cache / f"{u.key}.json.tmp"
        tmp.write_text(json.dumps({"cell": list(u.cell), "value": value, "wall_s": wall}))
        tmp.replace(cache / f"{u.key}.json")

    if use_ray:
        from agents.ray_tasks import Job, call, run_tasks

        jobs = [Job(u.key, lambda b, u=u: call.remote(b, u.key, u.fn, *u.args), meta={"unit": u})
                for u in todo]

        def done(job: Job) -> None:
            if job.error is None:
                keep(job.meta["unit"], job.result["value"], job.result["wall_s"])

        run_tasks(jobs, "forecaster leaderboard", on_done=done)
        bad = [j for j in jobs if j.error]
        if bad:
            raise RuntimeError(f"{len(bad)} unit(s) failed; first {bad[0].meta['unit'].cell}: {bad[0].error}")
    else:
        for i, u in enumerate(todo):
            t0 = time.perf_counter()
            value = u.fn(*u.args)
            keep(u, value, time.perf_counter() - t0)
            log(f"[{i + 1}/{len(todo)}] {'/'.join(u.cell)} ({walls[u.cell]:.1f} s)")
    return {"results": results, "walls": walls}


def assemble(entries: list[LeaderboardEntry], scenes: list[str], done: dict, episodes: int) -> dict:
    """``results.json``'s ``entries``: per entry and scene its offline, online and closed-loop
    results (each closed-loop cell: the rates with Wilson intervals and the per-episode outcomes
    of :data:`agents.stats.PAIRED_OUTCOMES` as strings of 0 and 1, in seed order)."""
    from agents.stats import PAIRED_OUTCOMES, summarize

    res, walls = done["results"], done["walls"]
    n_chunks = math.ceil(episodes / CHUNK_EPISODES)
    out = []
    for e in entries:
        per_scene = {}
        for scene in scenes:
            exact = {"ade": 0.0, "fde": 0.0, "exact": True}  # the oracle's forecast is the truth
            cell: dict[str, Any] = {"offline": res.get((e.key, scene, "offline"), exact),
                                    "online": res.get((e.key, scene, "online"), exact)}
            for planner in PLANNERS:
                for setting in SETTINGS:
                    eps = [r for k in range(n_chunks) for r in res[(e.key, scene, planner, setting, str(k))]]
                    wall = sum(walls[(e.key, scene, planner, setting, str(k))] for k in range(n_chunks))
                    summary = {k: v for k, v in summarize(eps).items() if v is not None}
                    cell[f"{planner}_{setting}"] = {
                        **summary, "wall_s": round(wall, 2),
                        "per_episode": {k: "".join(str(int(r[k])) for r in eps) for k in PAIRED_OUTCOMES}}
            per_scene[scene] = cell
        out.append({"key": e.key, "label": e.label, "predictor": e.predictor, "clouds": e.clouds,
                    "scenes": per_scene})
    return {"entries": out}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--entries", nargs="+", default=None, metavar="KEY",
                    help=f"entries to run (default all: {', '.join(e.key for e in ENTRIES)})")
    ap.add_argument("--forecaster", action="append", default=[], metavar="NAME",
                    help="add a plug-in forecaster (repeatable): an installed entry point's name or "
                         "an import path package.module:factory")
    ap.add_argument("--scenes", nargs="+", choices=SCENES, default=list(SCENES))
    ap.add_argument("--episodes", type=int, default=200, help="closed-loop episodes per cell")
    ap.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    ap.add_argument("--max-dist-scenes", type=int, default=DEFAULT_MAX_DIST_SCENES,
                    help="offline AMD/AMV/KDE on at most this many test windows per scene (0: all)")
    ap.add_argument("--max-online-scenes", type=int, default=DEFAULT_MAX_ONLINE_SCENES,
                    help="online protocol on at most this many annotation steps per scene (0: all)")
    ap.add_argument("--out", type=Path, default=RUNS_DIR / "forecaster_leaderboard")
    ap.add_argument("--resume", action="store_true",
                    help="reuse the units already computed in <out>/units (same settings, same code)")
    ap.add_argument("--ray", action="store_true", help="run the units as 1-CPU Ray tasks")
    ap.add_argument("--address", default=None, help="--ray: a running cluster; default a local Ray")
    ap.add_argument("--num-cpus", type=int, default=None, help="--ray, local Ray: CPUs (default all)")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    argv = sys.argv[1:] if argv is None else argv
    a = parse_args(argv)
    if a.episodes < 1:
        raise SystemExit(f"--episodes must be >= 1, got {a.episodes}")
    try:
        entries = entries_for(a.entries, a.forecaster)
    except ValueError as err:
        raise SystemExit(str(err)) from None
    if REFERENCE not in [e.key for e in entries]:
        raise SystemExit(f"--entries must include {REFERENCE!r}: every entry is paired with it")
    import torch

    from agents import forecaster_report as report

    torch.set_num_threads(1)
    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    start = time.perf_counter()
    if a.ray:
        from agents.ray_tasks import init_ray

        init_ray(a.address, a.num_cpus)
    units = plan(entries, a.scenes, a.episodes, a.seed, a.max_dist_scenes, a.max_online_scenes)
    done = run_units(units, a.out / "units", a.resume, a.ray, log)
    rerun = [x for x in argv if x != "--resume"]  # reusing units changes no result
    out = {"command": " ".join(["python -m agents.forecaster_leaderboard", *rerun]),
           "episodes": a.episodes, "seed": a.seed, "scenes": a.scenes, "max_dist_scenes": a.max_dist_scenes,
           "max_online_scenes": a.max_online_scenes, "reference": REFERENCE,
           **assemble(entries, a.scenes, done, a.episodes)}
    out["unit_seconds"] = round(sum(done["walls"].values()), 1)  # the units' own times, summed
    out["wall_s"] = round(time.perf_counter() - start, 1)  # this invocation (short with --resume)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "results.json").write_text(json.dumps(out, indent=1), encoding="utf-8")
    md = report.full_page(out, image="leaderboard.png")
    (a.out / "leaderboard.md").write_text(md + "\n", encoding="utf-8")
    report.plot(out, a.out / "leaderboard.png")
    print(md)
    log(f"\n{len(entries)} entries x {len(a.scenes)} scenes in {out['wall_s']:.0f} s; results in {a.out}")
    return out


if __name__ == "__main__":
    main()
