"""The full-history (bin 8) spread of the online forecasts (``predictor.full_spread``): its
objective against constant velocity, the calibration's choice on a case with a known answer,
and ``observed=None`` reading bin 8."""

from __future__ import annotations

import math

import numpy as np
import pytest

from predictor.full_spread import calibrate_full_spread, ratio_objective
from predictor.inference import Forecaster, load_pretrained
from predictor.model import DT, SocialImplicit
from predictor.online import OnlinePoints, evaluate_online


def _model() -> SocialImplicit:
    """The shipped ETH model (a fresh one ignores its noise: its noise weights start at 0)."""
    return load_pretrained("eth").model


def _result(ade: float, fde: float, amd: float) -> dict:
    return {"8": {"ade": ade, "fde": fde}, "all": {"amd": amd}}


def test_objective_is_the_largest_ratio_to_the_reference() -> None:
    ref = _result(0.4, 0.8, 1.0)
    worst, r = ratio_objective(_result(0.3, 0.6, 1.1), ref)
    assert r == pytest.approx({"ade": 0.75, "fde": 0.75, "amd": 1.1})
    assert worst == pytest.approx(1.1)
    assert ratio_objective(_result(0.2, 0.8, 0.5), ref)[0] == pytest.approx(1.0)
    assert math.isinf(ratio_objective(_result(0.2, 0.4, float("nan")), ref)[0])


def _points(fc: Forecaster, drift: float, n_sc: int = 16, per: int = 6) -> OnlinePoints:
    """Full-history points whose futures are the model's noise-free path plus a per-point
    velocity offset of ``drift`` [m/s] standard deviation, added x lead time."""
    rng = np.random.default_rng(3)
    hist = np.cumsum(rng.normal(scale=0.3, size=(n_sc * per, 8, 2)), axis=1)
    observed = np.full(len(hist), 8)
    fc.observed_noise = np.array([1.0] * 7 + [0.0])
    mean = fc.predict(hist, 1, 0, observed=observed)[:, :, 0]
    lead = (np.arange(1, 13) * DT)[None, :, None]
    fut = mean + rng.normal(size=(len(hist), 1, 2)) * drift * lead
    return OnlinePoints(hist, fut.astype(np.float64), observed,
                        np.repeat(np.arange(n_sc), per), np.arange(0, n_sc * per + 1, per),
                        np.arange(n_sc))


def test_calibration_picks_the_spread_the_truth_has() -> None:
    """The truth scatters 0.3 m/s around the model's noise-free path: of a drift of 0.02,
    0.3 or 3 m/s around that path (noise x0), 0.3 m/s is chosen (0.02 misses the truth by many
    standard deviations: AMD; 3 m/s spreads the 20 samples too thin: ADE/FDE). Bins 1..7 keep
    their settings."""
    fc = Forecaster(_model(), observed_noise=[2.0] * 7 + [1.0],
                    observed_drift=[[0.1, 0.05]] * 7 + [[0.0, 0.0]])
    pts = _points(fc, 0.3)
    fc.observed_noise = np.array([2.0] * 7 + [1.0])
    cal = calibrate_full_spread(fc, pts, factors=(0.0,), bases=(0.02, 0.3, 3.0),
                                per_speed=(0.0, 1.0), target_scenes=pts.num_scenes)
    assert cal["noise"] == 0.0 and cal["drift"] == [0.3, 0.0]
    assert [(r["base"], r["per_speed"]) for r in cal["rows"]] == [
        (0.02, 0.0), (0.02, 1.0), (0.3, 0.0), (0.3, 1.0), (3.0, 0.0), (3.0, 1.0)]
    assert cal["objective"] == min(r["objective"] for r in cal["rows"])
    np.testing.assert_array_equal(fc.observed_noise, [2.0] * 7 + [0.0])
    np.testing.assert_array_equal(fc.observed_drift, [[0.1, 0.05]] * 7 + [[0.3, 0.0]])
    # the row's figures are those of the forecaster it leaves behind
    r = evaluate_online(pts, fc.predict)
    best = min(cal["rows"], key=lambda row: row["objective"])
    assert best["bin8"]["ade"] == pytest.approx(r["8"]["ade"])
    assert best["all"]["amd"] == pytest.approx(r["all"]["amd"])


def test_no_counts_read_bin_8() -> None:
    """``observed=None`` treats everyone as a full history: the bin-8 noise factor and drift
    apply, exactly as with counts of 8."""
    fc = Forecaster(_model(), observed_noise=[3.0] * 7 + [0.5],
                    observed_drift=[[0.2, 0.0]] * 7 + [[0.1, 0.2]])
    hist = np.cumsum(np.random.default_rng(1).normal(scale=0.3, size=(5, 8, 2)), axis=1)
    a = fc.predict(hist, 30, 4)
    b = fc.predict(hist, 30, 4, observed=np.full(5, 8))
    np.testing.assert_array_equal(a, b)
    fc.observed_noise = np.array([3.0] * 7 + [1.0])
    assert not np.array_equal(fc.predict(hist, 30, 4), a)
