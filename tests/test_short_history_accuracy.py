"""The short-history-accuracy step (:mod:`predictor.training.calibrate`): one recentring and
velocity noise for the agents seen 2..7 frames, chosen for the largest best-of-20 ratio to
constant velocity; its objective, the choice on a case with a known answer, the adoption rule
(better than the file's own settings, a met AMD target kept) and that a rejected candidate
leaves the forecaster as it was."""

from __future__ import annotations

import math

import numpy as np
import pytest

from predictor.evaluation.online import OnlinePoints
from predictor.history import DT
from predictor.inference import Forecaster, load_pretrained
from predictor.training.calibrate import (
    BIN8_CHOICE_KEYS,
    SHORT_BINS,
    SHORT_HISTORY_ACCURACY_KEY,
    calibrate_short_history_accuracy,
    short_worst_ratio,
)


def _result(ratio: dict[str, tuple[float, float]] | None = None, amd: float = 1.0) -> dict:
    """An online result whose bins 2..7 have ADE/FDE 1/1 unless given in ``ratio``."""
    ratio = ratio or {}
    out = {b: {"ade": ratio.get(b, (1.0, 1.0))[0], "fde": ratio.get(b, (1.0, 1.0))[1]}
           for b in SHORT_BINS}
    out["all"] = {"ade": 1.0, "fde": 1.0, "amd": amd}
    return out


def test_objective_is_the_largest_short_bin_ratio() -> None:
    ref = _result({"3": (0.5, 2.0)})
    worst, total = short_worst_ratio(_result({"3": (0.6, 1.0), "7": (0.9, 0.95)}), ref)
    assert worst == pytest.approx(1.2)  # bin 3's ADE, 0.6 / 0.5
    assert total == pytest.approx(5 * 2 + 1.2 + 0.5 + 0.9 + 0.95 - 2)
    assert math.isinf(short_worst_ratio(_result({"2": (float("nan"), 1.0)}), ref)[0])
    # bins 1 and 8 are not part of it
    res = _result()
    res["8"] = {"ade": 9.0, "fde": 9.0}
    assert short_worst_ratio(res, _result())[0] == pytest.approx(1.0)


def _straight_walkers(n_sc: int = 24, per: int = 6, scatter: float = 0.05) -> OnlinePoints:
    """Points seen 2..7 frames (in turn) walking straight lines; their futures follow the
    constant-velocity path plus a velocity offset of ``scatter`` [m/s] standard deviation."""
    rng = np.random.default_rng(5)
    n = n_sc * per
    step = rng.normal(scale=0.2, size=(n, 1, 2)) + [0.4, 0.1]  # [m per 0.4 s]
    hist = np.cumsum(np.repeat(step, 8, axis=1), axis=1)
    lead = (np.arange(1, 13) * DT)[None, :, None]
    cv_path = hist[:, -1:, :] + (hist[:, -1:, :] - hist[:, -2:-1, :]) / DT * lead
    fut = cv_path + rng.normal(size=(n, 1, 2)) * scatter * lead
    observed = 2 + np.arange(n) % 6
    return OnlinePoints(hist, fut, observed, np.repeat(np.arange(n_sc), per),
                        np.arange(0, n + 1, per), np.arange(n_sc))


def _forecaster() -> Forecaster:
    """The shipped ETH model with noise-free short histories (its cloud: the model's path plus
    the velocity noise), bin 1 and bin 8 set to values the calibration must not touch."""
    return Forecaster(load_pretrained("eth").model, observed_noise=[1.0] + [0.0] * 6 + [1.0],
                      recentre_weight=[0.3] + [0.0] * 7,
                      velocity_noise=[[0.2, 0.0]] + [[0.0, 0.0]] * 7)


def test_calibration_recentres_on_the_path_the_truth_follows() -> None:
    """The truth follows the constant-velocity path with 0.05 m/s of scatter: with that noise,
    recentring weight 1 scores best, is better than the forecaster's own (weight 0, no velocity noise)
    and is adopted for bins 2..7 only."""
    fc = _forecaster()
    pts = _straight_walkers()
    cal = calibrate_short_history_accuracy(fc, pts, weights=(0.0, 0.5, 1.0), bases=(0.05,),
                                   per_speed=(0.0,), draws=2)
    objective = [r["objective"] for r in cal["rows"]]
    assert [r["recentre_weight"] for r in cal["rows"]] == [0.0, 0.5, 1.0]
    assert objective[2] < objective[1] < objective[0] and objective[2] < 1.0
    assert cal["objective"] == objective[2] < cal["objective_before"]
    assert cal["adopted"] and cal["recentre_weight"] == 1.0 and cal["velocity_noise"] == [0.05, 0.0]
    np.testing.assert_array_equal(fc.recentre_weight, [0.3] + [1.0] * 6 + [0.0])
    np.testing.assert_array_equal(fc.velocity_noise, [[0.2, 0.0]] + [[0.05, 0.0]] * 6 + [[0.0, 0.0]])


def _scripted(monkeypatch: pytest.MonkeyPatch, results: list[dict]) -> None:
    import predictor.training.calibrate as calibrate

    it = iter(results)
    monkeypatch.setattr(calibrate, "evaluate_online", lambda *args, **kwargs: next(it))


@pytest.mark.parametrize(("candidate_amd", "adopted"), [(1.1, False), (0.95, True)])
def test_a_met_amd_target_must_stay_met(monkeypatch: pytest.MonkeyPatch, candidate_amd: float,
                                        adopted: bool) -> None:
    """The forecaster's own pooled val AMD (0.9) is below constant velocity's (1.0): a candidate
    more accurate than it is adopted only if its AMD stays below 1.0 as well."""
    # CV, the own settings, one grid point; then the AMD check: CV, own, candidate
    _scripted(monkeypatch, [_result(), _result({"2": (0.97, 0.97)}), _result({"2": (0.95, 0.9)}),
                            _result(amd=1.0), _result(amd=0.9), _result(amd=candidate_amd)])
    fc = _forecaster()
    entry = (fc.recentre_weight, fc.velocity_noise)
    cal = calibrate_short_history_accuracy(fc, _straight_walkers(), weights=(1.0,), bases=(0.1,),
                                   per_speed=(0.0,))
    assert cal["amd"] == pytest.approx({"cv": 1.0, "entry": 0.9, "candidate": candidate_amd})
    assert cal["adopted"] is adopted
    if adopted:
        assert cal["recentre_weight"] == 1.0 and fc.recentre_weight[1] == 1.0
    else:  # left as it was, objects included
        assert fc.recentre_weight is entry[0] and fc.velocity_noise is entry[1]
        assert cal["recentre_weight"] == 0.0 and cal["velocity_noise"] == [0.0, 0.0]


def test_nothing_better_than_the_own_settings_keeps_the_forecaster(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Every grid point is less accurate than the forecaster's own settings: nothing is
    adopted, no AMD is computed, and the settings are the same objects as before."""
    _scripted(monkeypatch, [_result(), _result({"4": (0.9, 0.92)}), _result({"4": (0.93, 0.9)}),
                            _result({"5": (0.95, 0.99)})])
    fc = _forecaster()
    entry = (fc.recentre_weight, fc.velocity_noise)
    cal = calibrate_short_history_accuracy(fc, _straight_walkers(), weights=(0.5, 1.0), bases=(0.1,),
                                   per_speed=(0.0,))
    assert not cal["adopted"] and cal["amd"] == {}
    assert cal["objective_before"] == pytest.approx(1.0)  # bins 2, 3, 5-7 are 1/1
    assert fc.recentre_weight is entry[0] and fc.velocity_noise is entry[1]


def test_shipped_files_carry_their_short_history_choice() -> None:
    """Every shipped file holds its short-history-accuracy table; where it was adopted, bins
    2..7 share the chosen recentring and velocity noise, and bin 8 is as trained unless a
    full-history step set it."""
    import json

    import torch

    from predictor.inference import WEIGHTS_DIR

    adopted = {}
    for split in ("eth", "hotel", "univ", "zara1", "zara2"):
        meta = json.loads(torch.load(WEIGHTS_DIR / f"{split}.pt", map_location="cpu",
                                     weights_only=True)["meta"])
        cal = meta[SHORT_HISTORY_ACCURACY_KEY]
        assert len(cal["rows"]) == 100 and cal["draws"] == 10
        adopted[split] = cal["adopted"]
        fc = load_pretrained(split)
        if not BIN8_CHOICE_KEYS & meta.keys():  # else a full-history step set bin 8
            assert fc.recentre_weight[-1] == 0.0 and not fc.velocity_noise[-1].any()
        if cal["adopted"]:
            assert cal["objective"] < cal["objective_before"]
            assert len(set(fc.recentre_weight[1:7])) == 1
            assert len({tuple(d) for d in fc.velocity_noise[1:7]}) == 1
    assert adopted == {"eth": False, "hotel": True, "univ": True, "zara1": True, "zara2": True}
