"""The padding rule, the online protocol's windowing/binning/aggregation and the truncation
augmentation, on small synthetic inputs with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from crowdenv.data import Recording
from crowdenv.sim.replay import PedestrianReplay
from predictor.constant_velocity import ConstantVelocityPredictor
from predictor.evaluation.budget import SampleBudget
from predictor.evaluation.online import (
    BINS,
    PointMetrics,
    aggregate,
    best_of_n,
    compare_bins,
    concat_points,
    evaluate_online,
    points_of_recording,
    sample_scenes,
)
from predictor.history import extrapolate_back, pad_history, truncate_histories
from predictor.training.data import aug_truncate

NO_DIST = SampleBudget(dist_samples=0)  # best-of-20 ADE/FDE only


def test_pad_history_known_answer() -> None:
    out = pad_history(np.array([[0.0, 0.0], [1.0, 0.5]]), 4)
    np.testing.assert_allclose(out, [[-2.0, -1.0], [-1.0, -0.5], [0.0, 0.0], [1.0, 0.5]])
    single = pad_history(np.array([[3.0, 4.0]]), 3)
    np.testing.assert_allclose(single, [[3.0, 4.0]] * 3)  # one frame: standing
    full = np.arange(16.0).reshape(8, 2)
    np.testing.assert_allclose(pad_history(full), full)
    with pytest.raises(ValueError, match="track"):
        pad_history(np.zeros((9, 2)))
    with pytest.raises(ValueError, match="track"):
        pad_history(np.zeros((0, 2)))
    with pytest.raises(ValueError, match="first"):
        extrapolate_back(np.zeros((1, 4, 2)), np.array([4]))


def test_replay_uses_the_padding_rule() -> None:
    steps = np.array([0, 1, 2, 1, 2])
    ids = np.array([0, 0, 0, 1, 1])
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [5.0, 5.0], [5.5, 6.0]])
    rp = PedestrianReplay.from_recording(Recording("t", steps, ids, xy))
    hist, valid = rp.history(np.array([0, 1]), 2, 5, pad="extrapolate")
    np.testing.assert_allclose(hist[0], pad_history(xy[:3], 5))
    np.testing.assert_allclose(hist[1], pad_history(xy[3:], 5))
    assert valid.sum(1).tolist() == [3, 2]


def _walkers() -> tuple[Recording, float]:
    """A: steps 0..20, B: 5..18, C: 10..30; all walk +x at 0.5 m per step."""
    v = 0.5
    rows = []
    for pid, (a, b, y) in enumerate([(0, 20, 0.0), (5, 18, 3.0), (10, 30, 6.0)]):
        for k in range(a, b + 1):
            rows.append((k, pid, v * (k - a), y))
    r = np.array(rows)
    order = np.lexsort((r[:, 1], r[:, 0]))
    r = r[order]
    return Recording("walk", r[:, 0].astype(np.int64), r[:, 1].astype(np.int64), r[:, 2:]), v


def test_online_points_windowing_and_bins() -> None:
    rec, v = _walkers()
    pts = points_of_recording(rec)
    # A: k = 0..8 (observed 1..8, 8 twice), B: k = 5, 6 (observed 1, 2), C: k = 10..18 (1..8, 8 x2)
    assert len(pts) == 9 + 2 + 9
    assert pts.counts() == {1: 3, 2: 3, 3: 2, 4: 2, 5: 2, 6: 2, 7: 2, 8: 4}
    assert pts.step.tolist() == [0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11, 12, 13, 14, 15, 16, 17, 18]
    assert np.diff(pts.starts).tolist() == [1] * 5 + [2, 2] + [1, 1] + [1] * 9
    # B at step 6: two frames observed, continued backwards at 0.5 m/step
    i = pts.starts[6] + 1
    assert pts.observed[i] == 2
    np.testing.assert_allclose(pts.histories[i, :, 0], v * np.arange(-6, 2))
    np.testing.assert_allclose(pts.futures[i, :, 0], v * np.arange(2, 14))
    both = concat_points([pts, pts])
    assert len(both) == 40 and both.num_scenes == 36 and both.starts[-1] == 40


def _cv_sampler(noise_std: float):
    """Constant velocity with ``noise_std`` [m/s] as an online-protocol sample function (its
    ``predict`` takes, and ignores, the observed counts)."""
    return ConstantVelocityPredictor(noise_std=noise_std).predict


def test_online_metrics_known_answer_and_cv_beats_standing() -> None:
    rec, v = _walkers()
    pts = points_of_recording(rec)
    cv = _cv_sampler(0.0)

    def stand(h: np.ndarray, s: int, rng: np.random.Generator, obs: np.ndarray) -> np.ndarray:
        return np.repeat(h[:, -1][:, None, None, :], 12, 1).repeat(s, 2)

    r_cv = evaluate_online(pts, cv, NO_DIST)
    r_st = evaluate_online(pts, stand, NO_DIST)
    t = np.arange(1, 13)
    for b in map(str, range(2, 9)):
        assert r_cv[b]["ade"] == pytest.approx(0.0, abs=1e-6)
        assert r_st[b]["ade"] == pytest.approx(v * t.mean())
        assert r_st[b]["fde"] == pytest.approx(v * 12)
    # one observed frame: CV has no velocity and stands still
    assert r_cv["1"]["ade"] == pytest.approx(v * t.mean())
    assert r_cv["all"]["count"] == 20
    assert r_cv["all"]["ade"] == pytest.approx(3 * v * t.mean() / 20)
    # with noise the distribution metrics are finite and AMV is the noise's spread
    noisy = evaluate_online(pts, _cv_sampler(0.3), SampleBudget(dist_samples=200), max_components=1)
    assert np.isfinite(noisy["all"]["amd"]) and np.isfinite(noisy["all"]["kde"])
    amv_expected = (0.3 * 0.4) ** 2 * np.mean(t**2)  # scene-averaged covariance of x_t
    assert noisy["8"]["amv"] == pytest.approx(amv_expected, rel=0.25)


def test_repeated_best_of_n_draws_known_answer() -> None:
    rec, _ = _walkers()
    pts = points_of_recording(rec)
    noisy = _cv_sampler(0.3)

    one = evaluate_online(pts, noisy, SampleBudget(dist_samples=0, seed=3))
    two = evaluate_online(pts, noisy, SampleBudget(dist_samples=0, seed=3), bon_draws=2)
    # the draws come one after the other from one generator: the first is the one-draw result
    rng = np.random.default_rng(3)
    d1 = best_of_n(pts.futures, sample_scenes(pts, noisy, 20, rng))
    d2 = best_of_n(pts.futures, sample_scenes(pts, noisy, 20, rng))
    assert one["all"]["fde"] == pytest.approx(d1[1].mean())
    assert two["all"]["ade"] == pytest.approx((d1[0].mean() + d2[0].mean()) / 2)
    assert two["all"]["fde"] == pytest.approx((d1[1].mean() + d2[1].mean()) / 2)
    # standard error of the mean over two draws: |m1 - m2| / 2
    assert two["all"]["fde_se"] == pytest.approx(abs(d1[1].mean() - d2[1].mean()) / 2)
    assert np.isnan(one["all"]["ade_se"]) and one["all"]["ade"] == pytest.approx(d1[0].mean())
    sel = pts.observed == 8
    assert two["8"]["ade_se"] == pytest.approx(abs(d1[0][sel].mean() - d2[0][sel].mean()) / 2)
    # a noise-free forecaster: every draw is the same, no error
    still = evaluate_online(pts, _cv_sampler(0.0), NO_DIST, bon_draws=3)
    assert still["all"]["ade_se"] == 0.0
    with pytest.raises(ValueError, match="bon_draws"):
        evaluate_online(pts, noisy, NO_DIST, bon_draws=0)
    with pytest.raises(ValueError, match="bon_samples"):
        SampleBudget(bon_samples=0)
    with pytest.raises(ValueError, match="dist_samples"):
        SampleBudget(dist_samples=-1)


def test_compare_bins_known_answer() -> None:
    ours = {"2": {"ade": 0.30, "fde": 0.50, "ade_se": 0.003, "fde_se": 0.004}}
    ref = {"2": {"ade": 0.32, "fde": 0.49, "ade_se": 0.004, "fde_se": 0.003}}
    r = compare_bins(ours, ref, bins=("2",))["2"]
    assert r["d_ade"] == pytest.approx(-0.02) and r["d_fde"] == pytest.approx(0.01)
    assert r["d_ade_se"] == pytest.approx(0.005) and r["d_fde_se"] == pytest.approx(0.005)
    assert r["z_ade"] == pytest.approx(-4.0) and r["z_fde"] == pytest.approx(2.0)
    bare = compare_bins({"2": {"ade": 0.3, "fde": 0.5}}, {"2": {"ade": 0.3, "fde": 0.4}}, bins=("2",))
    assert np.isnan(bare["2"]["z_fde"]) and bare["2"]["d_fde"] == pytest.approx(0.1)


def test_aggregate_per_scene_known_answer() -> None:
    md = np.array([[1.0, 1.0], [3.0, 3.0], [10.0, 10.0]])  # (A=3, T=2)
    cov = np.zeros((3, 2, 2, 2))
    cov[0, :] = np.diag([1.0, 0.0])
    cov[1, :] = np.diag([0.0, 3.0])
    cov[2, :] = np.diag([4.0, 4.0])
    pm = PointMetrics(np.array([1.0, 2.0, 3.0]), np.array([2.0, 4.0, 6.0]), md, cov,
                      np.full((3, 2), 2.0))
    scene = np.array([0, 0, 1])
    r = aggregate(pm, scene, np.ones(3, dtype=bool))
    assert r["count"] == 3 and r["scenes"] == 2
    assert r["ade"] == pytest.approx(2.0) and r["fde"] == pytest.approx(4.0)
    assert r["amd"] == pytest.approx(0.5 * (2.0 + 10.0))  # per scene, then over scenes
    assert r["amv"] == pytest.approx(0.5 * (1.5 + 4.0))  # eig of scene-mean covariance
    assert r["kde"] == pytest.approx(2.0)
    sub = aggregate(pm, scene, np.array([True, False, False]))
    assert sub["amd"] == pytest.approx(1.0) and sub["amv"] == pytest.approx(1.0)


def test_truncation_augmentation() -> None:
    rng = np.random.default_rng(0)
    traj = np.cumsum(rng.normal(size=(6, 20, 2)), axis=1)
    np.testing.assert_array_equal(aug_truncate(traj, rng, 0.0), traj)
    out = aug_truncate(traj, rng, 1.0)
    assert out.shape == traj.shape
    np.testing.assert_array_equal(out[:, 7:], traj[:, 7:])  # current position and future kept
    changed = (out[:, :8] != traj[:, :8]).any(axis=(1, 2))
    assert changed.all()  # every agent cut to 1..7 frames
    cut = truncate_histories(traj[:, :8], np.array([1, 2, 3, 4, 7, 8]))
    np.testing.assert_allclose(cut[0], np.repeat(traj[0, 7:8], 8, 0))
    np.testing.assert_allclose(cut[1, :6] - cut[1, 1:7], np.repeat(
        (traj[1, 6] - traj[1, 7])[None], 6, 0))
    np.testing.assert_allclose(cut[5], traj[5, :8])
    with pytest.raises(ValueError, match="probability"):
        aug_truncate(traj, rng, 1.5)


def test_speed_up_augmentation_scales_every_displacement_by_one_factor(tmp_path) -> None:
    """``--speed-up`` uses ``aug_speed(traj, rng, 1, max)``: one factor in [1, max] for the whole
    scene, every agent's path stretched from its first position; bad settings are refused."""
    from predictor.training.data import aug_speed
    from predictor.training.train import TrainConfig, train

    rng = np.random.default_rng(3)
    traj = np.cumsum(rng.normal(size=(5, 20, 2)), axis=1)
    out = aug_speed(traj, rng, 1.0, 2.5)
    ratio = (out - out[:, :1])[:, 1:] / (traj - traj[:, :1])[:, 1:]
    f = ratio.flat[0]
    assert 1.0 <= f <= 2.5
    np.testing.assert_allclose(ratio, f)
    np.testing.assert_array_equal(out[:, 0], traj[:, 0])
    for bad in ({"speed_up": 1.5}, {"speed_up": 0.5, "speed_up_max": 0.8}):
        with pytest.raises(ValueError, match="speed_up"):
            train(TrainConfig(**bad), tmp_path)


def test_every_nth_scene() -> None:
    rec, _ = _walkers()
    pts = points_of_recording(rec)
    sub = pts.every_nth_scene(2)
    assert sub.num_scenes == 9 and sub.step.tolist() == pts.step[::2].tolist()
    assert len(sub) == int(np.diff(pts.starts)[::2].sum())
    np.testing.assert_array_equal(sub.histories[sub.starts[3]], pts.histories[pts.starts[6]])


def _random_model(zones: str = "reference"):
    import torch

    from predictor.model import SocialImplicit

    torch.manual_seed(0)
    m = SocialImplicit(zones=zones)  # type: ignore[arg-type]
    with torch.no_grad():
        for c in m.implicit_cells:
            c.noise_w.fill_(0.3)
            c.global_w.fill_(0.6)
            c.local_w.fill_(-0.4)
    return m.float().eval()


@pytest.mark.parametrize("zones", ["reference", "paper"])
def test_per_agent_noise_factor_matches_the_model(zones: str) -> None:
    """Sampler with per-agent noise factors == the torch model fed the scaled noise by hand."""
    import torch

    from predictor.inference import Forecaster, standard_normal_noise

    m = _random_model(zones)
    rng = np.random.default_rng(3)
    hist = np.cumsum(rng.normal(scale=0.3, size=(5, 8, 2)), axis=1)
    observed = np.array([1, 3, 8, 2, 8])
    factors = np.array([4.0, 2.0, 0.5, 1.5, 3.0, 1.0, 1.0, 1.0])
    fc = Forecaster(m, observed_noise=factors)
    got = fc.predict(hist, 4, 11, observed=observed)  # (N, 12, S, 2)
    eps = standard_normal_noise(11, 4)
    rel = np.zeros_like(hist)
    rel[:, 1:] = hist[:, 1:] - hist[:, :-1]
    f_agent = factors[observed - 1]
    zone = __import__("predictor.model", fromlist=["zone_of"]).zone_of(
        torch.from_numpy(rel[None]).float(), m.zones)[0]
    sig = m.noise_scales().detach().numpy()[zone.numpy()]
    for k in range(4):
        x = rel + (f_agent * sig)[:, None, None] * eps[k][None, None, :]
        with torch.no_grad():
            out = m(torch.from_numpy(x[None]).float(), None, noise=torch.zeros(1, 1, 2),
                    zone=zone[None])[0, 0].numpy()  # (N, 12, 2) displacements
        np.testing.assert_allclose(got[:, :, k], np.cumsum(out, 1) + hist[:, -1:], atol=2e-5)
    # factors of 1 (or no observed counts) are the model as trained
    np.testing.assert_array_equal(Forecaster(m).predict(hist, 4, 11),
                                  Forecaster(m).predict(hist, 4, 11, observed=observed))
    with pytest.raises(ValueError, match="observed"):
        fc.predict(hist, 4, 11, observed=np.zeros(5, dtype=int))


def test_noise_factor_scales_our_input_noise_factors_only() -> None:
    """``--noise-factor`` multiplies every observed-frame factor of our weights (the spread
    knob of the online protocol) and is refused where it would not apply."""
    import argparse

    from predictor.evaluate import main
    from predictor.evaluation.online_report import _sampler
    from predictor.inference import load_pretrained

    shipped = load_pretrained("hotel").observed_noise
    a = argparse.Namespace(weights=None, noise_factor=1.5, cv_noise=0.3, full_velocity_noise=None,
                           full_noise=None)
    np.testing.assert_allclose(_sampler("ours", "hotel", a).__self__.observed_noise, 1.5 * shipped)
    with pytest.raises(SystemExit, match="online only"):
        main(["--split", "hotel", "--noise-factor", "2"])
    with pytest.raises(SystemExit, match="> 0"):
        main(["--split", "hotel", "--protocol", "online", "--noise-factor", "0"])


def test_full_velocity_noise_sets_the_full_history_row_only() -> None:
    """``--full-velocity-noise BASE PER_SPEED`` (also spelt ``--full-drift``) gives bin 8 (full
    histories) that velocity noise and keeps the shipped one of bins 1..7; it is refused outside
    the online protocol and for negative scales."""
    import argparse

    from predictor.evaluate import main
    from predictor.evaluation.online_report import _sampler
    from predictor.inference import load_pretrained

    shipped = load_pretrained("zara1").velocity_noise
    np.testing.assert_allclose(shipped[-1], [0.0, 0.05])  # Zara1's full-history selection
    a = argparse.Namespace(weights=None, noise_factor=1.0, cv_noise=0.3,
                           full_velocity_noise=[0.2, 0.1], full_noise=None)
    drift = _sampler("ours", "zara1", a).__self__.velocity_noise
    np.testing.assert_allclose(drift[:-1], shipped[:-1])
    np.testing.assert_allclose(drift[-1], [0.2, 0.1])
    with pytest.raises(SystemExit, match="--full-velocity-noise"):
        main(["--split", "zara2", "--full-drift", "0.2", "0"])
    with pytest.raises(SystemExit, match="--full-velocity-noise"):
        main(["--split", "zara2", "--protocol", "online", "--full-velocity-noise", "-0.1", "0"])


def test_full_noise_sets_the_full_history_factor_only() -> None:
    """``--full-noise F`` sets bin 8's input-noise factor and keeps bins 1..7 as shipped; refused
    outside the online protocol and below 0."""
    import argparse

    from predictor.evaluate import main
    from predictor.evaluation.online_report import _sampler
    from predictor.inference import load_pretrained

    shipped = load_pretrained("zara2")
    assert shipped.observed_noise[-1] == 1.0  # the shipped files keep full histories as trained
    a = argparse.Namespace(weights=None, noise_factor=1.0, cv_noise=0.3, full_velocity_noise=[0.15, 0.2],
                           full_noise=0.5)
    fc = _sampler("ours", "zara2", a).__self__
    np.testing.assert_allclose(fc.observed_noise[:-1], shipped.observed_noise[:-1])
    assert fc.observed_noise[-1] == 0.5
    np.testing.assert_allclose(fc.velocity_noise[-1], [0.15, 0.2])
    with pytest.raises(SystemExit, match="--full-noise"):
        main(["--split", "zara2", "--full-noise", "0.5"])
    with pytest.raises(SystemExit, match="--full-noise"):
        main(["--split", "zara2", "--protocol", "online", "--full-noise", "-1"])


@pytest.mark.usefixtures("real_data")
def test_online_report_writes_coverage(tmp_path) -> None:  # noqa: ANN001
    """``--protocol online`` end to end on Hotel with constant velocity: the JSON holds each
    bin's coverage (a share in [0, 1], the 90 % region covering at least the 50 % one), the
    Markdown cells show it and the plot is written."""
    import json

    from predictor.evaluate import main

    main(["--split", "hotel", "--protocol", "online", "--models", "cv", "--dist-samples", "50",
          "--out", str(tmp_path)])
    res = json.loads((tmp_path / "online_test_hotel.json").read_text())["results"]["hotel"]["cv"]
    for key in [str(b) for b in BINS] + ["all"]:
        c50, c90 = res[key]["cover50"], res[key]["cover90"]
        assert 0.0 <= c50 <= c90 <= 1.0
    text = (tmp_path / "online_test_hotel.md").read_text()
    assert "coverage" in text and f"<br>{res['all']['cover50']:.2f}/{res['all']['cover90']:.2f}" in text
    assert (tmp_path / "online_test_hotel.png").stat().st_size > 0


def test_comparison_table_marks_lost_bins() -> None:
    """The repeated-draw report: a bin is lost where either difference is >= 0, marked where
    that loss is beyond 2 standard errors; bins without losses read "none"."""
    from predictor.evaluation.online_report import comparison_table

    def res(fde: dict[str, float]) -> dict[str, dict[str, float]]:
        return {str(b): {"ade": 0.3, "fde": fde.get(str(b), 0.5), "ade_se": 0.003,
                         "fde_se": 0.003} for b in BINS}

    cv = res({})
    ours = res({"2": 0.52, "3": 0.501, **{str(b): 0.45 for b in range(4, 9)}})
    ours = {b: {**r, "ade": 0.29} for b, r in ours.items()}
    better = {b: {**r, "ade": 0.2} for b, r in res({str(b): 0.4 for b in BINS}).items()}
    text = comparison_table({"eth": {"ours": ours, "cv": cv},
                             "hotel": {"ours": better, "cv": cv}}, 50)
    rows = {line.split("|")[1].strip(): line.split("|")[-2].strip()
            for line in text.splitlines() if line.startswith("| eth") or line.startswith("| hotel")}
    assert rows == {"eth": "2 (z > 2), 3", "hotel": "none"}
    assert "over 50 draws" in text
