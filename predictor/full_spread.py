"""The spread of full-history clouds in the online protocol (a measured experiment: the shipped
weights keep bin 8 as trained; "Tried: a full-history spread" in docs/predictor.md).

Agents seen for all 8 frames (bin 8) get the model's input noise times ``observed_noise[7]``
and the per-agent velocity drift ``observed_drift[7]`` (std = base [m/s] + factor x last
observed speed [m/s], added as offset x lead time) of :class:`predictor.inference.Forecaster`.
Both are chosen here on the online-protocol **val** points of a split, against the reference
the robot would otherwise use: constant velocity with its default velocity noise
(:class:`predictor.constant_velocity.ConstantVelocityPredictor`).

Objective: the largest of three ratios to that reference, bin-8 best-of-20 ADE, bin-8 FDE and
the pooled AMD (Table-1 reading), so the chosen point has the widest uniform margin over
constant velocity in accuracy and in calibration at once. Table 1 (the model alone, full-history
windows) does not read these settings.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from predictor.inference import Forecaster
from predictor.online import OnlinePoints

FULL_NOISE_FACTORS = (0.0, 0.25, 0.5, 0.75, 1.0)  # x the model's input noise, bin 8
FULL_DRIFT_BASES = (0.1, 0.15, 0.2, 0.25)  # [m/s]
FULL_DRIFT_PER_SPEED = (0.1, 0.2)  # [1] (x the agent's last observed speed)
FULL_BIN = "8"  # the online protocol's key of agents seen for all 8 frames


def _summary(result: dict) -> dict[str, dict[str, float]]:
    """Bin 8's and the pooled ADE/FDE/AMD/AMV of an online evaluation ``result``."""
    return {key: {m: result[part][m] for m in ("ade", "fde", "amd", "amv")}
            for key, part in (("bin8", FULL_BIN), ("all", "all"))}


def ratio_objective(result: dict, reference: dict) -> tuple[float, dict[str, float]]:
    """(largest ratio, ratios) of bin-8 ADE, bin-8 FDE and pooled AMD of an online evaluation
    ``result`` to the ``reference``'s (:func:`predictor.online.evaluate_online` dicts)."""
    r = {
        "ade": result[FULL_BIN]["ade"] / reference[FULL_BIN]["ade"],
        "fde": result[FULL_BIN]["fde"] / reference[FULL_BIN]["fde"],
        "amd": result["all"]["amd"] / reference["all"]["amd"],
    }
    vals = np.array(list(r.values()))
    return (float(vals.max()) if np.isfinite(vals).all() else float("inf")), r


def calibrate_full_spread(
    forecaster: Forecaster, points: OnlinePoints, *,
    factors: tuple[float, ...] = FULL_NOISE_FACTORS, bases: tuple[float, ...] = FULL_DRIFT_BASES,
    per_speed: tuple[float, ...] = FULL_DRIFT_PER_SPEED, target_scenes: int = 300,
    seed: int = 0,
) -> dict:
    """Choose bin 8's noise factor and drift (grid ``factors`` x ``bases`` x ``per_speed``) that
    minimise :func:`ratio_objective` against constant velocity on about ``target_scenes``
    evenly spaced scenes of ``points`` (the same random draws for every grid point). Bins 1..7
    keep the forecaster's settings. Sets the forecaster's bin-8 entries; returns the choice
    (``noise``, ``drift`` = [base, per_speed]), the reference's metrics and the table."""
    from predictor.constant_velocity import ConstantVelocityPredictor
    from predictor.online import evaluate_online

    pts = points.every_nth_scene(max(1, points.num_scenes // target_scenes))
    cv = ConstantVelocityPredictor()
    ref = evaluate_online(pts, lambda h, s, rng, observed: cv.predict(h, s, rng), seed=seed)
    fc = forecaster
    noise = np.array(fc.observed_noise, dtype=np.float64)
    t_obs = len(noise)
    drift = (np.zeros((t_obs, 2)) if fc.observed_drift is None
             else np.array(fc.observed_drift, dtype=np.float64))
    rows = []
    for f in factors:
        for base in bases:
            for k in per_speed:
                noise[-1] = f
                drift[-1] = (base, k)
                fc.observed_noise = noise.copy()
                fc.observed_drift = drift.copy()
                r = evaluate_online(pts, fc.predict, seed=seed)
                worst, ratios = ratio_objective(r, ref)
                rows.append({"noise": f, "base": base, "per_speed": k, "objective": worst,
                             **{f"ratio_{m}": v for m, v in ratios.items()}, **_summary(r)})
                print(f"full-history noise x{f:g}, drift {base:g} m/s + {k:g} x speed: "
                      f"largest ratio to CV {worst:.3f} (ADE {ratios['ade']:.3f}, FDE "
                      f"{ratios['fde']:.3f}, pooled AMD {ratios['amd']:.3f})", flush=True)
    best = min(rows, key=lambda row: row["objective"])
    noise[-1] = best["noise"]
    drift[-1] = (best["base"], best["per_speed"])
    fc.observed_noise = noise
    fc.observed_drift = drift
    return {"noise": float(best["noise"]), "drift": [float(best["base"]), float(best["per_speed"])],
            "objective": best["objective"], "reference": _summary(ref), "rows": rows}


def calibrate_full_spread_file(path: Path, split: str) -> dict:
    """Choose bin 8's spread for the weights file ``path`` (trained with ``split`` held out) on
    ``split``'s online val points and store it in the file's meta (``observed_noise[7]``,
    ``observed_drift[7]``, the table under ``full_spread_calibration``; rewritten atomically;
    the model's weights are unchanged)."""
    from predictor.checkpoint import update_meta
    from predictor.inference import load_pretrained
    from predictor.online import load_points

    fc = load_pretrained(split, path=path)
    cal = calibrate_full_spread(fc, load_points(split, "val"))
    update_meta(path, {
        "observed_noise": [float(x) for x in fc.observed_noise],
        "observed_drift": [[float(a), float(b)] for a, b in fc.observed_drift],
        "full_spread_calibration": {k: cal[k] for k in ("objective", "reference", "rows")}})
    print(f"full histories: noise x{cal['noise']:g}, drift {cal['drift'][0]:g} m/s + "
          f"{cal['drift'][1]:g} x speed (largest ratio to CV {cal['objective']:.3f}) -> {path}")
    return cal
