"""The full-history-spread step (:mod:`predictor.training.calibrate`): bin 8's centre and
spread of the online forecasts, its objective against constant velocity, the choices on cases
with a known answer, which shipped files carry it (Zara2's), and ``observed=None`` reading
bin 8."""

from __future__ import annotations

import math

import numpy as np
import pytest

from predictor.evaluation.online import OnlinePoints, evaluate_online
from predictor.history import DT
from predictor.inference import Forecaster, load_pretrained
from predictor.model import SocialImplicit
from predictor.training.calibrate import (
    FULL_HISTORY_SPREAD_KEY,
    calibrate_full_history_spread,
    full_ratio_objective,
)


def _model() -> SocialImplicit:
    """The shipped ETH model (a fresh one ignores its noise: its noise weights start at 0)."""
    return load_pretrained("eth").model


def _result(ade: float, fde: float, amd: float, pooled_amd: float = 5.0) -> dict:
    return {"8": {"ade": ade, "fde": fde, "amd": amd, "amv": 1.0},
            "all": {"ade": 1.0, "fde": 2.0, "amd": pooled_amd, "amv": 1.0}}


def test_objective_is_the_largest_bin_8_ratio_to_the_reference() -> None:
    ref = _result(0.4, 0.8, 1.0)
    worst, r = full_ratio_objective(_result(0.3, 0.6, 1.1), ref)
    assert r == pytest.approx({"ade": 0.75, "fde": 0.75, "amd": 1.1})
    assert worst == pytest.approx(1.1)
    assert full_ratio_objective(_result(0.2, 0.8, 0.5), ref)[0] == pytest.approx(1.0)
    assert math.isinf(full_ratio_objective(_result(0.2, 0.4, float("nan")), ref)[0])
    # the pooled AMD (bins 1..7 too) is not part of it
    assert full_ratio_objective(_result(0.3, 0.6, 0.9, 50.0), ref)[0] == pytest.approx(0.9)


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
                    velocity_noise=[[0.1, 0.05]] * 7 + [[0.0, 0.0]])
    pts = _points(fc, 0.3)
    fc.observed_noise = np.array([2.0] * 7 + [1.0])
    cal = calibrate_full_history_spread(fc, pts, weights=(0.0,), factors=(0.0,), bases=(0.02, 0.3, 3.0),
                                per_speed=(0.0, 1.0), target_scenes=pts.num_scenes)
    assert cal["recentre_weight"] == 0.0 and cal["noise"] == 0.0 and cal["velocity_noise"] == [0.3, 0.0]
    assert [(r["base"], r["per_speed"]) for r in cal["rows"]] == [
        (0.02, 0.0), (0.02, 1.0), (0.3, 0.0), (0.3, 1.0), (3.0, 0.0), (3.0, 1.0)]
    assert cal["objective"] == min(r["objective"] for r in cal["rows"])
    np.testing.assert_array_equal(fc.observed_noise, [2.0] * 7 + [0.0])
    np.testing.assert_array_equal(fc.velocity_noise, [[0.1, 0.05]] * 7 + [[0.3, 0.0]])
    # the row's figures are those of the forecaster it leaves behind
    r = evaluate_online(pts, fc.predict)
    best = min(cal["rows"], key=lambda row: row["objective"])
    assert best["bin8"]["ade"] == pytest.approx(r["8"]["ade"])
    assert best["bin8"]["amd"] == pytest.approx(r["8"]["amd"])
    assert best["all"]["amd"] == pytest.approx(r["all"]["amd"])


def test_calibration_recentres_on_the_path_the_truth_follows() -> None:
    """The truth follows the constant-velocity path (plus 0.05 m/s of velocity scatter), which
    the model's noise-free path does not: with the spread fixed at that scatter (noise x0,
    drift 0.05 m/s), recentring weight 1 scores best, then 0.5, then 0. (Such tight clouds
    lose to constant velocity's 0.3 m/s on AMD, so nothing is adopted.)"""
    fc = Forecaster(_model(), observed_noise=[1.0] * 8, recentre_weight=[0.0] * 8)
    rng = np.random.default_rng(5)
    n_sc, per = 16, 6
    step = rng.normal(scale=0.3, size=(n_sc * per, 1, 2)) + [0.4, 0.1]  # walking [m per 0.4 s]
    hist = np.cumsum(np.repeat(step, 8, axis=1), axis=1)
    lead = (np.arange(1, 13) * DT)[None, :, None]
    cv_path = hist[:, -1:, :] + (hist[:, -1:, :] - hist[:, -2:-1, :]) / DT * lead
    fut = cv_path + rng.normal(size=(len(hist), 1, 2)) * 0.05 * lead
    pts = OnlinePoints(hist, fut, np.full(len(hist), 8), np.repeat(np.arange(n_sc), per),
                       np.arange(0, n_sc * per + 1, per), np.arange(n_sc))
    cal = calibrate_full_history_spread(fc, pts, weights=(0.0, 0.5, 1.0), factors=(0.0,), bases=(0.05,),
                                per_speed=(0.0,), target_scenes=n_sc)
    assert [r["recentre_weight"] for r in cal["rows"]] == [0.0, 0.5, 1.0]
    ade = [r["ratio_ade"] for r in cal["rows"]]
    objective = [r["objective"] for r in cal["rows"]]
    assert ade[2] < ade[1] < ade[0] and objective[2] < objective[1] < objective[0]
    assert not cal["adopted"] and not fc.recentre_weight.any()


def test_ties_go_to_the_smaller_sum_of_ratios(monkeypatch: pytest.MonkeyPatch) -> None:
    """Two grid points with the same largest ratio (0.9): the one with the smaller sum of
    ratios (the second) is chosen."""
    import predictor.training.calibrate as calibrate

    ref = _result(1.0, 1.0, 1.0)
    results = iter([ref, _result(0.9, 0.9, 0.8), _result(0.5, 0.9, 0.5)])  # CV first
    monkeypatch.setattr(calibrate, "evaluate_online", lambda *args, **kwargs: next(results))
    fc = Forecaster(_model())
    cal = calibrate_full_history_spread(fc, _points(fc, 0.3), weights=(0.0, 1.0), factors=(1.0,),
                                bases=(0.0,), per_speed=(0.0,), target_scenes=16)
    assert [r["objective"] for r in cal["rows"]] == pytest.approx([0.9, 0.9])
    assert cal["adopted"] and cal["recentre_weight"] == 1.0 and fc.recentre_weight[-1] == 1.0


def test_shipped_files_full_histories() -> None:
    """Zara2's file ends with the full-history-spread step: its 72-point table, adopted, and
    bin 8 set to the table's best point. The other four carry no such table and keep bin 8's
    noise factor as trained (their recentring and velocity noise are the full-history
    selection's: test_full_history_selection)."""
    import json

    import torch

    from predictor.inference import WEIGHTS_DIR

    for split in ("eth", "hotel", "univ", "zara1", "zara2"):
        meta = json.loads(torch.load(WEIGHTS_DIR / f"{split}.pt", map_location="cpu",
                                     weights_only=True)["meta"])
        fc = load_pretrained(split)
        cal = meta.get(FULL_HISTORY_SPREAD_KEY)
        if split != "zara2":
            assert cal is None and fc.observed_noise[-1] == 1.0
            continue
        assert cal["adopted"] and len(cal["rows"]) == 72 and cal["objective"] < 1.0
        best = min(cal["rows"], key=lambda row: (row["objective"], row["ratio_sum"]))
        assert best["objective"] == cal["objective"]
        assert fc.recentre_weight[-1] == best["recentre_weight"] == 0.5
        assert fc.observed_noise[-1] == best["noise"] == 1.0
        np.testing.assert_array_equal(fc.velocity_noise[-1], [best["base"], best["per_speed"]])
        np.testing.assert_array_equal(fc.velocity_noise[-1], [0.15, 0.1])


def test_nothing_beats_the_reference_keeps_the_forecaster() -> None:
    """A grid whose every point loses to constant velocity (a 3 m/s drift spreads the 20
    samples far too thin) leaves the forecaster's settings as they were, objects included, so
    its samples are the same bit for bit."""
    fc = Forecaster(_model(), observed_noise=[2.0] * 7 + [1.0])
    pts = _points(fc, 0.3)
    fc.observed_noise = np.array([2.0] * 7 + [1.0])
    before = fc.predict(pts.histories, 20, 7, observed=pts.observed)
    cal = calibrate_full_history_spread(fc, pts, weights=(0.0,), factors=(1.0,), bases=(3.0,),
                                per_speed=(0.0,), target_scenes=pts.num_scenes)
    assert not cal["adopted"] and cal["objective"] > 1.0
    assert fc.velocity_noise is None and fc.recentre_weight is None
    assert cal["recentre_weight"] == 0.0 and cal["noise"] == 1.0 and cal["velocity_noise"] == [0.0, 0.0]
    np.testing.assert_array_equal(fc.predict(pts.histories, 20, 7, observed=pts.observed), before)


def test_no_counts_read_bin_8() -> None:
    """``observed=None`` treats everyone as a full history: the bin-8 noise factor and drift
    apply, exactly as with counts of 8."""
    fc = Forecaster(_model(), observed_noise=[3.0] * 7 + [0.5],
                    velocity_noise=[[0.2, 0.0]] * 7 + [[0.1, 0.2]])
    hist = np.cumsum(np.random.default_rng(1).normal(scale=0.3, size=(5, 8, 2)), axis=1)
    a = fc.predict(hist, 30, 4)
    b = fc.predict(hist, 30, 4, observed=np.full(5, 8))
    np.testing.assert_array_equal(a, b)
    fc.observed_noise = np.array([3.0] * 7 + [1.0])
    assert not np.array_equal(fc.predict(hist, 30, 4), a)
