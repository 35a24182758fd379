"""Ray tasks of the sweeps and of the sharded evaluation, and the driver loop that runs them.

* :func:`init_ray`: a local Ray (``num_cpus`` CPUs, default all) or a running cluster
  (``address="auto"`` or ``"ray://host:port"``).
* :func:`shard_episodes` (``agents/evaluate.py --ray``): scenes x policies x episode chunks as
  tasks (one CPU each); the chunks' episodes, concatenated in seed order, give the rows of the
  serial run exactly (every episode is ``reset(seed=seed + i)`` in a freshly built env, and an
  episode does not depend on what the env did before: ``tests/test_sweep.py`` checks it).
* :func:`run_trial`: one sweep trial as a subprocess declaring its CPUs; :func:`call`: any
  module-level function on one CPU (the sweep's baselines).
* :func:`run_tasks`: submit, wait, show done / running / failed (tqdm), report failures without
  stopping the other tasks.

Ray is imported only here (and only when a sweep or ``--ray`` runs), so the rest of ``agents``
works without it. This module imports nothing else of ``agents``: the work is passed in (a
function, a trial folder), so the callers import it and no import cycle arises.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import ray

LOG_TAIL_LINES = 25  # lines of a failed trial's log shown by the driver
POLL_S = 1.0  # [s] how often the driver polls the tasks (and redraws the progress on a terminal)
LOG_REFRESH_S = 30.0  # [s] progress redraw interval when stderr is not a terminal


def init_ray(address: str | None = None, num_cpus: int | None = None) -> dict[str, float]:
    """Start a local Ray with ``num_cpus`` CPUs (default ``os.cpu_count()``), or join the cluster
    at ``address``; reuses an already initialised Ray. Returns the cluster's resources."""
    data = os.environ.get("CROWDNAV_DATA_DIR")
    if data:  # trials run in their own folders (and maybe on other nodes): an absolute path
        os.environ["CROWDNAV_DATA_DIR"] = str(Path(data).resolve())
    if not ray.is_initialized():
        if address is None:
            # "local": always a new local Ray, never one found through RAY_ADDRESS or `ray start`
            ray.init(address="local", num_cpus=num_cpus or os.cpu_count() or 1, include_dashboard=False,
                     log_to_driver=False, configure_logging=False)
        else:
            if num_cpus is not None:
                raise ValueError("--num-cpus is for a local Ray; a cluster declares its own CPUs")
            env_vars = {k: os.environ[k] for k in ("CROWDNAV_DATA_DIR",) if k in os.environ}
            ray.init(address=address, log_to_driver=False, runtime_env={"env_vars": env_vars})
    return ray.cluster_resources()


@ray.remote(num_cpus=0)
class Board:
    """Which tasks have started (the driver counts running = started and not finished)."""

    def __init__(self) -> None:
        self.started: set[str] = set()

    def start(self, key: str) -> None:
        self.started.add(key)

    def running(self) -> set[str]:
        return set(self.started)


@dataclass
class Job:
    """One task to run: ``key`` names it, ``submit(board)`` returns its Ray object ref."""

    key: str
    submit: Callable[[Any], Any]
    result: Any = None
    error: str | None = None
    meta: dict[str, Any] = field(default_factory=dict)


def run_tasks(jobs: Sequence[Job], desc: str, progress: bool = True,
              on_done: Callable[[Job], None] | None = None) -> list[Job]:
    """Run every job; a job whose task raises gets ``error`` (the others go on). ``on_done`` is
    called in the driver as each job finishes (successfully or not). Shows done/running/failed."""
    from tqdm import tqdm

    board = Board.remote()  # type: ignore[attr-defined]
    pending = {job.submit(board): job for job in jobs}
    failed = 0
    bar = tqdm(total=len(jobs), desc=desc, disable=not progress, file=sys.stderr, dynamic_ncols=True)
    # in a log file (no terminal), redraw the counts at most every LOG_REFRESH_S
    every = POLL_S if sys.stderr.isatty() else LOG_REFRESH_S
    drawn = 0.0
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=POLL_S)
            for ref in ready:
                job = pending.pop(ref)
                try:
                    job.result = ray.get(ref)
                except Exception as err:  # noqa: BLE001 - reported, the other tasks go on
                    job.error = f"{type(err).__name__}: {err}"
                result = job.result if isinstance(job.result, dict) else {}
                if job.error is None and result.get("status") == "failed":
                    job.error = result.get("error", "failed")
                failed += job.error is not None
                if on_done is not None:
                    on_done(job)
                bar.update(1)
            running = len(ray.get(board.running.remote()) & {j.key for j in pending.values()})
            bar.set_postfix_str(f"done {bar.n - failed}, running {running}, failed {failed}, "
                                f"queued {len(pending) - running}", refresh=False)
            if ready or time.monotonic() - drawn >= every:
                bar.refresh()
                drawn = time.monotonic()
    finally:
        bar.close()
        ray.kill(board)
    return list(jobs)


# --- generic tasks ---------------------------------------------------------------------------
@ray.remote(num_cpus=1, max_retries=0)
def call(board: Any, key: str, fn: Callable[..., Any], *args: Any) -> dict[str, Any]:
    """``fn(*args)`` on one CPU (torch single-threaded): ``{"status": "done", "value", "wall_s"}``.
    ``fn`` must be a module-level function of an importable module (pickled by reference)."""
    board.start.remote(key)
    import torch

    torch.set_num_threads(1)
    start = time.perf_counter()
    value = fn(*args)
    return {"status": "done", "value": value, "wall_s": time.perf_counter() - start}


def chunks(start: int, count: int, size: int) -> list[list[int]]:
    """Seeds ``start .. start + count - 1`` cut into consecutive lists of at most ``size``."""
    if size < 1:
        raise ValueError(f"episodes per chunk must be >= 1, got {size}")
    seeds = list(range(start, start + count))
    return [seeds[i:i + size] for i in range(0, count, size)]


def shard_episodes(
    cells: Sequence[tuple[str, str]], start: int, count: int, chunk: int,
    episodes_fn: Callable[[str, str, list[int]], list[dict[str, Any]]], progress: bool = True,
) -> dict[tuple[str, str], tuple[list[dict[str, Any]], float]]:
    """For every (scene, spec) cell: ``episodes_fn(spec, scene, seeds)`` over chunks of the seeds
    ``start .. start + count - 1`` as 1-CPU tasks; returns each cell's episodes concatenated in
    seed order and the sum of its chunks' times [s]. A failed chunk raises after all finished."""
    jobs = []
    for scene, spec in cells:
        for k, part in enumerate(chunks(start, count, chunk)):
            key = f"{scene}|{spec}|{k}"
            jobs.append(Job(key, lambda b, key=key, spec=spec, scene=scene, part=part:
                            call.remote(b, key, episodes_fn, spec, scene, part),
                            meta={"cell": (scene, spec)}))
    run_tasks(jobs, "evaluation chunks", progress=progress)
    bad = [j for j in jobs if j.error]
    if bad:
        raise RuntimeError(f"{len(bad)} evaluation chunk(s) failed; first: {bad[0].key}: {bad[0].error}")
    out = {}
    for cell in cells:
        parts = [j.result for j in jobs if j.meta["cell"] == cell]  # in seed order
        out[cell] = ([r for p in parts for r in p["value"]], sum(p["wall_s"] for p in parts))
    return out


# --- sweep trials ----------------------------------------------------------------------------
def trial_task(num_cpus: int) -> Any:
    """The Ray task running one trial folder, declaring the CPUs its env processes use."""
    return run_trial.options(num_cpus=num_cpus)


@ray.remote(max_retries=0)
def run_trial(board: Any, key: str, folder: str) -> dict[str, Any]:
    """Train and evaluate the trial in ``folder`` (``python -m agents.tools.trial folder``, a
    subprocess so that a crash stays in the trial; its output goes to ``folder/trial.log``)."""
    board.start.remote(key)
    path = Path(folder)
    if not (path / "trial.yml").is_file():
        return {"status": "failed", "error": f"{folder}/trial.yml not visible on node "
                f"{ray.util.get_node_ip_address()}: put the sweep folder on storage every node mounts"}
    start = time.perf_counter()
    with open(path / "trial.log", "w", encoding="utf-8") as log:
        proc = subprocess.run([sys.executable, "-m", "agents.tools.trial", "."], cwd=path, stdout=log,
                              stderr=subprocess.STDOUT, check=False)
    wall = time.perf_counter() - start
    if proc.returncode != 0 or not (path / "result.json").is_file():
        return {"status": "failed", "returncode": proc.returncode, "wall_s": wall,
                "error": f"exit status {proc.returncode}; log {path / 'trial.log'}",
                "log_tail": log_tail(path / "trial.log")}
    return {"status": "done", "wall_s": wall}


def log_tail(path: Path, lines: int = LOG_TAIL_LINES) -> str:
    """The last ``lines`` lines of a log file ('' if missing)."""
    if not path.is_file():
        return ""
    return "\n".join(path.read_text(encoding="utf-8", errors="replace").splitlines()[-lines:])
