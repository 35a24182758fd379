"""The corrections of a trained forecaster, chosen on its split's validation part.

    python -m predictor.training.calibrate --split eth predictor/weights/eth.pt
    python -m predictor.training.calibrate --split zara2 W.pt --steps full-history-spread

Each step sets one correction of :class:`predictor.inference.Forecaster` in the weights file's
JSON ``meta`` (rewritten atomically; the model's tensors are never touched), with the table it
chose from, and appends its name to ``meta["recipe"]["steps"]``. An agent seen ``n`` frames
reads bin ``n`` (8: full histories). Objectives are measured on the online-protocol **val**
points of the split (:mod:`predictor.evaluation.online`), never on its test scene.

Steps, in the order of the shipped recipe (:data:`RECIPE_STEPS`, the default of ``--steps``):

* ``recentre-velocity-noise``: per bin 1..7, the recentring weight toward the constant-velocity
  path (``recentre_weight``) and the velocity noise (``velocity_noise``: std = base [m/s] +
  factor x last observed speed), jointly, for the bin's (AMD + AMV)/2 + (ADE + FDE)/2; bin 8
  is reset to none.
* ``speed-range``: ``speed_ref``, the :data:`SPEED_REF_QUANTILE` quantile of the val points'
  last observed speeds (faster agents are forecast slowed down to it and scaled back).
* ``crowd-speed``: ``crowd_speed_ref``, the median of the same speeds (one-frame agents are
  scaled up when their crowd walks faster).
* ``short-history-accuracy``: one recentring weight and velocity noise for bins 2..7 together,
  for the largest best-of-20 ADE/FDE ratio to constant velocity; adopted only if better than
  the file's own settings and if a met pooled-AMD target stays met.
* ``full-history-spread``: bin 8's recentring weight, input-noise factor and velocity noise,
  for the largest bin-8 ADE/FDE/AMD ratio to constant velocity; adopted only if below 1 (the
  shipped Zara2 file's last step).

The shipped ETH, Hotel, Univ and Zara1 files instead end with the full-history choice that
also runs the robot (``agents/tools/select_full_history.py``: :func:`full_history_rows`,
:func:`choose_full_history` and :func:`write_full_history_setting` here, the plain MPC's
success from ``agents``). The global noise scale and the per-bin input-noise factors
(``observed_noise``) are chosen by the training run itself (:func:`calibrate_noise`,
:func:`calibrate_observed_noise`, called from :mod:`predictor.training.train`).
"""

from __future__ import annotations

import argparse
import itertools
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from crowdenv.data.catalog import SPLITS
from predictor.evaluation.budget import SampleBudget
from predictor.evaluation.online import OnlinePoints, evaluate_online, load_points
from predictor.history import DT
from predictor.inference import LEGACY_META_KEYS, Forecaster, load_pretrained
from predictor.model import SocialImplicit
from predictor.training.checkpoint import read_meta, update_meta
from predictor.windows import SceneSet

# ------------------------------------------------------------------------------ grids
VELOCITY_NOISE_BASES = (0.0, 0.05, 0.1, 0.2, 0.3)  #: [m/s] velocity-noise bases tried (bins 1..7)
VELOCITY_NOISE_PER_SPEED = (0.0, 0.05, 0.1, 0.2)  #: [1] factors on the last observed speed tried
RECENTRE_WEIGHTS = (0.0, 0.25, 0.5, 0.75, 1.0)  #: recentring weights toward constant velocity tried
NOISE_SCALE_FACTORS = (1.0, 1.5, 2.0, 3.0, 4.0)  #: global noise-scale factors tried
OBSERVED_NOISE_FACTORS = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0)  #: per-bin input-noise factors
FULL_RECENTRE_WEIGHTS = (0.0, 0.5, 1.0)  #: bin 8's recentring weights tried
FULL_NOISE_FACTORS = (1.0, 1.25, 1.5, 1.75)  #: bin 8's input-noise factors tried
FULL_VELOCITY_NOISE_BASES = (0.0, 0.1, 0.15)  #: [m/s] bin 8's velocity-noise bases tried
FULL_VELOCITY_NOISE_PER_SPEED = (0.0, 0.1)  #: [1] bin 8's factors on the last observed speed tried
SPEED_REF_QUANTILE = 0.99  #: the share of the val points' speeds the model is trusted with
CROWD_SPEED_QUANTILE = 0.5  #: the val speed a one-frame agent's forecast is taken to have
SHORT_BINS = tuple(str(b) for b in range(2, 8))  #: online-protocol keys of 2..7 observed frames
SHORT_DRAWS = 10  #: best-of-20 draws averaged per point while choosing the short-history setting
FULL_BIN = "8"  #: the online protocol's key of agents seen for all 8 frames
FULL_HISTORY_SUCCESS_TOLERANCE = 0.01  #: MPC success a full-history point may lose [fraction]

# ------------------------------------------------------------------------------ meta keys
RECENTRE_VELOCITY_NOISE_KEY = "recentre_velocity_noise_calibration"  #: table of bins 1..7
SHORT_HISTORY_ACCURACY_KEY = "short_history_accuracy_calibration"  #: table of bins 2..7
FULL_HISTORY_SPREAD_KEY = "full_history_spread_calibration"  #: bin 8 by forecasts alone
FULL_HISTORY_SELECTION_KEY = "full_history_selection"  #: bin 8 by forecasts and the robot
#: meta keys whose presence says that bin 8 is not as trained
BIN8_CHOICE_KEYS = frozenset({FULL_HISTORY_SPREAD_KEY, FULL_HISTORY_SELECTION_KEY})


def scale_noise(model: SocialImplicit, base: list[torch.Tensor], factor: float) -> None:
    """Set every zone's ``noise_w`` to ``base`` x ``factor``."""
    with torch.no_grad():
        for c, b in zip(model.implicit_cells, base, strict=True):
            c.noise_w.copy_(b * factor)


def objective(m: dict) -> float:
    """The calibration objective (AMD + AMV)/2 + (ADE + FDE)/2 of a metrics dict."""
    return 0.5 * (m["amd"] + m["amv"]) + 0.5 * (m["ade"] + m["fde"])


# ------------------------------------------------------------------------------ training-run steps
def calibrate_noise(
    model: SocialImplicit,
    val_set: SceneSet,
    *,
    factors: tuple[float, ...] = NOISE_SCALE_FACTORS,
    target_scenes: int = 100,
    target_online_scenes: int = 300,
    seed: int = 0,
    on: str = "windows",
    online_points: OnlinePoints | None = None,
) -> dict:
    """Scale every zone's learned ``noise_w`` by the factor that minimises :func:`objective` on
    the validation part: on (every n-th of) its 8+12 windows (``on="windows"``), on its
    online-protocol points (pooled, ``"online"``), or the mean of both (``"both"``); about
    ``target_online_scenes`` evenly spaced online scenes are used.

    IMLE with K = 20 leaves our models under-dispersed (AMV far below the authors'); one
    scalar chosen on validation fixes most of it. Modifies ``model`` in place; returns the
    table of tried factors and the choice.
    """
    from predictor.evaluation.table1 import evaluate_model

    if on not in ("windows", "online", "both"):
        raise ValueError(f"calibration objective must be windows, online or both, got {on!r}")
    if on != "windows" and online_points is None:
        raise ValueError(f"calibration on {on!r} needs online_points")
    stride = max(1, len(val_set) // target_scenes)
    online_sub = None
    if online_points is not None:
        n_sc = online_points.num_scenes
        online_sub = online_points.every_nth_scene(max(1, n_sc // target_online_scenes))
    base = [c.noise_w.detach().clone() for c in model.implicit_cells]
    rows = []
    for f in factors:
        scale_noise(model, base, f)
        row: dict[str, float] = {"factor": f}
        scores = []
        if on in ("windows", "both"):
            r = evaluate_model(model, val_set, SampleBudget(seed=seed), scene_stride=stride)
            w = 0.5 * (r.amd + r.amv) + 0.5 * (r.ade + r.fde)
            row.update(ade=r.ade, fde=r.fde, amd=r.amd, amv=r.amv, kde=r.kde, windows_score=w)
            scores.append(w)
        if on in ("online", "both"):
            o = evaluate_online(online_sub, Forecaster(model).predict, SampleBudget(seed=seed))["all"]
            w = objective(o)
            row.update({f"online_{k}": o[k] for k in ("ade", "fde", "amd", "amv", "kde")},
                       online_score=w)
            scores.append(w)
        row["score"] = float(np.mean(scores))
        rows.append(row)
        print("calibration x" + f"{f:g}: " + " ".join(
            f"{k} {v:.3f}" for k, v in row.items() if k != "factor"), flush=True)
    best = min(rows, key=lambda r: r["score"])
    scale_noise(model, base, best["factor"])
    return {"factor": best["factor"], "val_scene_stride": stride, "objective": on, "rows": rows}


def _bin_objectives(result: dict, t_obs: int) -> dict:
    """Per observed-frame bin 1..t_obs-1 of an online evaluation, :func:`objective`; under
    ``"all"``, the pooled ADE/FDE [m], AMD and AMV."""
    row: dict = {str(b): objective(result[str(b)]) for b in range(1, t_obs)}
    row["all"] = {m: result["all"][m] for m in ("ade", "fde", "amd", "amv")}
    return row


def _best_per_bin(rows: list[dict], t_obs: int) -> list[dict | None]:
    """For each bin 1..t_obs-1, the row of lowest finite objective (None: no finite one)."""
    best = []
    for b in range(1, t_obs):
        ok = [r for r in rows if np.isfinite(r[str(b)])]
        best.append(min(ok, key=lambda r: r[str(b)]) if ok else None)
    return best


def _every_nth(points: OnlinePoints, target_scenes: int) -> OnlinePoints:
    """About ``target_scenes`` evenly spaced scenes of ``points``."""
    return points.every_nth_scene(max(1, points.num_scenes // target_scenes))


def calibrate_observed_noise(
    model: SocialImplicit, points: OnlinePoints, *,
    factors: tuple[float, ...] = OBSERVED_NOISE_FACTORS, target_scenes: int = 300, seed: int = 0,
) -> dict:
    """Per observed-frame bin 1..7, the factor on the (already calibrated) input noise that
    minimises that bin's :func:`objective` on the online-protocol val points
    (:class:`predictor.inference.Forecaster` ``observed_noise``; bin 8 is set to 1).

    Each factor is tried for bins 1..7 at once (one evaluation per factor); returns the
    chosen 8 factors and the table."""
    pts = _every_nth(points, target_scenes)
    fc = Forecaster(model)
    t_obs = model.t_obs
    rows = []
    for f in factors:
        fc.observed_noise = np.array([f] * (t_obs - 1) + [1.0])
        r = evaluate_online(pts, fc.predict, SampleBudget(seed=seed))
        row = {"factor": f, **_bin_objectives(r, t_obs)}
        rows.append(row)
        print(f"observed-noise x{f:g}: " + " ".join(
            f"{b}:{row[str(b)]:.2f}" for b in range(1, t_obs)), flush=True)
    chosen = [float(best["factor"]) if best else 1.0 for best in _best_per_bin(rows, t_obs)]
    return {"observed_noise": chosen + [1.0], "rows": rows}


# ------------------------------------------------------------------------------ recentre-velocity-noise
def calibrate_recentre_velocity_noise(
    forecaster: Forecaster, points: OnlinePoints, *,
    bases: tuple[float, ...] = VELOCITY_NOISE_BASES,
    per_speed: tuple[float, ...] = VELOCITY_NOISE_PER_SPEED,
    weights: tuple[float, ...] | None = RECENTRE_WEIGHTS, target_scenes: int = 300,
    seed: int = 0,
) -> dict:
    """Per observed-frame bin 1..7, the velocity noise (base [m/s], per unit of speed) and,
    with ``weights``, jointly the recentring weight toward constant velocity, that minimise
    that bin's :func:`objective` on the online-protocol val points, on top of the forecaster's
    input noise (``weights=None``: the forecaster's recentring is kept). Bin 8 is set to none.

    A bin's samples depend only on its own agents' settings, so each grid point is tried for
    bins 1..7 at once (one evaluation per point, the same random draws for every point). Sets
    the forecaster's ``velocity_noise`` (and ``recentre_weight``); returns the chosen (8, 2)
    scales (and 8 weights) and the table."""
    pts = _every_nth(points, target_scenes)
    fc = forecaster
    t_obs = fc.obs_len
    rows = []
    for w in (None,) if weights is None else weights:  # None: the forecaster's recentring kept
        if w is not None:
            fc.recentre_weight = np.array([w] * (t_obs - 1) + [0.0])
        for base in bases:
            for k in per_speed:
                fc.velocity_noise = np.array([[base, k]] * (t_obs - 1) + [[0.0, 0.0]])
                r = evaluate_online(pts, fc.predict, SampleBudget(seed=seed))
                row = {"base": base, "per_speed": k, **({} if w is None else {"recentre_weight": w}),
                       **_bin_objectives(r, t_obs)}
                rows.append(row)
                print(("" if w is None else f"recentring {w:g}, ")
                      + f"velocity noise {base:g} m/s + {k:g} x speed: " + " ".join(
                          f"{b}:{row[str(b)]:.3f}" for b in range(1, t_obs)), flush=True)
    best = _best_per_bin(rows, t_obs)
    chosen = [[float(r["base"]), float(r["per_speed"])] if r else [0.0, 0.0] for r in best]
    chosen.append([0.0, 0.0])
    fc.velocity_noise = np.array(chosen)
    out: dict = {"velocity_noise": chosen, "rows": rows}
    if weights is not None:
        out["recentre_weight"] = [float(r["recentre_weight"]) if r else 0.0 for r in best] + [0.0]
        fc.recentre_weight = np.array(out["recentre_weight"])
    return out


# ------------------------------------------------------------------------------ speed-range, crowd-speed
def last_speeds(points: OnlinePoints) -> np.ndarray:
    """Last observed speed [m/s] of every point seen for at least two frames."""
    moving = points.observed >= 2
    step = points.histories[moving, -1] - points.histories[moving, -2]  # [m] per DT
    return np.sqrt((step.astype(np.float64) ** 2).sum(-1)) / DT


def speed_reference(points: OnlinePoints, quantile: float = SPEED_REF_QUANTILE) -> float:
    """The ``quantile`` of :func:`last_speeds` [m/s]; ``ValueError`` without such points."""
    if not 0.0 < quantile <= 1.0:
        raise ValueError(f"quantile must be in (0, 1], got {quantile}")
    v = last_speeds(points)
    if not len(v):
        raise ValueError("no point observed for at least two frames: no speed to take a quantile of")
    return float(np.quantile(v, quantile))


# ------------------------------------------------------------------------------ short-history-accuracy
def short_worst_ratio(result: dict, reference: dict, bins: tuple[str, ...] = SHORT_BINS
                      ) -> tuple[float, float]:
    """(largest, sum) of the ``bins``' ADE and FDE ratios of ``result`` to ``reference``
    (:func:`predictor.evaluation.online.evaluate_online` dicts); (inf, inf) if any is not
    finite."""
    r = np.array([result[b][m] / reference[b][m] for b in bins for m in ("ade", "fde")])
    if not np.isfinite(r).all():
        return float("inf"), float("inf")
    return float(r.max()), float(r.sum())


_SHORT = slice(int(SHORT_BINS[0]) - 1, int(SHORT_BINS[-1]))  # their rows in the (8, ...) settings


def _settings(fc: Forecaster) -> tuple[np.ndarray, np.ndarray]:
    """Copies of the forecaster's per-bin recentring weights (t_obs,) and velocity-noise scales
    (t_obs, 2) [m/s, 1], zeros where it has none."""
    t_obs = fc.obs_len
    weight = (np.zeros(t_obs) if fc.recentre_weight is None
              else np.array(fc.recentre_weight, dtype=np.float64))
    noise = (np.zeros((t_obs, 2)) if fc.velocity_noise is None
             else np.array(fc.velocity_noise, dtype=np.float64))
    return weight, noise


def _set_short(fc: Forecaster, weight: np.ndarray, noise: np.ndarray, w: float, base: float,
               k: float) -> None:
    """Give bins 2..7 recentring ``w`` and velocity noise (``base`` [m/s], ``k``) on top of the
    entry arrays ``weight`` (8,) and ``noise`` (8, 2), which are not modified."""
    a, d = weight.copy(), noise.copy()
    a[_SHORT] = w
    d[_SHORT] = (base, k)
    fc.recentre_weight, fc.velocity_noise = a, d


def calibrate_short_history_accuracy(
    forecaster: Forecaster, points: OnlinePoints, *,
    weights: tuple[float, ...] = RECENTRE_WEIGHTS, bases: tuple[float, ...] = VELOCITY_NOISE_BASES,
    per_speed: tuple[float, ...] = VELOCITY_NOISE_PER_SPEED, draws: int = SHORT_DRAWS,
    amd_scenes: int = 300, seed: int = 0,
) -> dict:
    """One recentring weight and velocity noise for bins 2..7 (grid ``weights`` x ``bases`` x
    ``per_speed``) by :func:`short_worst_ratio` against constant velocity with its default
    noise, on every one of ``points``, each best-of-20 averaged over ``draws`` independent
    draws (one bin's single draw is too noisy to choose on); ties go to the smaller sum.

    The grid's best is adopted only if (1) its largest ratio is below that of the settings the
    forecaster came with and (2) it keeps a met AMD target met: if the forecaster's pooled val
    AMD (1000 samples, about ``amd_scenes`` scenes) is below constant velocity's, the
    candidate's must be too. Otherwise the forecaster is left as it was, bit for bit. Bins 1
    and 8 are never touched. Returns ``adopted``, ``recentre_weight``, ``velocity_noise`` (the
    chosen row's, or the entry's bin-2 values when kept), the objectives before and of the best
    row, the AMD check and the table."""
    from predictor.constant_velocity import ConstantVelocityPredictor

    cv_fn = ConstantVelocityPredictor().predict  # a SampleFn: it accepts the observed counts

    def accuracy(fn: Callable) -> dict:
        return evaluate_online(points, fn, SampleBudget(dist_samples=0, seed=seed), bon_draws=draws)

    fc = forecaster
    entry = (fc.recentre_weight, fc.velocity_noise)  # restored if nothing is adopted
    weight, noise = _settings(fc)
    ref = accuracy(cv_fn)
    before = short_worst_ratio(accuracy(fc.predict), ref)
    print(f"short histories: the forecaster's own settings: largest ratio to CV "
          f"{before[0]:.4f}", flush=True)
    rows = []
    for w, base, k in itertools.product(weights, bases, per_speed):
        _set_short(fc, weight, noise, w, base, k)
        worst, total = short_worst_ratio(accuracy(fc.predict), ref)
        rows.append({"recentre_weight": w, "base": base, "per_speed": k, "objective": worst,
                     "ratio_sum": total})
        print(f"short histories: recentring {w:g}, velocity noise {base:g} m/s + {k:g} x speed: "
              f"largest ratio to CV {worst:.4f}", flush=True)
    best = min(rows, key=lambda row: (row["objective"], row["ratio_sum"]))
    better = (best["objective"], best["ratio_sum"]) < before
    amd: dict = {}
    if better:  # the AMD check: only for a candidate that would be adopted
        sub = _every_nth(points, amd_scenes)
        amd["cv"] = evaluate_online(sub, cv_fn, SampleBudget(seed=seed))["all"]["amd"]
        fc.recentre_weight, fc.velocity_noise = entry
        amd["entry"] = evaluate_online(sub, fc.predict, SampleBudget(seed=seed))["all"]["amd"]
        _set_short(fc, weight, noise, best["recentre_weight"], best["base"], best["per_speed"])
        amd["candidate"] = evaluate_online(sub, fc.predict, SampleBudget(seed=seed))["all"]["amd"]
        print(f"short histories: pooled val AMD CV {amd['cv']:.3f}, the forecaster's "
              f"{amd['entry']:.3f}, the candidate's {amd['candidate']:.3f}", flush=True)
    keeps_amd = not amd or not amd["entry"] < amd["cv"] or amd["candidate"] < amd["cv"]
    adopted = bool(better and keeps_amd)
    if adopted:
        _set_short(fc, weight, noise, best["recentre_weight"], best["base"], best["per_speed"])
        w, d = float(best["recentre_weight"]), [float(best["base"]), float(best["per_speed"])]
    else:  # the settings the forecaster came with, objects included
        fc.recentre_weight, fc.velocity_noise = entry
        w, d = float(weight[_SHORT][0]), [float(x) for x in noise[_SHORT][0]]
    return {"adopted": adopted, "recentre_weight": w, "velocity_noise": d, "draws": draws,
            "objective_before": before[0], "objective": best["objective"], "amd": amd,
            "rows": rows}


# ------------------------------------------------------------------------------ full histories (bin 8)
def _full_summary(result: dict) -> dict[str, dict[str, float]]:
    """Bin 8's and the pooled ADE/FDE/AMD/AMV of an online evaluation ``result``."""
    return {key: {m: result[part][m] for m in ("ade", "fde", "amd", "amv")}
            for key, part in (("bin8", FULL_BIN), ("all", "all"))}


def full_ratio_objective(result: dict, reference: dict) -> tuple[float, dict[str, float]]:
    """(largest ratio, ratios) of bin-8 ADE, FDE and AMD of an online evaluation ``result`` to
    the ``reference``'s; inf if any is not finite. Bin-8 AMD, not the pooled one: the val
    pools hold far more short histories than the held-out scenes' recordings."""
    r = {m: result[FULL_BIN][m] / reference[FULL_BIN][m] for m in ("ade", "fde", "amd")}
    vals = np.array(list(r.values()))
    return (float(vals.max()) if np.isfinite(vals).all() else float("inf")), r


def calibrate_full_history_spread(
    forecaster: Forecaster, points: OnlinePoints, *,
    weights: tuple[float, ...] = FULL_RECENTRE_WEIGHTS,
    factors: tuple[float, ...] = FULL_NOISE_FACTORS,
    bases: tuple[float, ...] = FULL_VELOCITY_NOISE_BASES,
    per_speed: tuple[float, ...] = FULL_VELOCITY_NOISE_PER_SPEED, target_scenes: int = 300,
    seed: int = 0,
) -> dict:
    """Bin 8's recentring weight, input-noise factor and velocity noise (grid ``weights`` x
    ``factors`` x ``bases`` x ``per_speed``, the trained setting among them) that minimise
    :func:`full_ratio_objective` against constant velocity with its default noise (ties: the
    smaller sum of the ratios) on about ``target_scenes`` evenly spaced scenes of ``points``
    (the same random draws for every point). Adopted only if it beats the reference on all
    three (objective < 1); otherwise bin 8 keeps the forecaster's settings. Bins 1..7 keep
    theirs. Returns the result (``recentre_weight``, ``noise``, ``velocity_noise`` = [base,
    per_speed], ``adopted``), the reference's metrics and the table."""
    from predictor.constant_velocity import ConstantVelocityPredictor

    pts = _every_nth(points, target_scenes)
    ref = evaluate_online(pts, ConstantVelocityPredictor().predict, SampleBudget(seed=seed))
    fc = forecaster
    factor = np.array(fc.observed_noise, dtype=np.float64)
    weight, noise = _settings(fc)
    entry = (fc.recentre_weight, fc.observed_noise, fc.velocity_noise)  # restored if not adopted
    entry_bin8 = (float(weight[-1]), float(factor[-1]), [float(x) for x in noise[-1]])
    rows = []
    for w, f, base, k in itertools.product(weights, factors, bases, per_speed):
        weight[-1], factor[-1], noise[-1] = w, f, (base, k)
        fc.recentre_weight, fc.observed_noise, fc.velocity_noise = (
            weight.copy(), factor.copy(), noise.copy())
        r = evaluate_online(pts, fc.predict, SampleBudget(seed=seed))
        worst, ratios = full_ratio_objective(r, ref)
        rows.append({"recentre_weight": w, "noise": f, "base": base, "per_speed": k,
                     "objective": worst, "ratio_sum": float(sum(ratios.values())),
                     **{f"ratio_{m}": v for m, v in ratios.items()}, **_full_summary(r)})
        print(f"full histories: recentring {w:g}, noise x{f:g}, velocity noise {base:g} m/s + "
              f"{k:g} x speed: largest ratio to CV {worst:.3f} (ADE {ratios['ade']:.3f}, FDE "
              f"{ratios['fde']:.3f}, AMD {ratios['amd']:.3f})", flush=True)
    best = min(rows, key=lambda row: (row["objective"], row["ratio_sum"]))
    adopted = best["objective"] < 1.0  # beats the reference on all three
    if adopted:
        weight[-1], factor[-1], noise[-1] = (
            best["recentre_weight"], best["noise"], (best["base"], best["per_speed"]))
        fc.recentre_weight, fc.observed_noise, fc.velocity_noise = weight, factor, noise
    else:  # no grid point beats it: the settings the forecaster came with, as they were
        fc.recentre_weight, fc.observed_noise, fc.velocity_noise = entry
    w, f, d = ((float(best["recentre_weight"]), float(best["noise"]),
                [float(best["base"]), float(best["per_speed"])]) if adopted else entry_bin8)
    return {"recentre_weight": w, "noise": f, "velocity_noise": d, "adopted": bool(adopted),
            "objective": best["objective"], "reference": _full_summary(ref), "rows": rows}


def full_history_rows(
    forecaster: Forecaster, points: OnlinePoints, settings: list[tuple[float, float, float]], *,
    target_scenes: int = 300, seed: int = 0,
) -> tuple[dict, list[dict]]:
    """Bin-8 and pooled online metrics of ``forecaster`` for each bin-8 setting (recentring
    weight, velocity-noise base [m/s] and per unit of speed [1]) of ``settings``, on about
    ``target_scenes`` evenly spaced scenes of ``points`` (the same scenes and random draws as
    :func:`calibrate_full_history_spread`); the input-noise factors and bins 1..7 stay as they
    are. Returns the reference's summary (constant velocity) and one row per setting:
    ``recentre_weight``, ``base``, ``per_speed``, the bin-8 ratios to the reference
    (``ratio_ade``, ``ratio_fde``, ``ratio_amd``) and the summaries ``bin8`` and ``all``. The
    forecaster is left as it came."""
    from predictor.constant_velocity import ConstantVelocityPredictor

    pts = _every_nth(points, target_scenes)
    ref = evaluate_online(pts, ConstantVelocityPredictor().predict, SampleBudget(seed=seed))
    fc = forecaster
    entry = (fc.recentre_weight, fc.velocity_noise)
    weight, noise = _settings(fc)
    rows = []
    try:
        for w, base, k in settings:
            weight[-1], noise[-1] = w, (base, k)
            fc.recentre_weight, fc.velocity_noise = weight.copy(), noise.copy()
            r = evaluate_online(pts, fc.predict, SampleBudget(seed=seed))
            _, ratios = full_ratio_objective(r, ref)
            rows.append({"recentre_weight": float(w), "base": float(base), "per_speed": float(k),
                         **{f"ratio_{m}": float(v) for m, v in ratios.items()}, **_full_summary(r)})
            print(f"full histories: recentring {w:g}, velocity noise {base:g} m/s + {k:g} x speed: "
                  f"bin-8 ratios to CV ADE {ratios['ade']:.3f}, FDE {ratios['fde']:.3f}, AMD "
                  f"{ratios['amd']:.3f}", flush=True)
    finally:
        fc.recentre_weight, fc.velocity_noise = entry
    return _full_summary(ref), rows


def full_history_setting(path: Path) -> tuple[float, float, float]:
    """Bin 8's (recentring weight, velocity-noise base [m/s], per unit of speed) of the weights
    file ``path`` (0 where its meta has none)."""
    from predictor.inference import corrections_of

    meta = corrections_of(read_meta(path))
    weight, noise = meta["recentre_weight"], meta["velocity_noise"]
    base, k = (float(noise[-1][0]), float(noise[-1][1])) if noise else (0.0, 0.0)
    return (float(weight[-1]) if weight else 0.0), base, k


def write_full_history_setting(path: Path, setting: tuple[float, float, float],
                               extra: dict | None = None) -> None:
    """Set bin 8's recentring weight and velocity noise (``setting`` as
    :func:`full_history_setting`) in the meta of the weights file ``path``, which must carry
    both per-bin lists; bins 1..7 and the model are unchanged, the file is rewritten
    atomically, with the ``extra`` meta keys."""
    from predictor.inference import corrections_of

    meta = corrections_of(read_meta(path))
    if not meta["recentre_weight"] or not meta["velocity_noise"]:
        raise ValueError(f"{path}: no recentre_weight / velocity_noise in its meta (run the "
                         "recentre-velocity-noise step first)")
    weight = [float(x) for x in meta["recentre_weight"]]
    noise = [[float(a), float(b)] for a, b in meta["velocity_noise"]]
    w, base, k = setting
    weight[-1], noise[-1] = float(w), [float(base), float(k)]
    update_meta(path, {"recentre_weight": weight, "velocity_noise": noise, **(extra or {})},
                drop=LEGACY_CORRECTION_KEYS)


def full_setting_of(row: dict) -> tuple[float, float, float]:
    """The bin-8 setting (recentring weight, velocity-noise base [m/s], per speed) of a row."""
    return row["recentre_weight"], row["base"], row["per_speed"]


def accurate_enough(row: dict, before_row: dict) -> bool:
    """Bin-8 ADE and FDE on val no worse than those of ``before_row`` (the file's own)."""
    return (row["bin8"]["ade"] <= before_row["bin8"]["ade"]
            and row["bin8"]["fde"] <= before_row["bin8"]["fde"])


def choose_full_history(rows: list[dict], before: tuple[float, float, float],
                        tolerance: float = FULL_HISTORY_SUCCESS_TOLERANCE) -> dict:
    """The full-history choice by forecasts and the robot: of ``rows`` (each with
    ``recentre_weight``, ``base``, ``per_speed``, ``bin8`` {"ade", "fde", "amd"} and
    ``success``, the plain MPC's success on the scene's training windows, None where it was not
    run), those :func:`accurate_enough` against the row of the file's own setting ``before``
    whose success is at least that row's less ``tolerance``; of them, the lowest bin-8 AMD
    (ties: the smaller ADE + FDE). The file's own row qualifies, so nothing better keeps it.
    ``ValueError`` if that row is missing or was not run."""
    own = [r for r in rows if full_setting_of(r) == tuple(before)]
    if not own or own[0]["success"] is None:
        raise ValueError(f"no scored row of the file's own setting {before}")
    ref = own[0]
    ok = [r for r in rows if accurate_enough(r, ref) and r["success"] is not None
          and r["success"] >= ref["success"] - tolerance - 1e-12]
    return min(ok, key=lambda r: (r["bin8"]["amd"], r["bin8"]["ade"] + r["bin8"]["fde"]))


# ------------------------------------------------------------------------------ the file steps
#: the meta keys of the corrections under their earlier names (dropped when a step rewrites them)
LEGACY_CORRECTION_KEYS = tuple(LEGACY_META_KEYS)


def _as_lists(fc: Forecaster, *names: str) -> dict:
    """The forecaster's ``names`` corrections as JSON lists."""
    return {n: np.asarray(getattr(fc, n), dtype=np.float64).tolist() for n in names}


def step_recentre_velocity_noise(path: Path, split: str) -> dict:
    """The ``recentre-velocity-noise`` step on the weights file ``path``."""
    fc = load_pretrained(split, path=path)
    cal = calibrate_recentre_velocity_noise(fc, load_points(split, "val"))
    print(f"velocity noise (bins 1..8; base [m/s], per speed): {cal['velocity_noise']}")
    print(f"recentre weight (bins 1..8): {cal['recentre_weight']}")
    return {"velocity_noise": cal["velocity_noise"], "recentre_weight": cal["recentre_weight"],
            RECENTRE_VELOCITY_NOISE_KEY: cal["rows"]}


def _reference_step(split: str, key: str, quantile: float) -> dict:
    points = load_points(split, "val")
    ref = speed_reference(points, quantile)
    print(f"{key}: {ref:.3f} m/s (the {quantile:g} quantile of {split}'s online val speeds)")
    return {key: ref, f"{key}_calibration": {
        "quantile": quantile, "part": "val", "points": int((points.observed >= 2).sum())}}


def step_speed_range(path: Path, split: str) -> dict:
    """The ``speed-range`` step: ``speed_ref``."""
    return _reference_step(split, "speed_ref", SPEED_REF_QUANTILE)


def step_crowd_speed(path: Path, split: str) -> dict:
    """The ``crowd-speed`` step: ``crowd_speed_ref``."""
    return _reference_step(split, "crowd_speed_ref", CROWD_SPEED_QUANTILE)


def step_short_history_accuracy(path: Path, split: str) -> dict:
    """The ``short-history-accuracy`` step on the weights file ``path``."""
    fc = load_pretrained(split, path=path)
    cal = calibrate_short_history_accuracy(fc, load_points(split, "val"))
    updates: dict = {SHORT_HISTORY_ACCURACY_KEY: {k: cal[k] for k in (
        "adopted", "draws", "objective_before", "objective", "amd", "rows")}}
    if cal["adopted"]:
        updates.update(_as_lists(fc, "recentre_weight", "velocity_noise"))
    print(("" if cal["adopted"] else "kept (no grid point is better on val): ")
          + f"short histories (2..7 frames): recentring {cal['recentre_weight']:g}, velocity "
          f"noise {cal['velocity_noise'][0]:g} m/s + {cal['velocity_noise'][1]:g} x speed "
          f"(largest ratio to CV {cal['objective']:.4f}, before {cal['objective_before']:.4f})")
    return updates


def step_full_history_spread(path: Path, split: str) -> dict:
    """The ``full-history-spread`` step on the weights file ``path``."""
    fc = load_pretrained(split, path=path)
    cal = calibrate_full_history_spread(fc, load_points(split, "val"))
    updates: dict = {FULL_HISTORY_SPREAD_KEY: {
        k: cal[k] for k in ("adopted", "objective", "reference", "rows")}}
    if cal["adopted"]:
        updates.update(_as_lists(fc, "observed_noise", "velocity_noise", "recentre_weight"))
    print(("" if cal["adopted"] else "kept (no grid point beats constant velocity): ")
          + f"full histories: recentring {cal['recentre_weight']:g}, noise x{cal['noise']:g}, "
          f"velocity noise {cal['velocity_noise'][0]:g} m/s + {cal['velocity_noise'][1]:g} x "
          f"speed (largest ratio to CV {cal['objective']:.3f})")
    return updates


#: the file steps by name: (weights file, split) -> the meta keys to set
STEPS: dict[str, Callable[[Path, str], dict]] = {
    "recentre-velocity-noise": step_recentre_velocity_noise,
    "speed-range": step_speed_range,
    "crowd-speed": step_crowd_speed,
    "short-history-accuracy": step_short_history_accuracy,
    "full-history-spread": step_full_history_spread,
}
#: the steps of the shipped files after training, in order (Zara2 adds full-history-spread;
#: the other four the full-history choice by the robot, agents/tools/select_full_history.py)
RECIPE_STEPS = ("recentre-velocity-noise", "speed-range", "crowd-speed", "short-history-accuracy")


def run_step(path: Path, split: str, name: str) -> dict:
    """Run the step ``name`` on the weights file ``path`` and store its result and its name
    (``meta["recipe"]["steps"]``) in the file's meta."""
    if name not in STEPS:
        raise ValueError(f"unknown calibration step {name!r}; expected one of {sorted(STEPS)}")
    updates = STEPS[name](path, split)
    record_step(path, name, updates)
    print(f"{name} -> {path}", flush=True)
    return updates


def record_step(path: Path, name: str, updates: dict) -> None:
    """Store ``updates`` and the step ``name`` (appended to ``meta["recipe"]["steps"]``) in the
    meta of the weights file ``path``; corrections under their earlier key names are renamed."""
    meta = read_meta(path)
    renamed = {new: meta[old] for old, new in LEGACY_META_KEYS.items() if old in meta}
    recipe = dict(meta.get("recipe") or {})
    recipe["steps"] = [*recipe.get("steps", []), name]
    update_meta(path, {**renamed, **updates, "recipe": recipe}, drop=LEGACY_CORRECTION_KEYS)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--split", required=True, choices=SPLITS,
                   help="the split the weights were trained for (its val part is used)")
    p.add_argument("weights", type=Path, help="the weights file, rewritten in place")
    p.add_argument("--steps", default=",".join(RECIPE_STEPS),
                   help=f"comma list of {', '.join(STEPS)} (default: {','.join(RECIPE_STEPS)})")
    a = p.parse_args(argv)
    steps = [s.strip() for s in a.steps.split(",") if s.strip()]
    unknown = [s for s in steps if s not in STEPS]
    if unknown or not steps:
        raise SystemExit(f"--steps: unknown {unknown or 'none given'}; expected {sorted(STEPS)}")
    if not a.weights.is_file():
        raise SystemExit(f"no weights file at {a.weights}")
    for s in steps:
        run_step(a.weights, a.split, s)


if __name__ == "__main__":
    main()
