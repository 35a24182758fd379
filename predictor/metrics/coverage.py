"""Coverage of sample forecasts: a calibration check that AMD alone does not give.

Per point, a Gaussian is fitted to the S samples (sample mean, biased sample covariance +
``reg_covar`` I: the k = 1 fit of ``amd_amv``) and the classical Mahalanobis distance md of the
ground truth from it is taken. The central region of probability q of a 2-D Gaussian is the
ellipse md^2 <= -2 ln(1 - q) (md^2 is chi-square with 2 degrees of freedom), so a forecast whose
truth behaves like one more draw from its own Gaussian covers a share q of the points:

* coverage below q: the cloud is too narrow (overconfident);
* coverage above q: too wide (a cloud that is wide enough lowers AMD without limit, which is
  why AMD is read with AMV, and why coverage is reported beside them).

For such a calibrated Gaussian forecast, the expected md is sqrt(pi / 2) = 1.2533 (the mean of
a chi distribution with 2 degrees of freedom): AMD below that means clouds wider than their
errors, on average.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ._inputs import prepare, scatter, scene_chunks
from .gmm import REG_COVAR, gaussian_fit

DEFAULT_LEVELS = (0.5, 0.9)
CALIBRATED_MEAN_MD = math.sqrt(math.pi / 2.0)  # E[md] when the truth is a draw of the Gaussian


def level_radius_sq(level: float) -> float:
    """Squared Mahalanobis radius of the central ``level`` region of a 2-D Gaussian."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"a coverage level must be in (0, 1), got {level}")
    return -2.0 * math.log1p(-level)


def gaussian_distance(
    gt: np.ndarray, samples: np.ndarray, mask: np.ndarray | None = None, *,
    reg_covar: float = REG_COVAR,
) -> np.ndarray:
    """Mahalanobis distance of each ground-truth point from its samples' Gaussian fit
    [std. deviations]: ``gt`` (T, N, 2) with ``samples`` (T, N, S, 2) [m] -> (T, N), or with a
    leading batch axis; NaN at masked-out agents (``mask`` (N,) or (B, N) bool)."""
    out = []
    batched = False
    for g, s, m in scene_chunks(gt, samples, mask):
        sc = prepare(g, s, m, (None, 2), require_valid=False)
        batched = sc.batched
        pm = sc.point_mask
        md = (gaussian_fit(sc.at_points(sc.gt), sc.at_points(sc.other), reg_covar)[2]
              if pm.any() else np.empty(0))
        out.append(scatter(md, pm, np.nan))
    full = np.concatenate(out)
    return full if batched else full[0]


def coverage_of_distances(md: np.ndarray, levels: Sequence[float] = DEFAULT_LEVELS) -> dict[float, float]:
    """{level: share of the finite distances ``md`` inside the central ``level`` region}."""
    d = np.asarray(md, dtype=np.float64)
    d = d[np.isfinite(d)]
    if d.size == 0:
        raise ValueError("no finite distance: coverage is undefined")
    return {float(q): float(np.mean(d * d <= level_radius_sq(q))) for q in levels}


def gaussian_coverage(
    gt: np.ndarray, samples: np.ndarray, *, levels: Sequence[float] = DEFAULT_LEVELS,
    mask: np.ndarray | None = None, reg_covar: float = REG_COVAR,
) -> dict[float, float]:
    """{level q: share of the valid (scene, step, agent) points whose ground truth lies in the
    central q region of its samples' Gaussian fit}, pooled over points (inputs as
    ``gaussian_distance``). A calibrated forecast gives q; more is too wide, less too narrow."""
    for q in levels:
        level_radius_sq(q)  # refuse bad levels before any work
    return coverage_of_distances(gaussian_distance(gt, samples, mask, reg_covar=reg_covar), levels)
