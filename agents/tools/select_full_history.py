"""Choose the full-history (bin 8) recentring weight and velocity noise of a split's
forecaster by its online val forecasts **and** by the robot on the scene's training windows.

    python -m agents.tools.select_full_history --split univ --ray --num-cpus 2 --write

This is the last step of the shipped ETH, Hotel, Univ and Zara1 weights (predictor/weights/
README.md); it is agents' tooling because it runs the robot, which ``predictor`` may not
import. The scoring and the rule are library code, tested there
(:mod:`predictor.training.calibrate`: ``full_history_rows``, ``choose_full_history``,
``write_full_history_setting``).

Grid (:data:`WEIGHTS` x :data:`PER_SPEED`): the recentring weight toward the constant-velocity
path ``recentre_weight[7]`` and a velocity noise proportional to the last observed speed,
``velocity_noise[7] = [0, k]`` (std = k x speed [m/s], added as offset x lead time: standing
people keep their clouds). The input-noise factors and bins 1..7 stay as they are. The file's
own bin-8 setting is scored too.

The rule:

1. **accuracy**: a point is admissible only if its bin-8 best-of-20 ADE and FDE on the split's
   online **val** points are no worse than the file's own setting's;
2. **the robot**: and only if the benchmark's plain MPC planning on its clouds
   (``mpc:social_implicit:<folder>``, default settings) succeeds on the scene's **training**
   windows at least as often as with the file's own setting, less ``--success-tolerance``
   (default 0.01: 3 of 300 episodes; same episodes, ``--episodes`` from ``--seed``). Only
   accuracy-admissible points are run;
3. **choice**: the admissible point with the lowest bin-8 AMD on val (ties: the smaller
   ADE + FDE). The file's own setting is admissible, so the file is unchanged when nothing is
   better.

Writes ``<out>/<split>/selection.json`` (the resolved arguments, the table and the choice) and
the grid's weights files under ``<out>/<split>/points/``; ``--write`` stores the choice and the
table in the weights file's meta (``full_history_selection``) and appends the step's name
(``full-history-selection``) to its recipe.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from agents.planners import MpcParams
from agents.stats import summarize
from agents.tools.tune_mpc import outcomes
from crowdenv.ids import SCENE_ENV_IDS
from predictor.evaluation.online import load_points
from predictor.inference import WEIGHTS_DIR, load_pretrained
from predictor.training.calibrate import (
    FULL_HISTORY_SELECTION_KEY,
    FULL_HISTORY_SUCCESS_TOLERANCE,
    accurate_enough,
    choose_full_history,
    full_history_rows,
    full_history_setting,
    full_setting_of,
    record_step,
    write_full_history_setting,
)

WEIGHTS = (0.0, 0.5, 1.0)  #: recentring weights toward the constant-velocity path, bin 8
PER_SPEED = (0.0, 0.05, 0.1, 0.15, 0.2)  #: velocity-noise std per unit of last observed speed [1]


def point_name(setting: tuple[float, float, float]) -> str:
    """Folder name of a bin-8 setting (recentring weight, velocity-noise base [m/s], per speed)."""
    w, base, k = setting
    return f"w{w:g}_b{base:g}_k{k:g}"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", choices=sorted(SCENE_ENV_IDS), required=True,
                    help="the split (its held-out scene is the MPC's scene)")
    ap.add_argument("--weights", type=Path, default=None,
                    help="weights file (default predictor/weights/<split>.pt)")
    ap.add_argument("--episodes", type=int, default=300, help="training windows per point")
    ap.add_argument("--seed", type=int, default=10_000, help="first training-window seed")
    ap.add_argument("--success-tolerance", type=float, default=FULL_HISTORY_SUCCESS_TOLERANCE,
                    help="MPC success a point may lose against the file's own setting")
    ap.add_argument("--out", type=Path, default=Path("runs/full_history"))
    ap.add_argument("--write", action="store_true", help="store the choice in the weights file")
    ap.add_argument("--ray", action="store_true", help="run the episodes as Ray tasks")
    ap.add_argument("--num-cpus", type=int, default=None, help="--ray, local Ray: CPUs")
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.success_tolerance < 0:
        raise SystemExit(f"--episodes must be >= 1 and --success-tolerance >= 0, got "
                         f"{args.episodes} and {args.success_tolerance}")
    src = args.weights or WEIGHTS_DIR / f"{args.split}.pt"
    if not src.is_file():
        raise SystemExit(f"--weights: no file at {src}")
    before = full_history_setting(src)
    grid = [(float(w), 0.0, float(k)) for w in WEIGHTS for k in PER_SPEED]
    settings = ([before] if before not in grid else []) + grid
    ref, rows = full_history_rows(load_pretrained(args.split, path=src),
                                  load_points(args.split, "val"), settings)
    folder = args.out / args.split
    points = folder / "points"
    if points.exists():
        shutil.rmtree(points)
    specs = {}
    own_row = next(r for r in rows if full_setting_of(r) == before)
    for row in rows:
        setting = full_setting_of(row)
        row["success"] = None
        if setting == before or accurate_enough(row, own_row):
            d = points / point_name(setting)
            d.mkdir(parents=True)
            shutil.copy(src, d / f"{args.split}.pt")
            write_full_history_setting(d / f"{args.split}.pt", setting)
            specs[setting] = f"mpc:social_implicit:{d}"
    if args.ray:
        from agents.ray_tasks import init_ray

        init_ray(None, args.num_cpus)
    done = outcomes(list(specs.values()), args.split, MpcParams(), args.seed, args.episodes,
                    use_ray=args.ray)
    for row in rows:
        setting = full_setting_of(row)
        if setting in specs:
            s = summarize(done[list(specs).index(setting)])
            row["success"], row["collision"] = float(s["success"]), float(s["collision"])
        print(f"{point_name(setting)}: bin-8 ADE {row['bin8']['ade']:.4f} FDE "
              f"{row['bin8']['fde']:.4f} AMD {row['bin8']['amd']:.3f} (CV {ref['bin8']['amd']:.3f})"
              + ("" if row["success"] is None else f", MPC success {row['success']:.3f}"),
              flush=True)
    best = choose_full_history(rows, before, args.success_tolerance)
    chosen = full_setting_of(best)
    result = {"args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
              "weights": src.name, "before": list(before), "chosen": list(chosen),
              "changed": chosen != before, "reference": ref, "rows": rows}
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "selection.json").write_text(json.dumps(result, indent=2))
    if args.write:
        write_full_history_setting(src, chosen)
        record_step(src, "full-history-selection", {FULL_HISTORY_SELECTION_KEY: {
            k: result[k] for k in ("before", "chosen", "changed", "reference", "rows")}
            | {"episodes": args.episodes, "seed": args.seed,
               "success_tolerance": args.success_tolerance}})
    print(f"chosen for {args.split}: recentring {chosen[0]:g}, velocity noise {chosen[1]:g} "
          f"m/s + {chosen[2]:g} x speed ({'changed' if chosen != before else 'unchanged'}; "
          f"before {point_name(before)})" + (f" -> {src}" if args.write else ""))
    return result


if __name__ == "__main__":
    main()
