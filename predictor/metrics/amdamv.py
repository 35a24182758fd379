"""AMD / AMV (Social-Implicit): how far the ground truth is from the forecast distribution, in
standard deviations (AMD), and how spread out that distribution is (AMV, [m^2]).

For every valid (scene, step, agent) point a GMM is fitted to the S samples (``fit_gmm_batched``:
full covariances, 1 up to ``max_components`` components chosen by BIC, sklearn defaults), and

* md: Tipping's mixture Mahalanobis distance of the ground truth from the GMM mean
  (``tipping_distance``);
* max_eig: the largest-magnitude eigenvalue of the GMM covariance
  Sigma_GMM = sum_k pi_k Sigma_k + sum_k pi_k (mu_k - mu)(mu_k - mu)^T [m^2].

Two readings of the aggregation (``reading``):

* ``"table1"`` (default) -- the paper's published evaluation, the one behind its Table 1
  (``calc_amd_amv`` in ``amd_amv_kde_metrics.py``): per scene, AMD is the mean md over its
  points and AMV is the largest eigenvalue of the scene's *averaged* GMM covariance; both are
  then averaged over scenes. The component densities in Tipping's weights are left
  unnormalised, as that code does (``density="unnormalised"``).
* ``"formula"`` -- the paper's equations: AMD = mean md and AMV = mean max_eig over all points
  (pooled over scenes), with Tipping's normalised component densities.

For one scene both AMDs coincide when the components' determinants agree; the AMVs differ in
general (the table1 AMV is at most the formula AMV: lambda_max is convex). Sigma_GMM of a fitted
mixture is the sample covariance + ``reg_covar`` I whatever the fit, so AMV is exact; AMD
depends on the fit. With few samples (S = 20) a few fits collapse a component onto 2-3 samples
and give md in the hundreds: the mean over points is then heavy-tailed and seed-dependent.

With at most one component allowed (``max_components=1``, or S < 12) the k = 1 fit is taken in
closed form (``gmm.gaussian_fit``), md is the classical Mahalanobis distance from it.

Defined degenerate cases: S = 1 or all samples identical -> one component with covariance
``reg_covar`` I (md = distance / sqrt(reg_covar), max_eig = reg_covar); ground truth exactly at
the GMM mean -> md = 0. Masked-out agents are skipped (NaN / 0 in the per-point arrays); NaN or
inf at a valid agent raises ``ValueError``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ._inputs import prepare, scatter, scene_chunks
from .gmm import REG_COVAR, component_cap, fit_gmm_batched, gaussian_fit
from .mahalanobis import (
    DENSITIES,
    Density,
    mahalanobis,
    max_abs_eigenvalue,
    mixture_moments,
    tipping_distance,
)

Reading = Literal["table1", "formula"]
READINGS: tuple[str, ...] = ("table1", "formula")
DEFAULT_READING: Reading = "table1"
_DEFAULT_DENSITY = {"table1": "unnormalised", "formula": "normalised"}


@dataclass(frozen=True)
class AmdAmv:
    """AMD [std. deviations], AMV [m^2] and the per-point values behind them.

    Per-point arrays have the input's point shape: (T, N) for one scene, (B, T, N) for a
    batch; NaN (0 for ``n_components``) at masked-out agents.
    """

    amd: float
    amv: float
    md: np.ndarray  # Mahalanobis distance of each ground-truth point
    max_eig: np.ndarray  # [m^2] largest eigenvalue of each point's GMM covariance
    n_components: np.ndarray  # GMM components chosen by BIC (1 for Gaussian input)
    reading: str
    density: str
    scene_amd: np.ndarray  # (B,) per scene (B = 1 for one scene); NaN for an empty scene
    scene_amv: np.ndarray  # (B,) [m^2] per scene, under ``reading``
    mean: np.ndarray  # (..., 2) [m] GMM mean of each point
    cov: np.ndarray  # (..., 2, 2) [m^2] GMM covariance of each point


def _check_reading(reading: str, density: str | None) -> str:
    if reading not in READINGS:
        raise ValueError(f"reading must be one of {READINGS}, got {reading!r}")
    dens = _DEFAULT_DENSITY[reading] if density is None else density
    if dens not in DENSITIES:
        raise ValueError(f"density must be one of {DENSITIES}, got {density!r}")
    return dens


def _aggregate(
    pm: np.ndarray,
    batched: bool,
    md: np.ndarray,
    mean: np.ndarray,
    cov: np.ndarray,
    n_comp: np.ndarray,
    reading: str,
    density: str,
) -> AmdAmv:
    """Per-point values (P,) over the valid points ``pm`` (B, T, N) -> AmdAmv."""
    eig = max_abs_eigenvalue(cov)
    md_full = scatter(md, pm, np.nan)
    eig_full = scatter(eig, pm, np.nan)
    cov_full = scatter(cov, pm, 0.0)
    counts = pm.sum(axis=(1, 2))  # (B,)
    has = counts > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        scene_amd = np.where(has, np.nansum(md_full, axis=(1, 2)) / counts, np.nan)
        if reading == "table1":
            mean_cov = cov_full.sum(axis=(1, 2)) / counts[:, None, None]
            scene_amv = np.where(has, max_abs_eigenvalue(np.nan_to_num(mean_cov)), np.nan)
        else:
            scene_amv = np.where(has, np.nansum(eig_full, axis=(1, 2)) / counts, np.nan)
    if reading == "table1":
        amd, amv = float(scene_amd[has].mean()), float(scene_amv[has].mean())
    else:
        amd, amv = float(md.mean()), float(eig.mean())
    squeeze = (lambda a: a) if batched else (lambda a: a[0])
    return AmdAmv(
        amd=amd,
        amv=amv,
        md=squeeze(md_full),
        max_eig=squeeze(eig_full),
        n_components=squeeze(scatter(n_comp.astype(np.int64), pm, 0)),
        reading=reading,
        density=density,
        scene_amd=scene_amd,
        scene_amv=scene_amv,
        mean=squeeze(scatter(mean, pm, np.nan)),
        cov=squeeze(scatter(cov, pm, np.nan)),
    )


def amd_amv(
    gt: np.ndarray,
    samples: np.ndarray,
    *,
    max_components: int = 4,
    seed: int | np.random.Generator = 0,
    reading: Reading = DEFAULT_READING,
    mask: np.ndarray | None = None,
    density: Density | None = None,
    reg_covar: float = REG_COVAR,
) -> AmdAmv:
    """AMD and AMV of sample forecasts.

    ``gt`` (T, N, 2) [m] with ``samples`` (T, N, S, 2) [m] for one scene, or (B, T, N, 2) with
    (B, T, N, S, 2) for a batch of scenes; ``mask`` (N,) or (B, N) bool marks valid agents.
    ``reading="table1"`` (default) aggregates as the paper's published evaluation, so the
    numbers are comparable with its Table 1 (AMV = eigenvalue of the scene-averaged GMM
    covariance, averaged over scenes); ``reading="formula"`` follows the paper's equations
    (AMV = mean per-point eigenvalue). ``density`` overrides the component density in
    Tipping's weights (default: "unnormalised" for table1, "normalised" for formula).
    ``max_components`` caps the BIC search (see ``predictor.metrics.gmm``), ``seed`` makes
    the k-means++ initialisation reproducible. When at most one component is allowed
    (``max_components=1``, or S < 12) the fit is the closed form ``gmm.gaussian_fit`` (sample
    mean and covariance, classical Mahalanobis distance): no k-means, EM or BIC, same numbers.
    """
    dens = _check_reading(reading, density)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    masks, parts, batched = [], [], False
    for g, s, m in scene_chunks(gt, samples, mask):  # large batches: a few scenes at a time
        sc = prepare(g, s, m, (None, 2), require_valid=False)
        pm = sc.point_mask
        masks.append(sc.mask)
        batched = sc.batched
        if not pm.any():
            continue
        pts, g_pts = sc.at_points(sc.other), sc.at_points(sc.gt)
        if component_cap(pts.shape[1], max_components) == 1:  # k = 1 only: closed form
            mean, cov, md = gaussian_fit(g_pts, pts, reg_covar)
            parts.append((md, mean, cov, np.ones(len(md), dtype=np.int64)))
            continue
        fit = fit_gmm_batched(pts, max_components, rng, reg_covar=reg_covar)
        mean, cov = mixture_moments(fit.weights, fit.means, fit.covs)
        md = tipping_distance(g_pts, fit.weights, fit.means, fit.covs, dens)
        parts.append((md, mean, cov, fit.n_components))
    if not parts:
        raise ValueError("no valid agent: every agent is masked out, the average is undefined")
    agents = np.concatenate(masks)
    pm = np.broadcast_to(agents[:, None, :], (agents.shape[0], sc.gt.shape[1], agents.shape[1]))
    md, mean, cov, n_comp = (np.concatenate(p) for p in zip(*parts, strict=True))
    return _aggregate(pm, batched, md, mean, cov, n_comp, reading, dens)


def amd_amv_gaussian(
    gt: np.ndarray,
    mean: np.ndarray,
    cov: np.ndarray,
    *,
    reading: Reading = DEFAULT_READING,
    mask: np.ndarray | None = None,
    reg_covar: float = 0.0,
) -> AmdAmv:
    """AMD and AMV of Gaussian forecasts given directly by their mean and covariance, e.g. the
    ensemble mean and covariance of deterministic models (the paper's appendix, first setting):
    md is the classical Mahalanobis distance, max_eig the largest eigenvalue of ``cov``.

    ``gt`` and ``mean`` (T, N, 2) [m], ``cov`` (T, N, 2, 2) [m^2] (or with a leading batch
    axis). ``cov`` must be symmetric positive semi-definite; ``reg_covar`` [m^2] is added to its
    diagonal, and a covariance still singular raises ``ValueError``. Aggregation as ``amd_amv``.
    """
    _check_reading(reading, None)
    sc_mean = prepare(gt, mean, mask, (2,), "mean")
    sc_cov = prepare(gt, cov, mask, (2, 2), "cov")
    pm = sc_mean.point_mask
    c = sc_cov.other[pm] + reg_covar * np.eye(2)
    if not np.allclose(c, np.swapaxes(c, -1, -2), rtol=1e-6, atol=1e-12):
        raise ValueError("cov must be symmetric")
    c = 0.5 * (c + np.swapaxes(c, -1, -2))
    lo = np.linalg.eigvalsh(c)[..., 0]
    if np.any(lo <= 0.0):
        raise ValueError(
            "cov must be positive definite (after adding reg_covar); "
            f"smallest eigenvalue {lo.min():.3g} [m^2]"
        )
    mu = sc_mean.other[pm]
    md = mahalanobis(sc_mean.gt[pm], mu, c)
    n = np.ones(len(md), dtype=np.int64)
    dens = "unnormalised" if reading == "table1" else "normalised"
    return _aggregate(sc_mean.point_mask, sc_mean.batched, md, mu, c, n, reading, dens)
