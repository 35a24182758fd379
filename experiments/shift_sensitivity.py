"""The paper's shift experiment: move every predicted sample by a constant and re-measure.

    python experiments/shift_sensitivity.py --split zara1 [--weights ours|official]

Every sample position is shifted by ``d`` [m] in both x and y (as in the authors' script),
for d in -0.1, -0.01, 0, +0.01, +0.1. The samples are drawn once (same seed for every shift),
so only the shift changes between rows. Best-of-20 ADE/FDE barely move; AMD and KDE do;
AMV (a spread) cannot. Prints a markdown table and writes ``<out>/sensitivity_<split>.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from crowdenv.data.catalog import SPLITS
from predictor.evaluation.budget import DEFAULT_BUDGET, SampleBudget
from predictor.evaluation.budget import add_arguments as add_budget_arguments
from predictor.evaluation.table1 import evaluate_model
from predictor.inference import load_official, load_pretrained
from predictor.windows import load_scenes

SHIFTS = (-0.1, -0.01, 0.0, 0.01, 0.1)  # [m]


def run(
    split: str,
    weights: str = "ours",
    budget: SampleBudget = DEFAULT_BUDGET,
    *,
    shifts: tuple[float, ...] = SHIFTS,
) -> list[dict]:
    """One row of metrics per shift."""
    model = (load_pretrained if weights == "ours" else load_official)(split).model
    scenes = load_scenes(split, "test")
    rows = []
    for d in shifts:
        r = evaluate_model(model, scenes, budget, shift=d)
        rows.append({"shift_m": d, "ade": r.ade, "fde": r.fde, "amd": r.amd, "amv": r.amv,
                     "kde": r.kde})
        print(f"shift {d:+.2f} m: ADE/FDE {r.ade:.3f}/{r.fde:.3f}  AMD/AMV {r.amd:.3f}/"
              f"{r.amv:.3f}  KDE {r.kde:.3f}", flush=True)
    return rows


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--split", default="zara1", choices=SPLITS)
    p.add_argument("--weights", choices=["ours", "official"], default="ours")
    add_budget_arguments(p)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("runs/eval"))
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    rows = run(a.split, a.weights, SampleBudget.from_args(a))
    lines = [
        f"Shift experiment, {a.weights} weights, split {a.split} (test part)",
        "",
        "| shift [m] | ADE | FDE | AMD | AMV | KDE |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['shift_m']:+.2f} | {r['ade']:.3f} | {r['fde']:.3f} | {r['amd']:.3f} "
                     f"| {r['amv']:.3f} | {r['kde']:.3f} |")
    print("\n".join(lines))
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / f"sensitivity_{a.split}_{a.weights}.json"
    path.write_text(json.dumps({"split": a.split, "weights": a.weights, "rows": rows}, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
