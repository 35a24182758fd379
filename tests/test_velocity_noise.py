"""The per-agent velocity noise of :class:`predictor.inference.Forecaster` (``velocity_noise``):
a pure velocity offset per (agent, sample), its scale set by the agent's observed-frame bin
(base [m/s] + a factor x the last observed speed), that leaves the model's own samples and
random streams alone when absent; and its calibration. Also the recentring toward constant
velocity (``recentre_weight``): per bin, the cloud moves by a weight x (the constant-velocity
path - its sample mean), keeping its shape; calibrated jointly with the drift."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from predictor.history import DT
from predictor.inference import Forecaster, load_pretrained
from predictor.model import SocialImplicit, noise_sigmas_for
from predictor.training.calibrate import BIN8_CHOICE_KEYS


def _model() -> SocialImplicit:
    torch.manual_seed(0)
    return SocialImplicit(noise_sigmas_for("eth"), zones="reference").float().eval()


def _histories(n: int = 4) -> np.ndarray:
    rng = np.random.default_rng(5)
    return np.cumsum(rng.normal(scale=0.3, size=(n, 8, 2)), axis=1)


def _drift(base: list[float], per_speed: list[float] | None = None) -> np.ndarray:
    return np.stack([base, per_speed or [0.0] * len(base)], axis=1)


def test_velocity_noise_is_a_velocity_offset_per_agent_and_sample() -> None:
    """With the same seed the model's noise is the same, so the difference of the samples with
    and without drift is offset x lead time: constant in time once divided by the lead, with
    the bin's base + per-speed x speed as its standard deviation, zero where both are 0."""
    m = _model()
    hist = _histories()
    observed = np.array([1, 3, 8, 2])
    speed = np.linalg.norm(hist[:, -1] - hist[:, -2], axis=-1) / DT  # [m/s]
    drift = _drift([0.5, 0.2, 0.3, 0, 0, 0, 0, 0], [0, 0.1, 0.2, 0, 0, 0, 0, 0])  # bin 8: none
    base = Forecaster(m).predict(hist, 4000, 7, observed=observed)
    got = Forecaster(m, velocity_noise=drift).predict(hist, 4000, 7, observed=observed)
    lead = (np.arange(1, 13) * DT)[None, :, None, None]  # [s]
    vel = (got - base) / lead  # (N, 12, S, 2) [m/s]
    np.testing.assert_allclose(vel, np.broadcast_to(vel[:, :1], vel.shape), atol=1e-4)
    want = [0.5, 0.3 + 0.2 * speed[1], 0.0, 0.2 + 0.1 * speed[3]]
    np.testing.assert_allclose(vel[:, 0].std(axis=(1, 2)), want, rtol=0.03)
    assert np.abs(vel[2]).max() == 0.0
    # no observed counts: every agent reads bin 8
    full = Forecaster(m, velocity_noise=_drift([0.0] * 7 + [0.25])).predict(hist, 4000, 7)
    v8 = (full - Forecaster(m).predict(hist, 4000, 7)) / lead
    np.testing.assert_allclose(v8[:, 0].std(axis=(1, 2)), 0.25, rtol=0.03)


def test_no_velocity_noise_leaves_samples_and_streams_alone() -> None:
    """``velocity_noise=None`` draws nothing (a generator passed on is where it was); zero
    scales draw but add nothing to one call's samples."""
    m = _model()
    hist = _histories()
    g1, g2 = np.random.default_rng(3), np.random.default_rng(3)
    a = Forecaster(m).predict(hist, 20, g1)
    b = Forecaster(m, velocity_noise=np.zeros((8, 2))).predict(hist, 20, g2)
    np.testing.assert_array_equal(a, b)
    assert g1.bit_generator.state != g2.bit_generator.state  # the zero drift still drew
    g3 = np.random.default_rng(3)
    Forecaster(m).predict(hist, 20, g3)
    assert g1.bit_generator.state == g3.bit_generator.state


def test_velocity_noise_with_a_torch_generator_and_no_agents() -> None:
    m = _model()
    fc = Forecaster(m, velocity_noise=_drift([0.1] * 8, [0.1] * 8))
    a = fc.predict(_histories(), 6, torch.Generator().manual_seed(1))
    b = fc.predict(_histories(), 6, torch.Generator().manual_seed(1))
    np.testing.assert_array_equal(a, b)
    assert fc.predict(np.zeros((0, 8, 2)), 6, 1).shape == (0, 12, 6, 2)


@pytest.mark.parametrize("bad", [
    [0.1] * 8, [[0.1, 0.0]] * 7, [[0.1, 0.0]] * 7 + [[0.0, -0.1]], [[0.1, float("nan")]] * 8,
])
def test_bad_velocity_noise_is_refused(bad: list) -> None:
    with pytest.raises(ValueError, match="velocity_noise"):
        Forecaster(_model(), velocity_noise=bad)


def test_shipped_weights_carry_their_velocity_noise(tmp_path) -> None:
    """``load_pretrained`` reads ``velocity_noise`` from the weights' meta; files without it
    (older weights, the official checkpoints) get none."""
    import json

    from predictor.inference import WEIGHTS_DIR

    for split in ("eth", "hotel", "univ", "zara1", "zara2"):
        ck = torch.load(WEIGHTS_DIR / f"{split}.pt", map_location="cpu", weights_only=True)
        meta = json.loads(ck["meta"])
        drift = load_pretrained(split).velocity_noise
        assert drift is not None and drift.shape == (8, 2)
        # bin 8 is as trained unless the file carries a full-history table
        # (test_full_history_spread, test_full_history_selection)
        assert BIN8_CHOICE_KEYS & meta.keys() or not drift[-1].any()
        np.testing.assert_array_equal(drift, meta["velocity_noise"])
        del meta["velocity_noise"]
        ck["meta"] = json.dumps(meta)
        torch.save(ck, tmp_path / f"{split}.pt")
        assert load_pretrained(split, path=tmp_path / f"{split}.pt").velocity_noise is None


def test_calibration_picks_the_best_scale_per_bin() -> None:
    """On points whose futures are the model's own zero-drift mean for bins 2..8 and far off
    for bin 1 (a 0.4 m/s drift), the calibration picks 0.4 m/s for bin 1, none for bins 2..7
    (the objective's spread term penalises what the truth does not need); bin 8 stays 0."""
    from predictor.evaluation.online import OnlinePoints
    from predictor.training.calibrate import calibrate_recentre_velocity_noise

    m = _model()
    fc = Forecaster(m)
    rng = np.random.default_rng(0)
    n_sc, per = 24, 8
    hist = np.cumsum(rng.normal(scale=0.3, size=(n_sc * per, 8, 2)), axis=1)
    observed = np.tile(np.arange(1, 9), n_sc)
    fut = fc.predict(hist, 200, 0, observed=observed).mean(2)
    lead = (np.arange(1, 13) * DT)[None, :, None]
    off = rng.normal(size=(len(hist), 1, 2)) * 0.4 * lead  # bin 1: 0.4 m/s of unknown drift
    fut = np.where((observed == 1)[:, None, None], fut + off, fut)
    pts = OnlinePoints(hist, fut.astype(np.float64), observed,
                       np.repeat(np.arange(n_sc), per), np.arange(0, n_sc * per + 1, per),
                       np.arange(n_sc))
    cal = calibrate_recentre_velocity_noise(fc, pts, bases=(0.0, 0.4, 1.5), per_speed=(0.0, 0.5),
                                            weights=None, target_scenes=n_sc)
    d = cal["velocity_noise"]
    assert len(d) == 8 and d[-1] == [0.0, 0.0]
    assert d[:7] == [[0.4, 0.0]] + [[0.0, 0.0]] * 6
    np.testing.assert_array_equal(fc.velocity_noise, d)
    assert [(r["base"], r["per_speed"]) for r in cal["rows"]] == [
        (0.0, 0.0), (0.0, 0.5), (0.4, 0.0), (0.4, 0.5), (1.5, 0.0), (1.5, 0.5)]


def _cv_path(hist: np.ndarray) -> np.ndarray:
    """(N, 12, 2) [m]: the last position plus the last observed velocity x lead time."""
    v = (hist[:, -1] - hist[:, -2]) / DT
    return hist[:, -1, None] + v[:, None] * (np.arange(1, 13) * DT)[None, :, None]


def test_recentring_recentres_the_cloud_and_keeps_its_shape() -> None:
    """Weight 1 puts the sample mean on the constant-velocity path, 0.5 halfway, 0 (and bin 8
    without observed counts) leaves the samples as they are; the deviations from the mean are
    unchanged, and the random stream is the model's alone."""
    m = _model()
    hist = _histories()
    observed = np.array([2, 3, 8, 5])
    anchor = [0.0, 1.0, 0.5, 0.0, 0.25, 0.0, 0.0, 0.0]
    g1, g2 = np.random.default_rng(4), np.random.default_rng(4)
    base = Forecaster(m).predict(hist, 50, g1, observed=observed)
    got = Forecaster(m, recentre_weight=anchor).predict(hist, 50, g2, observed=observed)
    assert g1.bit_generator.state == g2.bit_generator.state
    cv = _cv_path(hist)
    mean_b, mean_g = base.mean(2), got.mean(2)
    for i, w in enumerate([1.0, 0.5, 0.0, 0.25]):
        np.testing.assert_allclose(mean_g[i], mean_b[i] + w * (cv[i] - mean_b[i]), atol=1e-4)
    np.testing.assert_allclose(got - mean_g[:, :, None], base - mean_b[:, :, None], atol=1e-4)
    np.testing.assert_array_equal(got[2], base[2])
    full = Forecaster(m, recentre_weight=anchor).predict(hist, 50, 4)
    np.testing.assert_array_equal(full, Forecaster(m).predict(hist, 50, 4))


def test_recentring_applies_before_the_drift() -> None:
    """With both, the drift is added to the recentred cloud: the difference to the anchor-only
    samples is the drift's offset x lead time, whatever the anchor."""
    m = _model()
    hist = _histories()
    observed = np.array([2, 2, 2, 2])
    drift = np.array([[0.0, 0.0], [0.3, 0.0]] + [[0.0, 0.0]] * 6)
    anchor = [0.0, 1.0] + [0.0] * 6
    a = Forecaster(m, recentre_weight=anchor, velocity_noise=np.zeros((8, 2))).predict(
        hist, 30, 9, observed=observed)
    b = Forecaster(m, recentre_weight=anchor, velocity_noise=drift).predict(
        hist, 30, 9, observed=observed)
    vel = (b - a) / (np.arange(1, 13) * DT)[None, :, None, None]
    np.testing.assert_allclose(vel, np.broadcast_to(vel[:, :1], vel.shape), atol=1e-4)
    assert np.abs(vel).max() > 0


@pytest.mark.parametrize("bad", [[0.5] * 7, [1.5] + [0.0] * 7, [-0.1] + [0.0] * 7,
                                 [float("nan")] * 8])
def test_bad_recentre_weight_is_refused(bad: list) -> None:
    with pytest.raises(ValueError, match="recentre_weight"):
        Forecaster(_model(), recentre_weight=bad)


def test_joint_calibration_picks_the_recentring_the_truth_follows() -> None:
    """Futures on the constant-velocity path for bins 1..4 and on the model's own mean for
    bins 5..8: the joint calibration recentres bins 1..4 fully, leaves 5..7 alone, and keeps
    bin 8 at 0; the drift grid is crossed with every anchor weight."""
    from predictor.evaluation.online import OnlinePoints
    from predictor.training.calibrate import calibrate_recentre_velocity_noise

    fc = Forecaster(_model())
    rng = np.random.default_rng(0)
    n_sc, per = 24, 8
    hist = np.cumsum(rng.normal(scale=0.3, size=(n_sc * per, 8, 2)), axis=1)
    observed = np.tile(np.arange(1, 9), n_sc)
    own = fc.predict(hist, 400, 0, observed=observed).mean(2)
    fut = np.where((observed <= 4)[:, None, None], _cv_path(hist), own)
    pts = OnlinePoints(hist, fut.astype(np.float64), observed,
                       np.repeat(np.arange(n_sc), per), np.arange(0, n_sc * per + 1, per),
                       np.arange(n_sc))
    cal = calibrate_recentre_velocity_noise(fc, pts, bases=(0.0,), per_speed=(0.0,),
                                            weights=(0.0, 1.0), target_scenes=n_sc)
    assert cal["recentre_weight"] == [1.0] * 4 + [0.0] * 4
    np.testing.assert_array_equal(fc.recentre_weight, cal["recentre_weight"])
    assert [r["recentre_weight"] for r in cal["rows"]] == [0.0, 1.0]


def test_shipped_weights_carry_their_recentre_weight(tmp_path) -> None:
    """``load_pretrained`` reads ``recentre_weight`` from the weights' meta (bin 8, the full
    histories of Table 1, at 0 unless a full-history step set it); files without it get
    none."""
    import json

    from predictor.inference import WEIGHTS_DIR, load_pretrained

    for split in ("eth", "hotel", "univ", "zara1", "zara2"):
        ck = torch.load(WEIGHTS_DIR / f"{split}.pt", map_location="cpu", weights_only=True)
        meta = json.loads(ck["meta"])
        anchor = load_pretrained(split).recentre_weight
        assert anchor is not None and anchor.shape == (8,)
        # bin 8 is as trained unless the file carries a full-history table
        assert BIN8_CHOICE_KEYS & meta.keys() or anchor[-1] == 0.0
        np.testing.assert_array_equal(anchor, meta["recentre_weight"])
        del meta["recentre_weight"]
        ck["meta"] = json.dumps(meta)
        torch.save(ck, tmp_path / f"{split}.pt")
        assert load_pretrained(split, path=tmp_path / f"{split}.pt").recentre_weight is None


def test_recentring_kernel_equals_the_numpy_path(monkeypatch) -> None:
    """The numba recentring (``_sampler_kernel.recentre``) gives the numpy path's samples bit
    for bit, for a mix of recentred and untouched agents, with 20 and 1000 samples."""
    import predictor.sampler as sampler

    fc = load_pretrained("zara2")  # every bin recentred, bin 1 by 1.0
    fc.recentre_weight = np.array([1.0, 0.0, 0.5, 0.25, 0.5, 0.75, 0.0, 0.5])
    rng = np.random.default_rng(4)
    hist = np.cumsum(rng.normal(scale=0.3, size=(17, 8, 2)), axis=1)
    observed = rng.integers(1, 9, size=17)
    for samples in (20, 1000):
        monkeypatch.setattr(sampler, "USE_NUMBA", True)
        fast = fc.predict(hist, samples, 3, observed=observed)
        monkeypatch.setattr(sampler, "USE_NUMBA", False)
        slow = fc.predict(hist, samples, 3, observed=observed)
        np.testing.assert_array_equal(fast, slow)


def test_older_weights_files_load_under_the_earlier_key_names(tmp_path) -> None:
    """A weights file whose meta names the corrections ``observed_drift`` / ``observed_anchor``
    (older files, the policy folders' ``forecaster.pt`` copies) gives the same forecaster; a
    file with both names of one correction is refused."""
    import json

    from predictor.inference import WEIGHTS_DIR

    ck = torch.load(WEIGHTS_DIR / "hotel.pt", map_location="cpu", weights_only=True)
    meta = json.loads(ck["meta"])
    old = {k: v for k, v in meta.items() if k not in ("velocity_noise", "recentre_weight")}
    old |= {"observed_drift": meta["velocity_noise"], "observed_anchor": meta["recentre_weight"]}
    torch.save({**ck, "meta": json.dumps(old)}, tmp_path / "old.pt")
    a, b = load_pretrained("hotel"), load_pretrained("hotel", path=tmp_path / "old.pt")
    np.testing.assert_array_equal(a.velocity_noise, b.velocity_noise)
    np.testing.assert_array_equal(a.recentre_weight, b.recentre_weight)
    hist = _histories(6)
    observed = np.array([1, 2, 4, 8, 3, 7])
    np.testing.assert_array_equal(a.predict(hist, 20, 1, observed=observed),
                                  b.predict(hist, 20, 1, observed=observed))
    torch.save({**ck, "meta": json.dumps(old | {"velocity_noise": meta["velocity_noise"]})},
               tmp_path / "both.pt")
    with pytest.raises(ValueError, match="both"):
        load_pretrained("hotel", path=tmp_path / "both.pt")
