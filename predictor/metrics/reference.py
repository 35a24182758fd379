"""Plain, obviously-correct reference implementations of the forecast metrics.

One scikit-learn ``GaussianMixture`` fit after another and one ``scipy.stats.gaussian_kde``
per point, in Python loops, as the Social-Implicit evaluation script does. Slow on purpose:
used by tests/test_metrics.py and benchmarks/metrics_speed.py to check and time
``predictor.metrics``.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.special import erf
from scipy.stats import gaussian_kde
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

from .kde import KDE_CLIP


def component_cap(n_samples: int, max_components: int) -> int:
    k = max_components
    while k > 1 and 6 * k - 1 >= n_samples:
        k -= 1
    return k


def best_gmm(x: np.ndarray, max_components: int = 4, seed: int = 0) -> GaussianMixture:
    """k = 1, 2, ... while the BIC keeps dropping (the published ``get_best_gmm2``)."""
    best, best_bic = None, math.inf
    for k in range(1, component_cap(len(x), max_components) + 1):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gmm = GaussianMixture(
                n_components=k,
                covariance_type="full",
                tol=1e-3,
                reg_covar=1e-6,
                max_iter=100,
                n_init=1,
                init_params="kmeans",
                random_state=seed,
            ).fit(x)
        bic = gmm.bic(x)
        if bic < best_bic:
            best, best_bic = gmm, bic
        else:
            break
    return best


def tipping_md(
    gt: np.ndarray,
    weights: np.ndarray,
    means: np.ndarray,
    covs: np.ndarray,
    density: str = "unnormalised",
) -> float:
    """Tipping's mixture Mahalanobis distance of ``gt`` from the mixture mean, term by term.

    The line integral of component k from gt to the mixture mean is
    sqrt(pi b / 2) exp(-Z / 2) (erf((1 - a) / sqrt(2 b)) - erf(-a / sqrt(2 b))); the
    "normalised" density multiplies it by the Gaussian constant 1 / (2 pi sqrt|Sigma_k|).
    """
    center = weights @ means
    v = center - gt
    if not np.any(v):
        return 0.0
    g_num = np.zeros((2, 2))
    g_den = 0.0
    for w, mu, cov in zip(weights, means, covs, strict=True):
        if w == 0:
            continue
        c = np.linalg.inv(cov)
        u = mu - gt
        b = 1.0 / (v @ c @ v)
        a = b * (v @ c @ u)
        z = u @ c @ u - b * (v @ c @ u) ** 2
        integral = (
            math.sqrt(math.pi * b / 2.0)
            * math.exp(-z / 2.0)
            * (erf((1.0 - a) / math.sqrt(2.0 * b)) - erf(-a / math.sqrt(2.0 * b)))
        )
        if density == "normalised":
            integral /= 2.0 * math.pi * math.sqrt(np.linalg.det(cov))
        g_num += c * w * integral
        g_den += w * integral
    g = g_num / g_den
    return float(math.sqrt(v @ g @ v))


def gmm_point(
    gt: np.ndarray, x: np.ndarray, max_components: int, seed: int, density: str
) -> tuple[float, np.ndarray, int]:
    """(Mahalanobis distance, mixture covariance (2, 2), n_components) of one point."""
    gmm = best_gmm(x, max_components, seed)
    w, mu, cov = gmm.weights_, gmm.means_, gmm.covariances_
    center = w @ mu
    d = mu - center
    mix_cov = np.einsum("k,kij->ij", w, cov + d[:, :, None] * d[:, None, :])
    return tipping_md(gt, w, mu, cov, density), mix_cov, len(w)


def amd_amv(
    gt: np.ndarray,
    samples: np.ndarray,
    max_components: int = 4,
    seed: int = 0,
    density: str = "unnormalised",
) -> dict[str, object]:
    """One scene, gt (T, N, 2), samples (T, N, S, 2): both AMV readings and per-point values.

    Point (t, n) is fitted with ``random_state = seed + t * N + n``.
    """
    t_len, n_len = gt.shape[:2]
    md = np.zeros((t_len, n_len))
    eig = np.zeros((t_len, n_len))
    ncomp = np.zeros((t_len, n_len), dtype=int)
    cov_sum = np.zeros((2, 2))
    for t in range(t_len):
        for n in range(n_len):
            d, cov, k = gmm_point(gt[t, n], samples[t, n], max_components, seed + t * n_len + n, density)
            md[t, n] = d
            eig[t, n] = np.abs(np.linalg.eigvals(cov)).max()
            ncomp[t, n] = k
            cov_sum += cov
    table1_amv = float(np.abs(np.linalg.eigvals(cov_sum / (t_len * n_len))).max())
    return {
        "amd": float(md.mean()),
        "amv_table1": table1_amv,
        "amv_formula": float(eig.mean()),
        "md": md,
        "max_eig": eig,
        "n_components": ncomp,
    }


def kde_nll(gt: np.ndarray, samples: np.ndarray, clip: float = KDE_CLIP) -> float:
    """Mean over points of -max(log KDE(gt), clip), scipy's Gaussian KDE (Scott bandwidth)."""
    t_len, n_len = gt.shape[:2]
    total = 0.0
    for t in range(t_len):
        for n in range(n_len):
            kde = gaussian_kde(samples[t, n].T)
            total += -max(float(kde.logpdf(gt[t, n][:, None])[0]), clip)
    return total / (t_len * n_len)


def ade_fde(gt: np.ndarray, samples: np.ndarray) -> tuple[float, float, float, float]:
    """(best-of-S ADE, best-of-S FDE, mean ADE, mean FDE) [m] by explicit loops."""
    t_len, n_len, s_len = samples.shape[:3]
    best_ade = best_fde = mean_ade = mean_fde = 0.0
    for n in range(n_len):
        ades, fdes = [], []
        for s in range(s_len):
            err = [math.dist(samples[t, n, s], gt[t, n]) for t in range(t_len)]
            ades.append(sum(err) / t_len)
            fdes.append(err[-1])
        best_ade += min(ades)
        best_fde += min(fdes)
        mean_ade += sum(ades) / s_len
        mean_fde += sum(fdes) / s_len
    return best_ade / n_len, best_fde / n_len, mean_ade / n_len, mean_fde / n_len


def random_mixture_samples(
    rng: np.random.Generator, n_points: int, n_samples: int, max_components: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """(n_points, n_samples, 2) samples [m], each point set drawn from its own random mixture
    of 1..max_components anisotropic Gaussians, and the true component counts (n_points,)."""
    out = np.empty((n_points, n_samples, 2))
    ks = rng.integers(1, max_components + 1, size=n_points)
    for p, k in enumerate(ks):
        means = rng.normal(0.0, 1.5, (k, 2))
        weights = rng.dirichlet(np.full(k, 2.0))
        a = rng.normal(0.0, 0.5, (k, 2, 2))
        chol = np.linalg.cholesky(a @ a.transpose(0, 2, 1) + 0.05 * np.eye(2))
        lab = rng.choice(k, size=n_samples, p=weights)
        z = rng.standard_normal((n_samples, 2))
        out[p] = means[lab] + np.einsum("sij,sj->si", chol[lab], z)
    return out, ks
