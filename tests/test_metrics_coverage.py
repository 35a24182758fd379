"""Coverage (``predictor.metrics.coverage``) against cases with known answers, and its place in
the online protocol's aggregation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from predictor.metrics import (
    CALIBRATED_MEAN_MD,
    coverage_of_distances,
    gaussian_coverage,
    gaussian_distance,
    level_radius_sq,
)


def _cross(t: int = 3, n: int = 2) -> np.ndarray:
    """Samples (T, N, 4, 2) at (+-1, 0) and (0, +-1): mean 0, biased covariance 0.5 I [m^2]."""
    pts = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    return np.broadcast_to(pts, (t, n, 4, 2)).copy()


def test_radius_of_the_central_region() -> None:
    for q in (0.1, 0.5, 0.9, 0.99):  # P(md^2 <= r^2) = 1 - exp(-r^2 / 2) in 2-D
        assert 1.0 - math.exp(-0.5 * level_radius_sq(q)) == pytest.approx(q)
    for bad in (0.0, 1.0, -0.5, 1.5):
        with pytest.raises(ValueError, match="level"):
            level_radius_sq(bad)
    assert CALIBRATED_MEAN_MD == pytest.approx(1.2533141373155)


def test_distance_and_coverage_known_answer() -> None:
    """Truth at (a, 0) of the cross: md = a / sqrt(0.5); inside the 50 % region iff 2 a^2 <= 1.386."""
    samples = _cross()
    gt = np.zeros((3, 2, 2))
    gt[:, 0, 0] = 0.8  # md^2 = 1.28: inside 50 %
    gt[:, 1, 0] = 0.9  # md^2 = 1.62: outside 50 %, inside 90 % (4.61)
    md = gaussian_distance(gt, samples)
    assert md.shape == (3, 2)
    np.testing.assert_allclose(md[:, 0], 0.8 / math.sqrt(0.5 + 1e-6), rtol=1e-9)
    np.testing.assert_allclose(md[:, 1], 0.9 / math.sqrt(0.5 + 1e-6), rtol=1e-9)
    assert gaussian_coverage(gt, samples) == {0.5: 0.5, 0.9: 1.0}
    assert gaussian_coverage(np.zeros((3, 2, 2)), samples, levels=(0.1,)) == {0.1: 1.0}  # at the mean
    far = np.full((3, 2, 2), 10.0)
    assert gaussian_coverage(far, samples) == {0.5: 0.0, 0.9: 0.0}
    with pytest.raises(ValueError, match="level"):
        gaussian_coverage(gt, samples, levels=(0.5, 1.0))


def test_a_calibrated_gaussian_covers_its_levels_and_wider_clouds_cover_more() -> None:
    """Truth drawn from the samples' own distribution: coverage q and mean md sqrt(pi/2); the
    same truth under clouds twice as wide: more coverage (and a lower mean md, i.e. AMD)."""
    rng = np.random.default_rng(0)
    t, n, s = 12, 400, 500
    scale = np.linspace(0.1, 1.0, t)[:, None, None, None] * np.array([1.0, 0.4])  # anisotropic
    samples = rng.standard_normal((t, n, s, 2)) * scale
    gt = rng.standard_normal((t, n, 1, 2))[:, :, 0] * scale[:, :, 0]
    cover = gaussian_coverage(gt, samples)
    assert cover[0.5] == pytest.approx(0.5, abs=0.02) and cover[0.9] == pytest.approx(0.9, abs=0.015)
    assert np.mean(gaussian_distance(gt, samples)) == pytest.approx(CALIBRATED_MEAN_MD, abs=0.02)
    wide = gaussian_coverage(gt, 2.0 * samples)
    # md^2 / 4 <= r^2: 1 - exp(-2 r^2) = 1 - (1 - q)^4, 0.9375 and 0.9999
    assert wide[0.5] == pytest.approx(0.9375, abs=0.015) and wide[0.9] > 0.998
    assert np.mean(gaussian_distance(gt, 2.0 * samples)) == pytest.approx(CALIBRATED_MEAN_MD / 2, abs=0.02)


def test_masked_agents_are_never_read() -> None:
    samples = np.stack([_cross(n=2), _cross(n=2)])  # (B=2, T, N, 4, 2)
    gt = np.zeros((2, 3, 2, 2))
    gt[:, :, 0, 0] = 0.9  # outside 50 %
    samples[1, :, 1] = np.nan  # padding of a masked-out agent
    gt[1, :, 1] = np.nan
    mask = np.array([[True, True], [True, False]])
    md = gaussian_distance(gt, samples, mask)
    assert md.shape == (2, 3, 2) and np.isnan(md[1, :, 1]).all() and np.isfinite(md[0]).all()
    assert gaussian_coverage(gt, samples, mask=mask) == {0.5: pytest.approx(3 / 9), 0.9: 1.0}
    with pytest.raises(ValueError, match="no finite"):
        coverage_of_distances(np.full(4, np.nan))


def test_online_aggregate_reports_coverage_per_bin() -> None:
    from predictor.evaluation.online import PointMetrics, aggregate

    zeros = np.zeros((3, 2))
    gauss = np.array([[0.5, 3.0], [1.0, 1.0], [2.0, 2.0]])  # md^2 0.25, 9, 1, 1, 4, 4
    pm = PointMetrics(np.ones(3), np.ones(3), zeros, np.zeros((3, 2, 2, 2)), zeros, gauss)
    r = aggregate(pm, np.array([0, 0, 1]), np.ones(3, dtype=bool))
    assert r["cover50"] == pytest.approx(3 / 6) and r["cover90"] == pytest.approx(5 / 6)
    sub = aggregate(pm, np.array([0, 0, 1]), np.array([False, True, False]))
    assert sub["cover50"] == 1.0 and sub["cover90"] == 1.0
    bare = aggregate(PointMetrics(np.ones(3), np.ones(3), zeros, np.zeros((3, 2, 2, 2)), zeros),
                     np.array([0, 0, 1]), np.ones(3, dtype=bool))
    assert np.isnan(bare["cover50"]) and np.isnan(bare["cover90"])  # no distances: no coverage
