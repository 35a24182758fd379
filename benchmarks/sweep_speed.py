"""Wall time of a 4-trial sweep on Ray against the same trials run one after another.

    python benchmarks/sweep_speed.py [--timesteps 20000] [--repeats 1] [--num-cpus 2]

The grid: ETH x {social_implicit, none} x seeds {0, 1}, ``--timesteps`` env steps per trial (one
env process each), every trial evaluated on the 200 benchmark episodes, plus the two baselines.
Reference (same run): the same trials as ``python -m agents.tools.trial`` subprocesses one at a time and
the baselines in this process. Then ``python agents/tools/sweep.py`` with a local Ray of ``--num-cpus``
CPUs (Ray's start included). Prints both times, the ratio, the load (``os.getloadavg``) and
whether the two aggregated tables are identical (training is deterministic for a seed).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from agents.evaluate import episode_results
from agents.files import save_yaml
from agents.tools.sweep import parse_args, prepare, resolve_grid
from agents.tools.sweep_grid import baseline_specs, trial_specs
from agents.tools.sweep_report import report
from agents.tools.trial import RESULT, write_json_atomic

ROOT = Path(__file__).resolve().parents[1]


def grid_argv(timesteps: int) -> list[str]:
    return ["--scenes", "eth", "--predictors", "social_implicit", "none", "--seeds", "0", "1",
            "--timesteps", str(timesteps), "--eval-freq", str(timesteps // 2), "--eval-episodes", "10",
            "--pretrain-rounds", "2", "--pretrain-steps", "2000"]


def serial(argv: list[str], out: Path) -> float:
    """The sweep's trials and baselines one after another without Ray; wall time [s]."""
    start = time.perf_counter()
    grid = resolve_grid(*parse_args(argv))
    out = out.resolve()
    out.mkdir(parents=True)
    save_yaml({"grid": grid, "command": "serial reference"}, out / "sweep.yml")
    for spec in trial_specs(grid):
        folder = out / "trials" / spec["name"]
        prepare(folder, spec)
        with open(folder / "trial.log", "w", encoding="utf-8") as log:
            subprocess.run([sys.executable, "-m", "agents.tools.trial", "."], cwd=folder, stdout=log,
                           stderr=subprocess.STDOUT, check=True)
    for spec in baseline_specs(grid):
        folder = out / "baselines" / spec["name"]
        prepare(folder, spec)
        seeds = range(spec["table"]["seed"], spec["table"]["seed"] + spec["table"]["episodes"])
        episodes = episode_results(spec["policy"], spec["scene"], seeds)
        write_json_atomic({"baseline": spec, "episodes": episodes}, folder / RESULT)
    report(out, echo=False)
    return time.perf_counter() - start


def on_ray(argv: list[str], out: Path, num_cpus: int) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, str(ROOT / "agents" / "sweep.py"), *argv, "--out", str(out),
                    "--num-cpus", str(num_cpus), "--no-progress"], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--num-cpus", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("runs/bench_sweep"))
    args = ap.parse_args()
    argv = grid_argv(args.timesteps)
    print(f"grid: {' '.join(argv)}; {os.cpu_count()} CPUs")
    for rep in range(args.repeats):
        shutil.rmtree(args.out, ignore_errors=True)
        load0 = os.getloadavg()[0]
        t_serial = serial(argv, args.out / "serial")
        load1 = os.getloadavg()[0]
        t_ray = on_ray(argv, args.out / "ray", args.num_cpus)
        load2 = os.getloadavg()[0]
        tables = [(args.out / side / "results.md").read_text() for side in ("serial", "ray")]
        same = tables[0] == tables[1]
        print(f"repeat {rep}: serial {t_serial:.1f} s, Ray ({args.num_cpus} CPUs) {t_ray:.1f} s, "
              f"ratio {t_ray / t_serial:.2f}; 1-min load before/between/after {load0:.2f}/{load1:.2f}/"
              f"{load2:.2f}; tables identical: {same}", flush=True)


if __name__ == "__main__":
    main()
