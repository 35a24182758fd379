"""The centre and spread of full-history clouds in the online protocol.

Stage 7 (an experiment, not shipped: docs/predictor.md, "Tried: full histories recentred and
widened"; it meets the pooled-AMD target on every split and costs the MPC on Univ 0.855 ->
0.625 success) and stage 9 (the same calibration on top of stage 8, shipped for Zara2) use
:func:`calibrate_full_spread`; stage 10 (ETH, Hotel, Univ, Zara1) scores its grid with
:func:`full_history_rows` and chooses in ``agents/select_full_history.py``, because its rule
also runs the robot.

Agents seen for all 8 frames (bin 8) get, from :class:`predictor.inference.Forecaster`, the
recentring toward the constant-velocity path ``observed_anchor[7]`` (weight in [0, 1]), the
model's input noise times ``observed_noise[7]`` and the per-agent velocity drift
``observed_drift[7]`` (std = base [m/s] + factor x last observed speed [m/s], added as offset x
lead time). The three are chosen together here, on a grid, on the online-protocol **val**
points of a split, against the reference the robot would otherwise use: constant velocity with
its default velocity noise (:class:`predictor.constant_velocity.ConstantVelocityPredictor`).

Objective: the largest of three bin-8 ratios to that reference, best-of-20 ADE, FDE and AMD
(Table-1 reading), so the chosen point has the widest uniform margin over constant velocity in
accuracy and in calibration at once; ties go to the smaller sum of the three. It is adopted
only if it beats constant velocity on all three (objective < 1); otherwise bin 8 keeps its
settings. Bin-8 AMD, not the pooled one: the val pools hold far more short histories than the
held-out scenes' recordings, so a pooled val AMD would reward another trade-off than the one
the test pools need. The grid holds the trained setting (weight 0, factor 1, no drift).
Table 1 (the model alone, full-history windows) does not read these settings.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from predictor.inference import Forecaster
from predictor.online import OnlinePoints

FULL_ANCHORS = (0.0, 0.5, 1.0)  # recentring weights toward the constant-velocity path, bin 8
FULL_NOISE_FACTORS = (1.0, 1.25, 1.5, 1.75)  # x the model's input noise, bin 8
FULL_DRIFT_BASES = (0.0, 0.1, 0.15)  # [m/s]
FULL_DRIFT_PER_SPEED = (0.0, 0.1)  # [1] (x the agent's last observed speed)
FULL_BIN = "8"  # the online protocol's key of agents seen for all 8 frames
FULL_SPREAD_KEY = "full_spread_calibration"  #: meta key of this calibration's table (stage 9)
FULL_HISTORY_SELECTION_KEY = "full_history_selection"  #: meta key of stage 10's table
#: meta keys whose presence says that bin 8 is not as trained
BIN8_CHOICE_KEYS = frozenset({FULL_SPREAD_KEY, FULL_HISTORY_SELECTION_KEY})


def _anchor_and_drift(fc: Forecaster) -> tuple[np.ndarray, np.ndarray]:
    """Copies of the forecaster's per-bin recentring weights (t_obs,) and drift scales
    (t_obs, 2) [m/s, 1], zeros where it has none."""
    t_obs = len(fc.observed_noise)
    anchor = (np.zeros(t_obs) if fc.observed_anchor is None
              else np.array(fc.observed_anchor, dtype=np.float64))
    drift = (np.zeros((t_obs, 2)) if fc.observed_drift is None
             else np.array(fc.observed_drift, dtype=np.float64))
    return anchor, drift


def _summary(result: dict) -> dict[str, dict[str, float]]:
    """Bin 8's and the pooled ADE/FDE/AMD/AMV of an online evaluation ``result``."""
    return {key: {m: result[part][m] for m in ("ade", "fde", "amd", "amv")}
            for key, part in (("bin8", FULL_BIN), ("all", "all"))}


def ratio_objective(result: dict, reference: dict) -> tuple[float, dict[str, float]]:
    """(largest ratio, ratios) of bin-8 ADE, FDE and AMD of an online evaluation ``result`` to
    the ``reference``'s (:func:`predictor.online.evaluate_online` dicts); inf if any is not
    finite."""
    r = {m: result[FULL_BIN][m] / reference[FULL_BIN][m] for m in ("ade", "fde", "amd")}
    vals = np.array(list(r.values()))
    return (float(vals.max()) if np.isfinite(vals).all() else float("inf")), r


def calibrate_full_spread(
    forecaster: Forecaster, points: OnlinePoints, *,
    anchors: tuple[float, ...] = FULL_ANCHORS, factors: tuple[float, ...] = FULL_NOISE_FACTORS,
    bases: tuple[float, ...] = FULL_DRIFT_BASES,
    per_speed: tuple[float, ...] = FULL_DRIFT_PER_SPEED, target_scenes: int = 300,
    seed: int = 0,
) -> dict:
    """Choose bin 8's recentring weight, noise factor and drift (grid ``anchors`` x ``factors``
    x ``bases`` x ``per_speed``) that minimise :func:`ratio_objective` against constant
    velocity (ties: the smaller sum of the ratios) on about ``target_scenes`` evenly spaced
    scenes of ``points`` (the same random draws for every grid point). The choice is adopted
    only if it beats the reference on all three (objective < 1); otherwise bin 8 keeps the
    forecaster's settings. Bins 1..7 keep theirs. Sets the forecaster's bin-8 entries; returns
    the result (``anchor``, ``noise``, ``drift`` = [base, per_speed], ``adopted``), the
    reference's metrics and the table."""
    from predictor.constant_velocity import ConstantVelocityPredictor
    from predictor.online import evaluate_online

    pts = points.every_nth_scene(max(1, points.num_scenes // target_scenes))
    cv = ConstantVelocityPredictor()
    ref = evaluate_online(pts, cv.predict, seed=seed)
    fc = forecaster
    noise = np.array(fc.observed_noise, dtype=np.float64)
    anchor, drift = _anchor_and_drift(fc)
    entry = (fc.observed_anchor, fc.observed_noise, fc.observed_drift)  # restored if not adopted
    entry_bin8 = (float(anchor[-1]), float(noise[-1]), [float(x) for x in drift[-1]])
    rows = []
    for w, f, base, k in itertools.product(anchors, factors, bases, per_speed):
        anchor[-1], noise[-1], drift[-1] = w, f, (base, k)
        fc.observed_anchor, fc.observed_noise, fc.observed_drift = (
            anchor.copy(), noise.copy(), drift.copy())
        r = evaluate_online(pts, fc.predict, seed=seed)
        worst, ratios = ratio_objective(r, ref)
        rows.append({"anchor": w, "noise": f, "base": base, "per_speed": k, "objective": worst,
                     "ratio_sum": float(sum(ratios.values())),
                     **{f"ratio_{m}": v for m, v in ratios.items()}, **_summary(r)})
        print(f"full histories: recentring {w:g}, noise x{f:g}, drift {base:g} m/s + {k:g} x "
              f"speed: largest ratio to CV {worst:.3f} (ADE {ratios['ade']:.3f}, FDE "
              f"{ratios['fde']:.3f}, AMD {ratios['amd']:.3f})", flush=True)
    best = min(rows, key=lambda row: (row["objective"], row["ratio_sum"]))
    adopted = best["objective"] < 1.0  # beats the reference on all three
    if adopted:
        anchor[-1], noise[-1], drift[-1] = (
            best["anchor"], best["noise"], (best["base"], best["per_speed"]))
        fc.observed_anchor, fc.observed_noise, fc.observed_drift = anchor, noise, drift
    else:  # no grid point beats it: the settings the forecaster came with, as they were
        fc.observed_anchor, fc.observed_noise, fc.observed_drift = entry
    w, f, d = ((float(best["anchor"]), float(best["noise"]),
                [float(best["base"]), float(best["per_speed"])]) if adopted else entry_bin8)
    return {"anchor": w, "noise": f, "drift": d, "adopted": bool(adopted),
            "objective": best["objective"], "reference": _summary(ref), "rows": rows}


def calibrate_full_spread_file(path: Path, split: str) -> dict:
    """Choose bin 8's centre and spread for the weights file ``path`` (trained with ``split``
    held out) on ``split``'s online val points and store them in the file's meta
    (``observed_anchor[7]``, ``observed_noise[7]``, ``observed_drift[7]``, the table under
    ``full_spread_calibration``; rewritten atomically; the model's weights are unchanged)."""
    from predictor.checkpoint import update_meta
    from predictor.inference import load_pretrained
    from predictor.online import load_points

    fc = load_pretrained(split, path=path)
    cal = calibrate_full_spread(fc, load_points(split, "val"))
    updates: dict = {FULL_SPREAD_KEY: {
        k: cal[k] for k in ("adopted", "objective", "reference", "rows")}}
    if cal["adopted"]:
        updates.update({
            "observed_noise": [float(x) for x in fc.observed_noise],
            "observed_drift": [[float(a), float(b)] for a, b in fc.observed_drift],
            "observed_anchor": [float(x) for x in fc.observed_anchor]})
    update_meta(path, updates)
    print(("" if cal["adopted"] else "kept (no grid point beats constant velocity): ")
          + f"full histories: recentring {cal['anchor']:g}, noise x{cal['noise']:g}, drift "
          f"{cal['drift'][0]:g} m/s + {cal['drift'][1]:g} x speed (largest ratio to CV "
          f"{cal['objective']:.3f}) -> {path}")
    return cal


def full_history_rows(
    forecaster: Forecaster, points: OnlinePoints, settings: list[tuple[float, float, float]], *,
    target_scenes: int = 300, seed: int = 0,
) -> tuple[dict, list[dict]]:
    """Bin-8 and pooled online metrics of ``forecaster`` for each bin-8 setting (recentring
    weight ``observed_anchor[7]``, drift base [m/s] and drift per unit of speed [1],
    ``observed_drift[7]``) of ``settings``, on about ``target_scenes`` evenly spaced scenes of
    ``points`` (the same scenes and random draws as :func:`calibrate_full_spread`); the
    input-noise factors and bins 1..7 stay as they are. Returns the reference's summary
    (constant velocity) and one row per setting: ``anchor``, ``base``, ``per_speed``, the
    bin-8 ratios to the reference (``ratio_ade``, ``ratio_fde``, ``ratio_amd``) and the
    summaries ``bin8`` and ``all``. The forecaster is left as it came."""
    from predictor.constant_velocity import ConstantVelocityPredictor
    from predictor.online import evaluate_online

    pts = points.every_nth_scene(max(1, points.num_scenes // target_scenes))
    ref = evaluate_online(pts, ConstantVelocityPredictor().predict, seed=seed)
    fc = forecaster
    entry = (fc.observed_anchor, fc.observed_drift)
    anchor, drift = _anchor_and_drift(fc)
    rows = []
    try:
        for w, base, k in settings:
            anchor[-1], drift[-1] = w, (base, k)
            fc.observed_anchor, fc.observed_drift = anchor.copy(), drift.copy()
            r = evaluate_online(pts, fc.predict, seed=seed)
            _, ratios = ratio_objective(r, ref)
            rows.append({"anchor": float(w), "base": float(base), "per_speed": float(k),
                         **{f"ratio_{m}": float(v) for m, v in ratios.items()}, **_summary(r)})
            print(f"full histories: recentring {w:g}, drift {base:g} m/s + {k:g} x speed: bin-8 "
                  f"ratios to CV ADE {ratios['ade']:.3f}, FDE {ratios['fde']:.3f}, AMD "
                  f"{ratios['amd']:.3f}", flush=True)
    finally:
        fc.observed_anchor, fc.observed_drift = entry
    return _summary(ref), rows


def full_history_setting(path: Path) -> tuple[float, float, float]:
    """Bin 8's (recentring weight, drift base [m/s], drift per unit of speed) of the weights
    file ``path`` (0 where its meta has no recentring or no drift)."""
    from predictor.checkpoint import read_meta

    meta = read_meta(path)
    anchor, drift = meta.get("observed_anchor"), meta.get("observed_drift")
    base, k = (float(drift[-1][0]), float(drift[-1][1])) if drift else (0.0, 0.0)
    return (float(anchor[-1]) if anchor else 0.0), base, k


def write_full_history_setting(path: Path, setting: tuple[float, float, float],
                               extra: dict | None = None) -> None:
    """Set bin 8's recentring weight and drift (``setting`` as :func:`full_history_setting`)
    in the meta of the weights file ``path``, which must carry both per-bin lists (stage 4 and
    later); bins 1..7 and the model are unchanged, the file is rewritten atomically, with the
    ``extra`` meta keys."""
    from predictor.checkpoint import read_meta, update_meta

    meta = read_meta(path)
    if not meta.get("observed_anchor") or not meta.get("observed_drift"):
        raise ValueError(f"{path}: no observed_anchor / observed_drift in its meta (stage 4 "
                         "or later weights are needed)")
    anchor = [float(x) for x in meta["observed_anchor"]]
    drift = [[float(a), float(b)] for a, b in meta["observed_drift"]]
    w, base, k = setting
    anchor[-1], drift[-1] = float(w), [float(base), float(k)]
    update_meta(path, {"observed_anchor": anchor, "observed_drift": drift, **(extra or {})})
