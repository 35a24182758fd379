"""Stage 10: choose the full-history (bin 8) recentring and velocity drift of a split's
forecaster by its online val forecasts **and** by the robot on the scene's training windows.

    python agents/select_full_history.py --split univ --ray --num-cpus 2 --write

Grid (:data:`ANCHORS` x :data:`PER_SPEED`): the recentring weight toward the constant-velocity
path ``observed_anchor[7]`` and a drift proportional to the last observed speed,
``observed_drift[7] = [0, k]`` (std = k x speed [m/s], added as offset x lead time: standing
people keep their clouds). The input-noise factors and bins 1..7 stay as they are. The file's
own bin-8 setting (the incumbent) is scored too.

The rule (fixed before any test part was scored with it):

1. **accuracy**: a point is admissible only if its bin-8 best-of-20 ADE and FDE on the split's
   online **val** points are no worse than the incumbent's (the margins over constant velocity
   that #11's "every bin" target rests on are kept);
2. **the robot**: and only if the benchmark's plain MPC planning on its clouds
   (``mpc:social_implicit:<folder>``, default settings) succeeds on the scene's **training**
   windows at least as often as with the incumbent, less ``--success-tolerance`` (default
   0.01: 3 of 300 episodes; same episodes, ``--episodes`` from ``--seed``). Only
   accuracy-admissible points are run;
3. **choice**: the admissible point with the lowest bin-8 AMD on val (ties: the smaller
   ADE + FDE). The incumbent is admissible, so the file is unchanged when nothing is better.

Writes ``<out>/<split>/selection.json`` (the resolved arguments, the table and the choice) and
the grid's weights files under ``<out>/<split>/points/``; ``--write`` stores the choice and the
table in the weights file's meta (``FULL_HISTORY_SELECTION_KEY``). Why: widening full histories
until AMD beats constant velocity's freezes the plain MPC in Univ's crowd (docs/predictor.md,
"Stage 10").
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from agents.tools.trial import write_json_atomic
from predictor.full_spread import FULL_HISTORY_SELECTION_KEY

ANCHORS = (0.0, 0.5, 1.0)  #: recentring weights toward the constant-velocity path, bin 8
PER_SPEED = (0.0, 0.05, 0.1, 0.15, 0.2)  #: drift std per unit of last observed speed [1], bin 8


def point_name(setting: tuple[float, float, float]) -> str:
    """Folder name of a bin-8 setting (recentring weight, drift base [m/s], per speed)."""
    w, base, k = setting
    return f"w{w:g}_b{base:g}_k{k:g}"


SUCCESS_TOLERANCE = 0.01  #: success the MPC may lose against the incumbent [fraction of episodes]


def setting_of(row: dict) -> tuple[float, float, float]:
    """The bin-8 setting (recentring weight, drift base [m/s], per speed) a table row scores."""
    return row["anchor"], row["base"], row["per_speed"]


def accurate_enough(row: dict, incumbent_row: dict) -> bool:
    """Rule 1: bin-8 ADE and FDE on val no worse than the incumbent's."""
    return (row["bin8"]["ade"] <= incumbent_row["bin8"]["ade"]
            and row["bin8"]["fde"] <= incumbent_row["bin8"]["fde"])


def choose(rows: list[dict], incumbent: tuple[float, float, float],
           tolerance: float = SUCCESS_TOLERANCE) -> dict:
    """The row the rule above picks from ``rows`` (each with ``anchor``, ``base``,
    ``per_speed``, ``bin8`` {"ade", "fde", "amd"} and ``success``, None where the MPC was not
    run); ``incumbent`` names the row of the file's own setting; ``tolerance``: the success
    the MPC may lose against it. ``ValueError`` if that row is missing or was not run."""
    inc = [r for r in rows if setting_of(r) == tuple(incumbent)]
    if not inc or inc[0]["success"] is None:
        raise ValueError(f"no scored row of the incumbent setting {incumbent}")
    ref = inc[0]
    ok = [r for r in rows if accurate_enough(r, ref) and r["success"] is not None
          and r["success"] >= ref["success"] - tolerance - 1e-12]
    return min(ok, key=lambda r: (r["bin8"]["amd"], r["bin8"]["ade"] + r["bin8"]["fde"]))


def main(argv: list[str] | None = None) -> dict:
    from agents.evaluate import SCENE_IDS
    from agents.planners import MpcParams
    from agents.stats import summarize
    from agents.tools.tune_mpc import outcomes
    from predictor.full_spread import (
        full_history_rows,
        full_history_setting,
        write_full_history_setting,
    )
    from predictor.inference import load_pretrained
    from predictor.online import load_points
    from predictor.train import WEIGHTS_DIR

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", choices=sorted(SCENE_IDS), required=True,
                    help="the split (its held-out scene is the MPC's scene)")
    ap.add_argument("--weights", type=Path, default=None,
                    help="weights file (default predictor/weights/<split>.pt)")
    ap.add_argument("--episodes", type=int, default=300, help="training windows per point")
    ap.add_argument("--seed", type=int, default=10_000, help="first training-window seed")
    ap.add_argument("--success-tolerance", type=float, default=SUCCESS_TOLERANCE,
                    help="MPC success a point may lose against the incumbent")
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
    incumbent = full_history_setting(src)
    grid = [(float(w), 0.0, float(k)) for w in ANCHORS for k in PER_SPEED]
    settings = ([incumbent] if incumbent not in grid else []) + grid
    ref, rows = full_history_rows(load_pretrained(args.split, path=src),
                                  load_points(args.split, "val"), settings)
    folder = args.out / args.split
    points = folder / "points"
    if points.exists():
        shutil.rmtree(points)
    specs = {}
    inc_row = next(r for r in rows if setting_of(r) == incumbent)
    for row in rows:
        setting = setting_of(row)
        row["success"] = None
        if setting == incumbent or accurate_enough(row, inc_row):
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
        setting = setting_of(row)
        if setting in specs:
            s = summarize(done[list(specs).index(setting)])
            row["success"], row["collision"] = float(s["success"]), float(s["collision"])
        print(f"{point_name(setting)}: bin-8 ADE {row['bin8']['ade']:.4f} FDE "
              f"{row['bin8']['fde']:.4f} AMD {row['bin8']['amd']:.3f} (CV {ref['bin8']['amd']:.3f})"
              + ("" if row["success"] is None else f", MPC success {row['success']:.3f}"),
              flush=True)
    best = choose(rows, incumbent, args.success_tolerance)
    chosen = setting_of(best)
    result = {"args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
              "weights": src.name, "incumbent": list(incumbent), "chosen": list(chosen),
              "changed": chosen != incumbent, "reference": ref, "rows": rows}
    folder.mkdir(parents=True, exist_ok=True)
    write_json_atomic(result, folder / "selection.json")
    if args.write:
        write_full_history_setting(src, chosen, {FULL_HISTORY_SELECTION_KEY: {
            k: result[k] for k in ("incumbent", "chosen", "changed", "reference", "rows")}
            | {"episodes": args.episodes, "seed": args.seed,
               "success_tolerance": args.success_tolerance}})
    print(f"chosen for {args.split}: recentring {chosen[0]:g}, drift {chosen[1]:g} m/s + "
          f"{chosen[2]:g} x speed ({'changed' if chosen != incumbent else 'unchanged'}; "
          f"incumbent {point_name(incumbent)})" + (f" -> {src}" if args.write else ""))
    return result


if __name__ == "__main__":
    main()
