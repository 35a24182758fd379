"""Stage 8: one recentring and drift for every short history, chosen for accuracy against
constant velocity.

Agents seen for 2..7 frames get, from :class:`predictor.inference.Forecaster`, a recentring of
their cloud toward the constant-velocity path (``observed_anchor``, weight in [0, 1]) and a
per-agent velocity drift (``observed_drift``: std = base [m/s] + factor x last observed speed
[m/s]). Stage 4 chose them per bin for (AMD+AMV)/2 + (ADE+FDE)/2. Here one setting for all of
bins 2..7 is chosen for the issue's accuracy criterion instead: the largest over those bins of
the best-of-20 ADE and FDE ratios to constant velocity with its default noise
(:class:`predictor.constant_velocity.ConstantVelocityPredictor`), on the online-protocol
**val** points of the split, every point, each best-of-20 averaged over ``draws`` independent
draws (:func:`predictor.online.evaluate_online` ``bon_draws``; one bin's single draw is too
noisy to choose on). Ties go to the smaller sum of the ratios. One setting for six bins: six
times more points per choice than a per-bin one.

The grid's best is adopted only if (1) its largest ratio is below the forecaster's own (the
settings it came with are the incumbent) and (2) it keeps a met AMD target met: if the
forecaster's pooled val AMD (Table-1 reading, 1000 samples, about ``amd_scenes`` scenes) is
below constant velocity's, the candidate's must be too. Otherwise the forecaster is left as it
was, bit for bit. Bins 1 and 8 are never touched.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from predictor.inference import Forecaster
from predictor.online import OnlinePoints
from predictor.short_history_grid import ANCHOR_WEIGHTS, DRIFT_BASES, DRIFT_PER_SPEED

SHORT_BINS = tuple(str(b) for b in range(2, 8))  #: online-protocol keys of 2..7 observed frames
SHORT_DRAWS = 10  #: best-of-20 draws averaged per point while choosing
_SHORT = slice(int(SHORT_BINS[0]) - 1, int(SHORT_BINS[-1]))  # their rows in the (8, ...) settings


def worst_ratio(result: dict, reference: dict, bins: tuple[str, ...] = SHORT_BINS
                ) -> tuple[float, float]:
    """(largest, sum) of the ``bins``' ADE and FDE ratios of ``result`` to ``reference``
    (:func:`predictor.online.evaluate_online` dicts); (inf, inf) if any is not finite."""
    r = np.array([result[b][m] / reference[b][m] for b in bins for m in ("ade", "fde")])
    if not np.isfinite(r).all():
        return float("inf"), float("inf")
    return float(r.max()), float(r.sum())


def _set_short(fc: Forecaster, anchor: np.ndarray, drift: np.ndarray, w: float, base: float,
               k: float) -> None:
    """Give bins 2..7 recentring ``w`` and drift (``base`` [m/s], ``k``) on top of the entry
    arrays ``anchor`` (8,) and ``drift`` (8, 2), which are not modified."""
    a, d = anchor.copy(), drift.copy()
    a[_SHORT] = w
    d[_SHORT] = (base, k)
    fc.observed_anchor, fc.observed_drift = a, d


def calibrate_short_accuracy(
    forecaster: Forecaster, points: OnlinePoints, *,
    anchors: tuple[float, ...] = ANCHOR_WEIGHTS, bases: tuple[float, ...] = DRIFT_BASES,
    per_speed: tuple[float, ...] = DRIFT_PER_SPEED, draws: int = SHORT_DRAWS,
    amd_scenes: int = 300, seed: int = 0,
) -> dict:
    """Choose one recentring weight and drift for bins 2..7 (grid ``anchors`` x ``bases`` x
    ``per_speed``; default stage 4's grid, :mod:`predictor.short_history_grid`) by
    :func:`worst_ratio` against constant velocity on all of ``points``, with the adoption rule
    of the module docstring. Sets the forecaster's settings if adopted; returns ``adopted``,
    ``anchor``, ``drift`` (the chosen row's, or the entry's bin-2 values when kept), the
    objectives of the incumbent and the best row, the AMD check and the table."""
    from predictor.constant_velocity import ConstantVelocityPredictor
    from predictor.online import evaluate_online

    cv_fn = ConstantVelocityPredictor().predict  # a SampleFn: it accepts the observed counts
    def accuracy(fn) -> dict:
        return evaluate_online(points, fn, dist_samples=0, bon_draws=draws, seed=seed)

    fc = forecaster
    t_obs = fc.obs_len
    entry = (fc.observed_anchor, fc.observed_drift)  # restored if nothing is adopted
    anchor = (np.zeros(t_obs) if fc.observed_anchor is None
              else np.array(fc.observed_anchor, dtype=np.float64))
    drift = (np.zeros((t_obs, 2)) if fc.observed_drift is None
             else np.array(fc.observed_drift, dtype=np.float64))
    ref = accuracy(cv_fn)
    incumbent = worst_ratio(accuracy(fc.predict), ref)
    print(f"short histories: the forecaster's own settings: largest ratio to CV "
          f"{incumbent[0]:.4f}", flush=True)
    rows = []
    for w, base, k in itertools.product(anchors, bases, per_speed):
        _set_short(fc, anchor, drift, w, base, k)
        worst, total = worst_ratio(accuracy(fc.predict), ref)
        rows.append({"anchor": w, "base": base, "per_speed": k, "objective": worst,
                     "ratio_sum": total})
        print(f"short histories: recentring {w:g}, drift {base:g} m/s + {k:g} x speed: "
              f"largest ratio to CV {worst:.4f}", flush=True)
    best = min(rows, key=lambda row: (row["objective"], row["ratio_sum"]))
    better = (best["objective"], best["ratio_sum"]) < incumbent
    amd: dict = {}
    if better:  # the AMD check: only for a candidate that would be adopted
        sub = points.every_nth_scene(max(1, points.num_scenes // amd_scenes))
        amd["cv"] = evaluate_online(sub, cv_fn, seed=seed)["all"]["amd"]
        fc.observed_anchor, fc.observed_drift = entry
        amd["entry"] = evaluate_online(sub, fc.predict, seed=seed)["all"]["amd"]
        _set_short(fc, anchor, drift, best["anchor"], best["base"], best["per_speed"])
        amd["candidate"] = evaluate_online(sub, fc.predict, seed=seed)["all"]["amd"]
        print(f"short histories: pooled val AMD CV {amd['cv']:.3f}, the forecaster's "
              f"{amd['entry']:.3f}, the candidate's {amd['candidate']:.3f}", flush=True)
    keeps_amd = not amd or not amd["entry"] < amd["cv"] or amd["candidate"] < amd["cv"]
    adopted = bool(better and keeps_amd)
    if adopted:
        _set_short(fc, anchor, drift, best["anchor"], best["base"], best["per_speed"])
        w, d = float(best["anchor"]), [float(best["base"]), float(best["per_speed"])]
    else:  # the settings the forecaster came with, objects included
        fc.observed_anchor, fc.observed_drift = entry
        w, d = float(anchor[_SHORT][0]), [float(x) for x in drift[_SHORT][0]]
    return {"adopted": adopted, "anchor": w, "drift": d, "draws": draws,
            "incumbent_objective": incumbent[0], "objective": best["objective"], "amd": amd,
            "rows": rows}


def calibrate_short_accuracy_file(path: Path, split: str) -> dict:
    """Run :func:`calibrate_short_accuracy` for the weights file ``path`` (trained with
    ``split`` held out) on ``split``'s online val points and store the result in the file's
    meta (``observed_anchor``/``observed_drift`` if adopted, the table under
    ``short_accuracy_calibration``; rewritten atomically; the model's weights are unchanged)."""
    from predictor.checkpoint import update_meta
    from predictor.inference import load_pretrained
    from predictor.online import load_points

    fc = load_pretrained(split, path=path)
    cal = calibrate_short_accuracy(fc, load_points(split, "val"))
    updates: dict = {"short_accuracy_calibration": {
        k: cal[k] for k in ("adopted", "draws", "incumbent_objective", "objective", "amd", "rows")}}
    if cal["adopted"]:
        updates["observed_anchor"] = [float(x) for x in fc.observed_anchor]
        updates["observed_drift"] = [[float(a), float(b)] for a, b in fc.observed_drift]
    update_meta(path, updates)
    print(("" if cal["adopted"] else "kept (no grid point is better on val): ")
          + f"short histories (2..7 frames): recentring {cal['anchor']:g}, drift "
          f"{cal['drift'][0]:g} m/s + {cal['drift'][1]:g} x speed (largest ratio to CV "
          f"{cal['objective']:.4f}, the forecaster's own {cal['incumbent_objective']:.4f}) "
          f"-> {path}")
    return cal
