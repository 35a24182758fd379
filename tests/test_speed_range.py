"""The speed range of :class:`predictor.inference.Forecaster` (``speed_ref``): agents faster
than it are forecast on their history slowed down to it, with the displacements scaled back;
slower agents and forecasters without a reference are untouched; the reference is a quantile of
the online val speeds (:mod:`predictor.training.calibrate`, ``speed-range``). The crowd speed
(``crowd_speed_ref``): agents seen once are scaled to the speed of their crowd when it walks
faster than the val median."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from predictor.evaluation.online import OnlinePoints, load_points
from predictor.history import DT
from predictor.inference import Forecaster, load_pretrained
from predictor.training.calibrate import (
    CROWD_SPEED_QUANTILE,
    SPEED_REF_QUANTILE,
    last_speeds,
    speed_reference,
)

SPLITS = ("eth", "hotel", "univ", "zara1", "zara2")


def _forecaster(speed_ref: float | None, crowd_speed_ref: float | None = None) -> Forecaster:
    """The shipped ETH model with a velocity noise and a recentring in every bin (so the test covers the
    whole forecast, not the model alone)."""
    model = load_pretrained("eth").model
    return Forecaster(model, velocity_noise=[[0.1, 0.1]] * 8, recentre_weight=[0.5] * 8,
                      speed_ref=speed_ref, crowd_speed_ref=crowd_speed_ref)


def _walk(speeds: list[float]) -> np.ndarray:
    """Straight histories (N, 8, 2) [m] at ``speeds`` [m/s], in different directions."""
    out = []
    for i, v in enumerate(speeds):
        heading = np.array([np.cos(i), np.sin(i)])
        out.append(np.array([3.0 * i, -2.0]) + np.arange(-7, 1)[:, None] * v * DT * heading)
    return np.array(out)


def test_fast_agents_are_forecast_slowed_down_and_scaled_back() -> None:
    """With ``speed_ref`` = 1.5 m/s an agent at 3 m/s gets c = 2: its forecast equals the one
    (without a reference) of the same scene with its history slowed to 1.5 m/s, displacements
    from its current position x 2; the others' forecasts are those of that scene."""
    hist = _walk([0.8, 3.0, 1.2])
    observed = np.array([8, 5, 3])
    slowed = hist.copy()
    slowed[1] = hist[1, -1] + (hist[1] - hist[1, -1]) / 2.0
    got = _forecaster(1.5).predict(hist, 30, 7, observed=observed)
    ref = _forecaster(None).predict(slowed, 30, 7, observed=observed)
    plain = _forecaster(None).predict(hist, 30, 7, observed=observed)
    assert np.abs(got[1] - plain[1]).max() > 0.05  # the fast agent's forecast did move
    origin = hist[1, -1]
    np.testing.assert_allclose(got[1], origin + 2.0 * (ref[1] - origin), atol=1e-4)
    np.testing.assert_allclose(got[[0, 2]], ref[[0, 2]], atol=1e-5)


def test_no_reference_or_a_high_one_changes_nothing() -> None:
    """``speed_ref=None`` and a reference above every agent's speed give the samples of the
    forecaster without one, bit for bit (same draws)."""
    hist = _walk([0.5, 1.9, 1.0])
    plain = _forecaster(None).predict(hist, 20, 3, observed=np.array([8, 2, 6]))
    high = _forecaster(2.0).predict(hist, 20, 3, observed=np.array([8, 2, 6]))
    np.testing.assert_array_equal(plain, high)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_speed_reference_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="speed_ref"):
        _forecaster(bad)
    with pytest.raises(ValueError, match="crowd_speed_ref"):
        _forecaster(None, bad)


def test_agents_seen_once_are_scaled_to_their_crowd_speed() -> None:
    """Crowd (agents seen >= 2 frames) at 2, 3 and 4 m/s, median 3, with ``crowd_speed_ref`` =
    1.5 m/s: c = 2. The two one-frame agents' displacements from their current positions are
    doubled; everyone else's samples are those without the reference, bit for bit (no draw)."""
    hist = _walk([2.0, 0.0, 3.0, 4.0, 0.0])
    hist[[1, 4]] = hist[[1, 4], -1:]  # seen once: standing padding
    observed = np.array([6, 1, 8, 3, 1])
    plain = _forecaster(None).predict(hist, 25, 11, observed=observed)
    got = _forecaster(None, 1.5).predict(hist, 25, 11, observed=observed)
    np.testing.assert_array_equal(got[[0, 2, 3]], plain[[0, 2, 3]])
    for i in (1, 4):
        origin = hist[i, -1]
        np.testing.assert_allclose(got[i], origin + 2.0 * (plain[i] - origin), atol=1e-5)
    assert np.abs(got[1] - plain[1]).max() > 0.05
    # a crowd slower than the reference, no crowd, or no counts: nothing changes
    slow = _forecaster(None, 3.5).predict(hist, 25, 11, observed=observed)
    np.testing.assert_array_equal(slow, plain)
    alone = hist[[1, 4]]
    np.testing.assert_array_equal(_forecaster(None, 0.1).predict(alone, 25, 11, observed=np.array([1, 1])),
                                  _forecaster(None).predict(alone, 25, 11, observed=np.array([1, 1])))
    np.testing.assert_array_equal(_forecaster(None, 0.1).predict(hist, 25, 11),
                                  _forecaster(None).predict(hist, 25, 11))


def _points(speeds: list[float], observed: list[int]) -> OnlinePoints:
    h = _walk(speeds)
    n = len(speeds)
    return OnlinePoints(histories=h, futures=np.zeros((n, 12, 2)), observed=np.array(observed),
                        scene=np.zeros(n, dtype=np.int64), starts=np.array([0, n]),
                        step=np.array([0]))


def test_reference_is_the_quantile_of_the_known_speeds() -> None:
    """One-frame points (speed unknown) are left out; the rest's speeds are recovered and the
    reference is their quantile."""
    pts = _points([0.5, 1.0, 1.5, 2.0, 9.0], [8, 2, 5, 7, 1])
    np.testing.assert_allclose(np.sort(last_speeds(pts)), [0.5, 1.0, 1.5, 2.0])
    assert speed_reference(pts, 1.0) == pytest.approx(2.0)
    assert speed_reference(pts, 0.5) == pytest.approx(1.25)
    with pytest.raises(ValueError, match="two frames"):
        speed_reference(_points([1.0], [1]))
    with pytest.raises(ValueError, match="quantile"):
        speed_reference(pts, 0.0)


def test_shipped_weights_carry_the_val_speed_references() -> None:
    """Each shipped file's ``speed_ref`` is the :data:`SPEED_REF_QUANTILE` quantile of its
    split's online val speeds, its ``crowd_speed_ref`` the :data:`CROWD_SPEED_QUANTILE` one, and
    the forecaster loads both."""
    from predictor.inference import WEIGHTS_DIR

    for split in SPLITS:
        ck = torch.load(WEIGHTS_DIR / f"{split}.pt", map_location="cpu", weights_only=True)
        meta = json.loads(ck["meta"])
        assert meta["speed_ref_calibration"]["quantile"] == SPEED_REF_QUANTILE
        expected = speed_reference(load_points(split, "val"))
        assert meta["speed_ref"] == pytest.approx(expected, rel=1e-12)
        assert load_pretrained(split).speed_ref == pytest.approx(expected, rel=1e-12)
        assert meta["crowd_speed_ref_calibration"]["quantile"] == CROWD_SPEED_QUANTILE
        crowd = speed_reference(load_points(split, "val"), CROWD_SPEED_QUANTILE)
        assert meta["crowd_speed_ref"] == pytest.approx(crowd, rel=1e-12)
        assert load_pretrained(split).crowd_speed_ref == pytest.approx(crowd, rel=1e-12)


def test_the_calibration_command_sets_a_step_and_records_it(tmp_path) -> None:
    """``python -m predictor.training.calibrate --steps speed-range`` on a file whose meta uses
    the earlier key names: the step's value and table are stored, its name is appended to the
    recipe, the corrections are rewritten under their current names and the forecasts are
    unchanged; an unknown step is refused by name."""
    from predictor.inference import WEIGHTS_DIR
    from predictor.training.calibrate import main

    ck = torch.load(WEIGHTS_DIR / "hotel.pt", map_location="cpu", weights_only=True)
    meta = json.loads(ck["meta"])
    old = {k: v for k, v in meta.items() if k not in ("velocity_noise", "speed_ref")}
    old["observed_drift"] = old.pop("velocity_noise", meta["velocity_noise"])
    old["recipe"] = {"steps": ["train"]}
    path = tmp_path / "hotel.pt"
    torch.save({**ck, "meta": json.dumps(old)}, path)
    main(["--split", "hotel", str(path), "--steps", "speed-range"])
    new = json.loads(torch.load(path, map_location="cpu", weights_only=True)["meta"])
    assert new["speed_ref"] == meta["speed_ref"] and new["recipe"] == {"steps": ["train", "speed-range"]}
    assert "observed_drift" not in new and new["velocity_noise"] == meta["velocity_noise"]
    hist = _walk([0.5, 1.0, 3.0])
    np.testing.assert_array_equal(load_pretrained("hotel", path=path).predict(hist, 20, 2),
                                  load_pretrained("hotel").predict(hist, 20, 2))
    with pytest.raises(SystemExit, match="no-such-step"):
        main(["--split", "hotel", str(path), "--steps", "no-such-step"])
