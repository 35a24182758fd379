"""The aggregated table and learning-curve plots of a sweep folder (``python -m agents.tools.sweep``).

    python -m agents.tools.sweep --report runs/sweep

Per scene: the baselines, then one row per PPO variant with its seeds pooled (every seed ran the
same evaluation episodes, so the pooled rates are over seeds x episodes, with Wilson 95 %
intervals). Paired tests (exact McNemar, :func:`agents.compare.mcnemar_exact`) of each variant
against the ``none`` ablation (seed k paired with seed k, episode by episode) and against ORCA
(every seed's episodes paired with ORCA's same episodes). Written to ``results.md``,
``results.csv``, ``results.json`` and ``curves_<scene>.png`` in the sweep folder.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

from agents.evaluate import PRED_COLUMNS, _num, _rate
from agents.files import load_yaml
from agents.ppo.curves import read_csv
from agents.specs import policy_label
from agents.stats import mcnemar_exact, summarize
from agents.tools.sweep_grid import baseline_specs, scene_seeds, trial_name, trial_specs
from agents.tools.trial import RESULT, write_json_atomic

TESTS = (("none", "collision"), ("none", "success"), ("orca", "collision"), ("orca", "success"))


def load(folder: Path) -> tuple[dict[str, Any], dict, dict, list[str]]:
    """(grid, trial results by (scene, predictor, seed), baseline results by (scene, policy),
    names of the grid's unfinished tasks)."""
    if not (folder / "sweep.yml").is_file():
        raise SystemExit(f"{folder}: no sweep.yml (not a sweep folder)")
    grid = load_yaml(folder / "sweep.yml")["grid"]
    trials, baselines, missing = {}, {}, []
    for spec in trial_specs(grid):
        path = folder / "trials" / spec["name"] / RESULT
        if path.is_file():
            trials[spec["scene"], spec["predictor"], spec["seed"]] = json.loads(path.read_text())
        else:
            missing.append(spec["name"])
    for spec in baseline_specs(grid):
        path = folder / "baselines" / spec["name"] / RESULT
        if path.is_file():
            baselines[spec["scene"], spec["policy"]] = json.loads(path.read_text())
        else:
            missing.append(spec["name"])
    return grid, trials, baselines, missing


def _outcomes(episodes: list[dict[str, Any]], key: str) -> list[int]:
    return [int(e[key]) for e in episodes]


def aggregate(grid: dict[str, Any], trials: dict, baselines: dict) -> list[dict[str, Any]]:
    """The table's rows (dicts with the summary, ``seeds``, and ``p_<vs>_<outcome>`` tests)."""
    rows = []
    for scene in grid["scenes"]:
        orca = baselines.get((scene, "orca"))
        for policy in grid["baselines"]:
            if (scene, policy) in baselines:
                eps = baselines[scene, policy]["episodes"]
                rows.append({"scene": scene, "policy": policy_label(policy), "variant": policy, "seeds": [],
                             **summarize(eps)})
        for predictor in grid["predictors"]:
            runs = {s: trials[scene, predictor, s]["episodes"] for s in scene_seeds(grid, scene)
                    if (scene, predictor, s) in trials}
            if not runs:
                continue
            warm = [e for s in runs for e in trials[scene, predictor, s].get("warm_start_episodes", [])]
            if warm:
                rows.append({"scene": scene, "policy": f"PPO ({predictor}) warm start only",
                             "variant": f"{predictor}_warm_start", "seeds": sorted(runs), **summarize(warm)})
            pooled = [e for s in runs for e in runs[s]]
            row = {"scene": scene, "policy": f"PPO ({predictor})", "variant": predictor,
                   "seeds": sorted(runs), **summarize(pooled)}
            for vs, outcome in TESTS:
                a: list[int] = []
                b: list[int] = []
                if vs == "none" and predictor != "none":
                    for s in runs:
                        if (scene, "none", s) in trials:
                            a += _outcomes(runs[s], outcome)
                            b += _outcomes(trials[scene, "none", s]["episodes"], outcome)
                elif vs == "orca" and orca is not None:
                    for s in runs:
                        a += _outcomes(runs[s], outcome)
                        b += _outcomes(orca["episodes"], outcome)
                if a:
                    only_a, only_b, p = mcnemar_exact(a, b)
                    row[f"p_{vs}_{outcome}"] = {"p": p, "only_a": only_a, "only_b": only_b,
                                                "pairs": len(a), "a": sum(a) / len(a), "b": sum(b) / len(b)}
            rows.append(row)
    return rows


def _p(test: dict[str, Any] | None) -> str:
    if test is None:
        return "-"
    return "< 0.001" if test["p"] < 0.001 else f"{test['p']:.3f}"


def markdown(rows: list[dict[str, Any]], grid: dict[str, Any], missing: list[str]) -> str:
    """The aggregated table with a legend line."""
    head = ("| scene | policy | seeds | episodes | success | collision | timeout | time to goal [s] "
            "| path [m] | min dist [m] | intrusion | " + " | ".join(c for c, _ in PRED_COLUMNS)
            + " | p collision vs none | p success vs none | p collision vs ORCA | p success vs ORCA |")
    lines = [head, "|" + "---|" * (15 + len(PRED_COLUMNS))]
    for r in rows:
        cells = [
            r["scene"], r["policy"], ", ".join(str(s) for s in r["seeds"]) or "-", str(r["episodes"]),
            _rate(r, "success"), _rate(r, "collision"), _rate(r, "timeout"),
            _num(r["time_to_goal"], 1), _num(r["path_length"], 1), _num(r["min_distance"], 2),
            _num(r["intrusion_ratio"], 2), *(_num(r.get(k), 2) for _, k in PRED_COLUMNS),
            *(_p(r.get(f"p_{vs}_{o}")) for vs, o in TESTS),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    episodes, seed = int(grid["table_episodes"]), int(grid["table_seed"])
    steps = grid["timesteps"] if grid["timesteps"] is not None else "ppo.yml default"
    lines += ["", f"{episodes} evaluation-window episodes (episode seeds {seed}..{seed + episodes - 1}) "
              f"per row and PPO seed, PPO seeds pooled ({steps} env steps each); rates with Wilson 95 % "
              "intervals; "
              "p: two-sided exact McNemar on the paired episodes (seed k vs the none ablation's seed k; "
              "every seed vs ORCA's same episodes)."]
    if missing:
        lines.append(f"Not finished (missing from the table): {', '.join(missing)}.")
    return "\n".join(lines)


def plot_curves(folder: Path, grid: dict[str, Any]) -> list[Path]:
    """One PNG per scene: evaluation success and collision rate vs env steps of every trial."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    styles = ("-", "--", ":", "-.")
    for scene in grid["scenes"]:
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharex=True)
        drawn = 0
        for i, predictor in enumerate(grid["predictors"]):
            for j, seed in enumerate(scene_seeds(grid, scene)):
                path = folder / "trials" / trial_name(scene, predictor, int(seed)) / "run" / "evaluations.csv"
                curve = read_csv(path)
                if not curve:
                    continue
                steps = [float(r["timesteps"]) for r in curve]
                for ax, key in zip(axes, ("success", "collision"), strict=True):
                    ax.plot(steps, [float(r[key]) for r in curve], styles[j % len(styles)], color=f"C{i}",
                            marker="o", ms=3, label=f"{predictor}, seed {seed}")
                drawn += 1
        for ax, key in zip(axes, ("success", "collision"), strict=True):
            ax.set_xlabel("env steps")
            ax.set_ylabel(f"{key} rate (training-time evaluation)")
            ax.set_ylim(-0.02, 1.02)
            ax.grid(alpha=0.3)
        if drawn:
            axes[0].legend(fontsize=8)
        fig.suptitle(f"{scene}: PPO learning curves ({drawn} trial(s))")
        fig.tight_layout()
        out = folder / f"curves_{scene}.png"
        fig.savefig(out, dpi=110)
        plt.close(fig)
        paths.append(out)
    return paths


def report(folder: Path, echo: bool = True) -> list[dict[str, Any]]:
    """Rebuild the table and plots of ``folder`` from its result files; print the table."""
    folder = Path(folder)
    grid, trials, baselines, missing = load(folder)
    rows = aggregate(grid, trials, baselines)
    text = markdown(rows, grid, missing)
    (folder / "results.md").write_text(text + "\n", encoding="utf-8")
    flat = [k for k in (rows[0] if rows else {}) if not k.startswith("p_")]
    with open(folder / "results.csv", "w", newline="", encoding="utf-8") as f:
        fields = [*flat, *(f"p_{vs}_{o}" for vs, o in TESTS)]
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(r.get(k)) for k in fields})
    write_json_atomic({"grid": grid, "missing": missing, "rows": rows}, folder / "results.json")
    plot_curves(folder, grid)
    if echo:
        print(text)
    return rows


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, dict):
        return value["p"]
    if isinstance(value, list):
        return " ".join(str(v) for v in value)
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value
