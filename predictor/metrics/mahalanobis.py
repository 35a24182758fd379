"""Mahalanobis distances of a point from a Gaussian or a Gaussian mixture, and the spread of a
mixture, batched over points (2-D).

Tipping (1999) generalises the Mahalanobis distance to a mixture: with v = mu_GMM - p,

    MD^2 = v^T G v,   G = sum_k pi_k I_k Sigma_k^-1 / sum_k pi_k I_k,

where I_k is the integral of component k's density along the segment from the ground truth p
to the mixture mean mu_GMM. With x = p + t v, t in [0, 1], u_k = mu_k - p and
C_k = Sigma_k^-1 the exponent is t^2 v'Cv - 2 t v'Cu + u'Cu, so

    I_k = exp(-Z_k / 2) sqrt(2 pi / q_k) [Phi((1 - a_k) sqrt(q_k)) - Phi(-a_k sqrt(q_k))],
    q_k = v'C_k v,

with a_k = v'C_k u_k / v'C_k v and Z_k the squared C_k-distance of mu_k to the line (the
closed-form erf expression of the paper's evaluation, up to the common factor |v|). It is
evaluated in log space (``scipy.special.log_ndtr``), so far-away points neither underflow nor
lose precision. Then MD^2 = sum_k omega_k v'C_k v with omega_k = softmax_k(log pi_k + log I_k),
and one component gives the classical distance. MD = 0 when p is exactly the mixture mean.

``density`` chooses the component density inside I_k:

* ``"unnormalised"``: exp(-d^2 / 2), as the published Social-Implicit evaluation
  (``mahalanobis_d`` in ``amd_amv_kde_metrics.py``) computes it;
* ``"normalised"``: the Gaussian density N(x | mu_k, Sigma_k), i.e. the above times
  1 / (2 pi sqrt|Sigma_k|), as in Tipping's definition.

They differ only when the components have different covariance determinants.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from scipy.special import log_ndtr

Density = Literal["unnormalised", "normalised"]
DENSITIES: tuple[str, ...] = ("unnormalised", "normalised")

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def _inv2(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse and determinant of symmetric 2x2 matrices (..., 2, 2)."""
    a, b, c = cov[..., 0, 0], 0.5 * (cov[..., 0, 1] + cov[..., 1, 0]), cov[..., 1, 1]
    det = a * c - b * b
    inv = np.stack([c, -b, -b, a], axis=-1).reshape(cov.shape) / det[..., None, None]
    return inv, det


def _quad(m: np.ndarray, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """u^T m w over the leading axes: m (..., 2, 2), u and w (..., 2)."""
    return np.einsum("...i,...ij,...j->...", u, m, w)


def max_abs_eigenvalue(cov: np.ndarray) -> np.ndarray:
    """Largest-magnitude eigenvalue of symmetric 2x2 matrices (..., 2, 2) [m^2], closed form."""
    a, b, c = cov[..., 0, 0], 0.5 * (cov[..., 0, 1] + cov[..., 1, 0]), cov[..., 1, 1]
    mid = 0.5 * (a + c)
    rad = np.hypot(0.5 * (a - c), b)
    return np.maximum(np.abs(mid + rad), np.abs(mid - rad))


def mixture_moments(
    weights: np.ndarray, means: np.ndarray, covs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Mean (..., 2) [m] and covariance (..., 2, 2) [m^2] of mixtures given as weights (..., K),
    means (..., K, 2), covs (..., K, 2, 2):
    Sigma_GMM = sum_k pi_k Sigma_k + sum_k pi_k (mu_k - mu)(mu_k - mu)^T."""
    mu = np.einsum("...k,...kd->...d", weights, means)
    d = means - mu[..., None, :]
    cov = np.einsum("...k,...kij->...ij", weights, covs + d[..., :, None] * d[..., None, :])
    return mu, cov


def mahalanobis(point: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Classical Mahalanobis distance sqrt((p - mu)^T Sigma^-1 (p - mu)) [in standard
    deviations] of points (..., 2) from Gaussians mean (..., 2), cov (..., 2, 2)."""
    inv, _ = _inv2(cov)
    v = mean - point
    return np.sqrt(np.maximum(_quad(inv, v, v), 0.0))


def _log_ndtr_diff(lo: np.ndarray, width: np.ndarray) -> np.ndarray:
    """log(Phi(lo + width) - Phi(lo)) for width > 0, accurate in both tails.

    The interval is reflected to the left half-line (Phi(b) - Phi(a) = Phi(-a) - Phi(-b)),
    where log_ndtr is accurate; a very narrow interval uses the midpoint rule.
    """
    hi = lo + width
    flip = lo + hi > 0
    upper = np.where(flip, -lo, hi)
    lower = np.where(flip, -hi, lo)
    lu, ll = log_ndtr(upper), log_ndtr(lower)
    with np.errstate(divide="ignore"):
        exact = lu + np.log(-np.expm1(ll - lu))
    mid = 0.5 * (lo + hi)
    narrow = -0.5 * mid * mid - _HALF_LOG_2PI + np.log(width)
    return np.where(width * (1.0 + np.abs(mid)) < 1e-6, narrow, exact)


def tipping_distance(
    point: np.ndarray,
    weights: np.ndarray,
    means: np.ndarray,
    covs: np.ndarray,
    density: Density = "unnormalised",
) -> np.ndarray:
    """Tipping's mixture Mahalanobis distance of ``point`` (P, 2) [m] from its mixture
    (weights (P, K), means (P, K, 2), covs (P, K, 2, 2)), measured to the mixture mean;
    (P,) in standard deviations. Zero-weight components are ignored. See the module
    docstring for the formula and ``density``."""
    if density not in DENSITIES:
        raise ValueError(f"density must be one of {DENSITIES}, got {density!r}")
    p = np.asarray(point, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    mu_k = np.asarray(means, dtype=np.float64)
    inv, det = _inv2(np.asarray(covs, dtype=np.float64))
    mu = np.einsum("pk,pkd->pd", w, mu_k)
    v = mu - p  # (P, 2)
    at_mean = ~np.any(v != 0.0, axis=-1)
    v = np.where(at_mean[:, None], 1.0, v)  # placeholder, result set to 0 below
    vv = v[:, None, :]
    u = mu_k - p[:, None, :]  # (P, K, 2)
    vcv = np.maximum(_quad(inv, vv, vv), 1e-300)  # (P, K)
    a = _quad(inv, vv, u) / vcv
    off = u - a[..., None] * vv  # component mean minus its closest point on the line
    z = np.maximum(_quad(inv, off, off), 0.0)
    root = np.sqrt(vcv)
    log_int = -0.5 * z - 0.5 * np.log(vcv) + _log_ndtr_diff(-a * root, root)
    if density == "normalised":
        log_int = log_int - 0.5 * np.log(det)
    with np.errstate(divide="ignore"):
        logit = np.where(w > 0, np.log(w) + log_int, -np.inf)
    logit -= logit.max(axis=-1, keepdims=True)
    omega = np.exp(logit)
    omega /= omega.sum(axis=-1, keepdims=True)
    md = np.sqrt(np.einsum("pk,pk->p", omega, vcv))
    return np.where(at_mean, 0.0, md)
