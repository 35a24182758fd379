"""``python -m predictor.evaluate --protocol online``: run :mod:`predictor.evaluation.online` for our
weights, the official checkpoints and constant velocity, print and write the tables."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from predictor.constant_velocity import ConstantVelocityPredictor
from predictor.contract import check_forecast
from predictor.evaluation.budget import SampleBudget
from predictor.evaluation.online import BINS, compare_bins, evaluate_online, load_points
from predictor.plugins import is_plugin, make_plugin, split_outside_brackets, unknown_forecaster_message

MODEL_LABELS = {"ours": "ours", "official": "official", "cv": "CV"}


def _sampler(name: str, split: str, a: argparse.Namespace):
    from predictor.inference import load_official, load_pretrained

    if name == "ours":
        path = a.weights
        if path is not None and Path(path).is_dir():
            path = Path(path) / f"{split}.pt"
        fc = load_pretrained(split, path=path)
        fc.observed_noise = fc.observed_noise * a.noise_factor  # 1: the weights as shipped
        if a.full_noise is not None:  # bin 8's own factor (shipped: 1)
            fc.observed_noise[-1] = a.full_noise
        if a.full_velocity_noise is not None:  # bin 8's velocity noise set to the flag's
            scales = (fc.velocity_noise if fc.velocity_noise is not None
                      else np.zeros((fc.obs_len, 2))).copy()
            scales[-1] = a.full_velocity_noise
            fc.velocity_noise = scales
        return fc.predict
    if name == "official":
        return load_official(split).predict
    if name == "cv":
        cv = ConstantVelocityPredictor(noise_std=a.cv_noise)
        return cv.predict
    if is_plugin(name):  # built for the split; every output checked against the contract
        fc = make_plugin(name, split=split)

        def checked(histories: np.ndarray, num_samples: int, rng: np.random.Generator,
                    observed: np.ndarray | None = None) -> np.ndarray:
            out = fc.predict(histories, num_samples, rng, observed=observed)
            return check_forecast(out, len(histories), num_samples, name)

        return checked
    raise SystemExit(f"online: {unknown_forecaster_message(name, tuple(MODEL_LABELS))}")


def _cell(r: dict[str, float]) -> str:
    if not r["count"]:
        return "-"
    cell = f"{r['ade']:.2f}/{r['fde']:.2f}<br>{r['amd']:.2f}/{r['amv']:.3f}<br>{r['kde']:.2f}"
    if np.isfinite(r.get("cover50", np.nan)):  # coverage at 50 % / 90 % (calibrated: 0.50/0.90)
        cell += f"<br>{r['cover50']:.2f}/{r['cover90']:.2f}"
    return cell


def split_table(split: str, res: dict[str, dict[str, dict[str, float]]]) -> str:
    """Markdown: rows = observed-frame bins and pooled, columns = models."""
    models = list(res)
    first = res[models[0]]
    lines = [f"| {split}: observed frames | points (scenes) | "
             + " | ".join(MODEL_LABELS.get(m, m) for m in models) + " |",
             "|---|---|" + "---|" * len(models)]
    for key in [str(b) for b in BINS] + ["all"]:
        label = "pooled" if key == "all" else ("8 (full)" if key == "8" else key)
        lines.append(f"| {label} | {int(first[key]['count'])} ({int(first[key]['scenes'])}) | "
                     + " | ".join(_cell(res[m][key]) for m in models) + " |")
    return "\n".join(lines) + "\n"


def summary_table(all_res: dict[str, dict[str, dict[str, dict[str, float]]]]) -> str:
    """Markdown: pooled and short-history (1-7 frames ADE/FDE) rows per split."""
    splits = list(all_res)
    models = list(all_res[splits[0]])
    head = "| split | points | " + " | ".join(f"{MODEL_LABELS.get(m, m)} pooled" for m in models) + " |"
    lines = [head, "|---|---|" + "---|" * len(models)]
    for s in splits:
        r = all_res[s]
        lines.append(f"| {s} | {int(r[models[0]]['all']['count'])} | "
                     + " | ".join(_cell(r[m]["all"]) for m in models) + " |")
    return "\n".join(lines) + "\n"


def comparison_table(all_res: dict[str, dict[str, dict[str, dict[str, float]]]],
                     draws: int) -> str:
    """Markdown: per split and bin with 2+ observed frames, ours - CV best-of-N ADE and FDE
    [m] with standard errors over ``draws`` draws and their z; a bin is lost where either
    difference is >= 0, and the loss is marked significant where that difference's z > 2."""
    lines = [f"Ours - CV, best-of-N ADE / FDE [m] +- standard error over {draws} draws (z); "
             "negative: ours better.", "",
             "| split | " + " | ".join(str(b) for b in BINS[1:])
             + " | bins lost (either difference >= 0; marked where z > 2) |",
             "|---|" + "---|" * len(BINS[1:]) + "---|"]
    for s, res in all_res.items():
        cmp = compare_bins(res["ours"], res["cv"])
        cells, lost = [], []
        for b, r in cmp.items():
            cells.append(" / ".join(f"{r[f'd_{m}']:+.3f}+-{r[f'd_{m}_se']:.3f} ({r[f'z_{m}']:+.1f})"
                                    for m in ("ade", "fde")))
            if r["d_ade"] >= 0 or r["d_fde"] >= 0:
                sig = r["z_ade"] > 2 or r["z_fde"] > 2
                lost.append(f"{b}{' (z > 2)' if sig else ''}")
        lines.append(f"| {s} | " + " | ".join(cells) + f" | {', '.join(lost) or 'none'} |")
    return "\n".join(lines) + "\n"


def plot_bins(all_res: dict[str, dict], path: Path) -> None:
    """Best-of-20 ADE, AMD and the 90 % coverage per observed-frame bin, one column of panels
    per split (PNG; needs matplotlib, the ``plot`` extra: skipped with a note without it)."""
    try:
        import matplotlib
    except ImportError:
        print("matplotlib not installed: no plot (pip install matplotlib)")
        return

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    splits = list(all_res)
    keys = ("ade", "amd", "cover90")
    fig, axes = plt.subplots(len(keys), len(splits), figsize=(3.2 * len(splits), 8.0),
                             squeeze=False)
    x = list(BINS)
    for j, s in enumerate(splits):
        for m, r in all_res[s].items():
            for i, key in enumerate(keys):
                axes[i, j].plot(x, [r[str(b)].get(key, np.nan) for b in BINS], marker="o", ms=3,
                                label=MODEL_LABELS.get(m, m))
        axes[0, j].set_title(s)
        axes[1, j].set_yscale("log")
        axes[2, j].axhline(0.9, color="grey", lw=0.8, ls="--")  # calibrated
        axes[2, j].set_ylim(0.0, 1.02)
        axes[-1, j].set_xlabel("observed frames")
    axes[0, 0].set_ylabel("best-of-20 ADE [m]")
    axes[1, 0].set_ylabel("AMD")
    axes[2, 0].set_ylabel("coverage of the 90 % region")
    axes[0, 0].legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_online(a: argparse.Namespace, splits: list[str]) -> dict:
    """Evaluate every model on every split's online points; write ``<out>/online_<part>_<tag>``."""
    models = [m.strip() for m in split_outside_brackets(a.models or "ours,official,cv") if m.strip()]
    t_all = time.perf_counter()
    all_res: dict[str, dict] = {}
    timing: dict[str, dict[str, float]] = {}
    for s in splits:
        t0 = time.perf_counter()
        pts = load_points(s, a.part)
        all_res[s] = {}
        timing[s] = {"load_s": round(time.perf_counter() - t0, 2)}
        for m in models:
            t1 = time.perf_counter()
            all_res[s][m] = evaluate_online(
                pts, _sampler(m, s, a), SampleBudget.from_args(a), bon_draws=a.bon_draws
            )
            timing[s][m] = round(time.perf_counter() - t1, 2)
            r = all_res[s][m]["all"]
            print(f"{m:8s} {s:6s} {a.part}: {int(r['count'])} points, {int(r['scenes'])} scenes: "
                  f"ADE/FDE {r['ade']:.3f}/{r['fde']:.3f} AMD/AMV {r['amd']:.3f}/{r['amv']:.3f} "
                  f"KDE {r['kde']:.2f} coverage 50/90 % {r['cover50']:.3f}/{r['cover90']:.3f} "
                  f"({timing[s][m]:.1f} s)", flush=True)
    total = time.perf_counter() - t_all
    md = [f"Online protocol ({a.part}): cells ADE/FDE best of {a.bon_samples} [m]"
          + ("" if a.bon_draws == 1 else f" (mean of {a.bon_draws} draws)") + ", AMD/AMV "
          f"(Table-1 reading, {a.dist_samples} samples), KDE NLL [nats], coverage of the central "
          f"50 % / 90 % regions of the samples' Gaussian fit (calibrated: 0.50/0.90); CV noise "
          f"{a.cv_noise} m/s; our noise factors x{a.noise_factor:g}"
          + ("" if a.full_velocity_noise is None else
             f"; full-history velocity noise {a.full_velocity_noise[0]:g} m/s + "
             f"{a.full_velocity_noise[1]:g} x speed")
          + ("" if a.full_noise is None else f"; full-history noise factor {a.full_noise:g}")
          + ".", ""]
    md.append(summary_table(all_res))
    if a.bon_draws > 1 and "ours" in models and "cv" in models:
        md.append(comparison_table(all_res, a.bon_draws))
    for s in splits:
        md.append(split_table(s, all_res[s]))
    md.append(f"Run time {total:.0f} s ({len(splits)} splits, models {', '.join(models)}).\n")
    text = "\n".join(md)
    a.out.mkdir(parents=True, exist_ok=True)
    tag = "all" if len(splits) == 5 else "_".join(splits)
    base = a.out / f"online_{a.part}_{tag}"
    tmp = base.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(base.with_suffix(".md"))
    tmp = base.with_suffix(".json.tmp")
    tmp.write_text(json.dumps({
        "part": a.part, "bon_samples": a.bon_samples, "bon_draws": a.bon_draws,
        "dist_samples": a.dist_samples,
        "seed": a.seed, "cv_noise": a.cv_noise, "noise_factor": a.noise_factor,
        "full_velocity_noise": a.full_velocity_noise, "full_noise": a.full_noise,
        "seconds": round(total, 1), "timing": timing,
        "results": all_res,
    }, indent=2, default=float))
    tmp.replace(base.with_suffix(".json"))
    plot_bins(all_res, base.with_suffix(".png"))
    print(text)
    print(f"wrote {base}.md, .json and .png ({total:.0f} s)")
    return all_res


