"""Batched EM for 2-D full-covariance Gaussian mixtures, the number of components chosen by BIC.

One call fits every point set of a batch (B, S, 2) at once: k-means++ seeding, Lloyd k-means
and EM all run on arrays over the whole batch, with no Python loop over points. The procedure
mirrors scikit-learn's ``GaussianMixture(covariance_type="full")`` defaults, which the
Social-Implicit evaluation uses:

* initialisation from k-means labels (k-means++ seeding with ``2 + int(log k)`` local trials,
  Lloyd iterations until the labels stop changing or the squared centre shift drops to
  ``1e-4`` x the mean per-axis variance, at most 300 iterations), one initialisation;
* EM until the mean log-likelihood per sample changes by less than ``tol`` = 1e-3 [nats],
  at most ``max_iter`` = 100 iterations; ``reg_covar`` = 1e-6 [m^2] added to every
  component covariance's diagonal;
* BIC = -2 log L + (6k - 1) ln S (a k-component 2-D full-covariance mixture has 6k - 1 free
  parameters).

Rule for the number of components (the published evaluation's ``get_best_gmm2``): fit k = 1,
then k = 2, 3, ... up to the cap, stopping at the first k whose BIC is not lower than the best
so far; the lowest-BIC fit is kept. The cap is ``max_components`` (4 by default), lowered so
that the mixture has fewer free parameters than samples (6k - 1 < S: 3 for S = 20, 1 for
S < 12); k = 1 is always allowed. A k-component fit whose k-means step leaves a cluster empty
(fewer than k distinct samples, e.g. all samples identical) is rejected, i.e. counts as not
improving the BIC.

k = 1 needs no iterations: it is the sample mean and the (biased) sample covariance plus
``reg_covar``; S = 1 or identical samples therefore give covariance ``reg_covar`` x I.

Numerics (numpy path): each point set is centred (float64) before fitting. Log-densities are
linear in the features (x^2, xy, y^2, x, y, 1), so the E-step is one batched matrix product
(float64); on large arrays the responsibilities are exponentiated in float32 (relative error
~1e-7, far below the EM tolerance); the M-step moments are accumulated in float64. k = 2, 3, ... are
fitted only on the point sets whose BIC is still improving. Memory is bounded by processing
``chunk_samples`` point sets x samples at a time.

Implementations: with numba installed, the k-means++ / Lloyd / EM steps of each component count
run in compiled kernels (``_kernels.fit_components``), one point set after another, in float64
throughout, from random numbers drawn here in the same order as the numpy path below; otherwise
(or with ``CROWDENV_METRICS_NO_NUMBA=1``, see ``_backend``) the batched numpy implementation
runs. Both give the same fits up to rounding (the numpy path's float32 k-means distances and
exponentials); ``gaussian_fit`` is the k = 1 closed form on its own, without BIC or EM.

Note: after any M-step sum_k pi_k mu_k is the sample mean and sum_k pi_k (Sigma_k +
(mu_k - mu)(mu_k - mu)^T) the biased sample covariance + ``reg_covar`` I, whatever k: the
mixture moments (hence AMV) do not depend on the fit, only Tipping's weights (AMD) do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from ._backend import kernels
from .mahalanobis import mahalanobis

REG_COVAR = 1e-6  # [m^2], scikit-learn's default
TOL = 1e-3  # [nats per sample], scikit-learn's default
MAX_ITER = 100
KMEANS_MAX_ITER = 300
KMEANS_TOL = 1e-4  # relative to the mean per-axis variance, as scikit-learn
CHUNK_SAMPLES = 1 << 21  # point sets x samples per chunk (bounds memory to a few 100 MB)

_EPS = float(np.finfo(np.float64).eps)
_LOG_2PI = math.log(2.0 * math.pi)
_EXP_FLOOR = -87.0  # float32 exp() of anything lower would be denormal (slow, and ~0 anyway)
_SMALL = 1 << 15  # E-step arrays up to this size stay in float64 (call overhead dominates)
# theta layout (R, k, 6): weight, mean x, mean y, cov xx, cov xy, cov yy
_W, _MX, _MY, _CXX, _CXY, _CYY = range(6)


def n_free_parameters(k: int) -> int:
    """Free parameters of a k-component 2-D full-covariance Gaussian mixture: 6k - 1."""
    return 6 * k - 1


def component_cap(n_samples: int, max_components: int) -> int:
    """Largest component count tried for S = ``n_samples``: at most ``max_components`` and
    fewer free parameters than samples (6k - 1 < S), but at least 1."""
    k = max(1, int(max_components))
    while k > 1 and n_free_parameters(k) >= n_samples:
        k -= 1
    return k


@dataclass(frozen=True)
class GmmFit:
    """Fitted mixtures of a batch of B point sets; K = ``max_components`` slots each.

    Slots beyond ``n_components`` have weight 0 and repeat component 0's mean and covariance,
    so weighted sums over all K slots are exact.
    """

    weights: np.ndarray  # (B, K), rows sum to 1
    means: np.ndarray  # (B, K, 2) [m]
    covs: np.ndarray  # (B, K, 2, 2) [m^2]
    n_components: np.ndarray  # (B,) int, the BIC choice
    bic: np.ndarray  # (B, K) BIC of each tried count, inf where not tried or rejected
    converged: np.ndarray  # (B,) bool, EM of the chosen fit met ``tol`` within ``max_iter``

    def mixture_mean(self) -> np.ndarray:
        """(B, 2) [m]: sum_k pi_k mu_k."""
        return np.einsum("bk,bkd->bd", self.weights, self.means)

    def mixture_cov(self) -> np.ndarray:
        """(B, 2, 2) [m^2]: sum_k pi_k (Sigma_k + (mu_k - mu)(mu_k - mu)^T)."""
        d = self.means - self.mixture_mean()[:, None, :]
        spread = d[..., :, None] * d[..., None, :] + self.covs
        return np.einsum("bk,bkij->bij", self.weights, spread)


def fit_gmm_batched(
    points: np.ndarray,
    max_components: int = 4,
    seed: int | np.random.Generator = 0,
    *,
    reg_covar: float = REG_COVAR,
    tol: float = TOL,
    max_iter: int = MAX_ITER,
    chunk_samples: int = CHUNK_SAMPLES,
) -> GmmFit:
    """Fit a BIC-selected full-covariance GMM to each of B point sets ``points`` (B, S, 2) [m].

    ``seed`` (an int or a ``numpy.random.Generator``) drives the k-means++ seeding; the
    result is deterministic for given inputs and seed (but a point set's fit may change with
    the rest of the batch, since the random draws are shared). See the module docstring for
    the procedure and the component-count rule.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[-1] != 2:
        raise ValueError(f"points must have shape (B, S, 2), got {pts.shape}")
    if pts.shape[1] < 1:
        raise ValueError("points need at least one sample (S >= 1)")
    if not np.isfinite(pts).all():
        raise ValueError("points contain NaN or inf")
    if max_components < 1:
        raise ValueError(f"max_components must be >= 1, got {max_components}")
    if reg_covar < 0:
        raise ValueError(f"reg_covar must be >= 0 [m^2], got {reg_covar}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    b, s = pts.shape[:2]
    kk = int(max_components)
    out = (
        np.zeros((b, kk)),
        np.zeros((b, kk, 2)),
        np.zeros((b, kk, 2, 2)),
        np.ones(b, dtype=np.int64),
        np.full((b, kk), np.inf),
        np.ones(b, dtype=bool),
    )
    step = max(1, int(chunk_samples) // s)
    for lo in range(0, b, step):
        sl = slice(lo, min(b, lo + step))
        res = _fit_chunk(pts[sl], kk, rng, reg_covar, tol, max_iter)
        for dst, src in zip(out, res, strict=True):
            dst[sl] = src
    return GmmFit(*out)


# ----------------------------------------------------------------------------------------
# chunk driver: k = 1 in closed form, then k = 2 .. cap on the point sets still improving


@dataclass
class _Data:
    """Per point set arrays derived from the centred samples x (R, S, 2)."""

    x: np.ndarray  # (R, S, 2) [m]
    f: np.ndarray  # (R, S, 6) features x^2, xy, y^2, x, y, 1
    ft: np.ndarray  # (R, 6, S) the same, transposed (contiguous)
    fsum: np.ndarray  # (R, 6) feature sums over the samples

    def take(self, rows: np.ndarray) -> _Data:
        return _Data(self.x[rows], self.f[rows], self.ft[rows], self.fsum[rows])

    @classmethod
    def build(cls, x: np.ndarray) -> _Data:
        px, py = x[..., 0], x[..., 1]
        f = np.stack([px * px, px * py, py * py, px, py, np.ones_like(px)], axis=-1)
        return cls(x, f, np.ascontiguousarray(f.transpose(0, 2, 1)), f.sum(axis=1))


def _fit_chunk(
    pts: np.ndarray, kk: int, rng: np.random.Generator, reg: float, tol: float, max_iter: int
) -> tuple[np.ndarray, ...]:
    r, s = pts.shape[:2]
    kern = kernels()
    if kern is None:
        offset = pts.mean(axis=1)
        data = _Data.build(pts - offset[:, None, :])
        fsum = data.fsum
    else:
        px, py, offset, fsum = kern.centre(np.ascontiguousarray(pts))
        km_tol = KMEANS_TOL * 0.5 * (fsum[:, 0] + fsum[:, 2]) / s  # x is centred
    log_s = math.log(s)

    stats1 = fsum[:, None, :]  # (R, 1, 6): k = 1 is the plain sample moments
    best = np.repeat(_theta_from_stats(stats1, reg), kk, axis=1)
    best[:, 1:, _W] = 0.0
    ll1 = np.einsum("rf,rf->r", _weights_matrix(stats1, reg)[:, 0], fsum) / s
    best_bic = -2.0 * s * ll1 + n_free_parameters(1) * log_s
    bic = np.full((r, kk), np.inf)
    bic[:, 0] = best_bic
    n_comp = np.ones(r, dtype=np.int64)
    converged = np.ones(r, dtype=bool)

    active = np.arange(r)
    for k in range(2, component_cap(s, kk) + 1):
        if kern is None:
            sub = data if active.size == r else data.take(active)
            theta, ll, conv, ok = _fit_k(sub, k, rng, reg, tol, max_iter)
        else:
            theta, ll, conv, ok = _fit_k_numba(kern, px, py, active, k, rng, km_tol, reg, tol, max_iter)
        b_k = np.where(ok, -2.0 * s * ll + n_free_parameters(k) * log_s, np.inf)
        bic[active, k - 1] = b_k
        better = b_k < best_bic[active]  # the first k that does not improve stops the search
        active = active[better]
        best[active, :k] = theta[better]
        best[active, k:] = theta[better, :1]
        best[active, k:, _W] = 0.0
        best_bic[active] = b_k[better]
        n_comp[active] = k
        converged[active] = conv[better]
        if active.size == 0:
            break

    weights = best[..., _W]
    means = best[..., _MX : _MY + 1] + offset[:, None, :]
    covs = np.stack([best[..., _CXX], best[..., _CXY], best[..., _CXY], best[..., _CYY]], axis=-1).reshape(
        r, kk, 2, 2
    )
    return weights, means, covs, n_comp, bic, converged


# ----------------------------------------------------------------------------------------
# EM on responsibility-weighted feature sums ("stats", (R, K, 6))


def _theta_from_stats(stats: np.ndarray, reg: float) -> np.ndarray:
    """M-step as scikit-learn, theta (R, K, 6) = (weight, mean x, mean y, cov xx, cov xy,
    cov yy): N_k = sum of responsibilities + 10 eps, weights N_k / sum N_k, means and
    covariances the weighted moments plus ``reg`` on the diagonal."""
    nk = stats[..., 5] + 10.0 * _EPS
    mom = stats[..., :5] / nk[..., None]
    mx, my = mom[..., 3], mom[..., 4]
    theta = np.empty(stats.shape)
    theta[..., _W] = nk / nk.sum(axis=-1, keepdims=True)
    theta[..., _MX] = mx
    theta[..., _MY] = my
    # clamped at reg: rounding of E[x^2] - E[x]^2 for a cluster of identical points
    theta[..., _CXX] = np.maximum(mom[..., 0] - mx * mx + reg, reg)
    theta[..., _CXY] = mom[..., 1] - mx * my
    theta[..., _CYY] = np.maximum(mom[..., 2] - my * my + reg, reg)
    return theta


def _weights_matrix(stats: np.ndarray, reg: float) -> np.ndarray:
    """(R, K, 6) W such that ``W @ features^T`` is log(pi_k N(x | mu_k, Sigma_k)), (R, K, S),
    for the parameters of the M-step on ``stats`` (written out for speed: this runs once per
    EM iteration on small arrays)."""
    nk = stats[..., 5] + 10.0 * _EPS
    inv = 1.0 / nk
    mx = stats[..., 3] * inv
    my = stats[..., 4] * inv
    cxx = stats[..., 0] * inv - mx * mx + reg
    cxy = stats[..., 1] * inv - mx * my
    cyy = stats[..., 2] * inv - my * my + reg
    det = cxx * cyy - cxy * cxy
    if reg <= 1e-12:  # rounding of E[x^2] - E[x]^2 for a cluster of identical points
        cxx, cyy = np.maximum(cxx, reg), np.maximum(cyy, reg)
        det = np.maximum(cxx * cyy - cxy * cxy, 1e-300)
    inv_det = 1.0 / det
    w = np.empty(stats.shape)
    p11 = np.multiply(cyy, inv_det, out=w[..., 0])
    q12 = np.multiply(cxy, inv_det, out=w[..., 1])  # minus the off-diagonal precision
    p22 = np.multiply(cxx, inv_det, out=w[..., 2])
    pmx = np.subtract(p11 * mx, q12 * my, out=w[..., 3])
    pmy = np.subtract(p22 * my, q12 * mx, out=w[..., 4])
    const = w[..., 5]
    np.log(nk * (np.sqrt(inv_det) / nk.sum(axis=-1, keepdims=True)), out=const)
    const -= 0.5 * (mx * pmx + my * pmy) + _LOG_2PI
    w[..., 0] *= -0.5
    w[..., 2] *= -0.5
    return w


def _e_step(w: np.ndarray, ft: np.ndarray, fsum: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Responsibilities of components 1..K-1, (R, K-1, S), and the mean log-likelihood per
    sample (R,) [nats], for log-weight matrix ``w`` (R, K, 6).

    Works with d_j = log(pi_j N_j / pi_0 N_0) (float64): component 0's responsibility and
    moments follow from the others, and mean_S log(pi_0 N_0) is linear in the feature means.
    On large arrays the exponentials are taken in float32 (relative error ~1e-7), floored at
    exp(-87) to stay clear of slow denormals.
    """
    n = ft.shape[-1]
    ll0 = np.einsum("rf,rf->r", w[:, 0], fsum) / n
    k = w.shape[1]
    if k == 1:
        return np.empty((w.shape[0], 0, n)), ll0
    d = (w[:, 1:] - w[:, :1]) @ ft  # (R, K-1, S)
    top = np.maximum(d[:, 0], 0.0)
    for j in range(1, k - 1):
        np.maximum(top, d[:, j], out=top)
    if d.size <= _SMALL:
        d -= top[:, None, :]
        e = np.exp(d, out=d)
        tot = np.exp(-top)
    else:
        e = np.empty(d.shape, dtype=np.float32)
        tot = np.empty(top.shape, dtype=np.float32)
        with np.errstate(over="ignore"):  # beyond float32 range -> -inf, floored next
            np.subtract(d, top[:, None, :], out=e, casting="same_kind")
            np.negative(top, out=tot, casting="same_kind")
        np.maximum(e, _EXP_FLOOR, out=e)
        np.maximum(tot, _EXP_FLOOR, out=tot)
        np.exp(e, out=e)
        np.exp(tot, out=tot)
    for j in range(k - 1):  # tot starts as the weight of component 0
        tot += e[:, j]
    e /= tot[:, None, :]
    ll = ll0 + (np.add.reduce(top, axis=-1) + np.log(tot).sum(axis=-1, dtype=np.float64)) / n
    return e, ll


def _next_stats(resp: np.ndarray, f: np.ndarray, fsum: np.ndarray) -> np.ndarray:
    """(R, K, 6) feature sums weighted by the responsibilities (component 0 gets the rest)."""
    r, k1 = resp.shape[:2]
    stats = np.empty((r, k1 + 1, 6))
    rest = stats[:, 1:]
    if resp.dtype == np.float64:
        np.matmul(resp, f, out=rest)
    else:
        rest[...] = resp.astype(np.float64) @ f
    first = np.subtract(fsum, rest.sum(axis=1), out=stats[:, 0])
    # a component 0 left with (almost) no mass would be rounding residue: make it empty
    empty = first[:, 5] < 1e-9 * f.shape[1]
    if empty.any():
        first[empty] = 0.0
    return stats


# ----------------------------------------------------------------------------------------
# numba path: the same draws, one kernel call per component count


def _fit_k_numba(
    kern: ModuleType,
    px: np.ndarray,
    py: np.ndarray,
    rows: np.ndarray,
    k: int,
    rng: np.random.Generator,
    km_tol: np.ndarray,
    reg: float,
    tol: float,
    max_iter: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``_fit_k`` by ``_kernels.fit_components`` on the point sets ``rows`` of the centred
    coordinates px, py (R, S) [m]; the random numbers are drawn here in the numpy path's order
    (first centres, then per further centre the candidates' fractions of the potential)."""
    n = rows.size
    first = rng.integers(0, px.shape[1], size=n)
    trials = 2 + int(math.log(k))
    targets = np.empty((k - 1, n, trials))
    for c in range(k - 1):
        targets[c] = rng.random((n, trials))
    return kern.fit_components(
        px,
        py,
        rows,
        int(k),
        first,
        targets,
        km_tol[rows],
        float(reg),
        float(tol),
        int(max_iter),
        KMEANS_MAX_ITER,
    )


def gaussian_fit(
    gt: np.ndarray, points: np.ndarray, reg_covar: float = REG_COVAR
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The k = 1 fit in closed form, without k-means or EM: for point sets ``points`` (P, S, 2)
    [m], the sample mean (P, 2) [m], the biased sample covariance + ``reg_covar`` I (P, 2, 2)
    [m^2] -- the numbers ``fit_gmm_batched`` gives for one component -- and the classical
    Mahalanobis distance (P,) of ``gt`` (P, 2) [m] from it [std. deviations], which is what
    Tipping's distance reduces to for one component. Inputs are not validated."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    g = np.ascontiguousarray(gt, dtype=np.float64)
    kern = kernels()
    if kern is not None:
        return kern.gaussian_md(g, pts, float(reg_covar))
    offset = pts.mean(axis=1)
    fsum = _Data.build(pts - offset[:, None, :]).fsum
    theta = _theta_from_stats(fsum[:, None, :], reg_covar)[:, 0]
    mean = theta[:, _MX : _MY + 1] + offset
    cov = np.stack([theta[:, _CXX], theta[:, _CXY], theta[:, _CXY], theta[:, _CYY]], axis=-1)
    cov = cov.reshape(-1, 2, 2)
    return mean, cov, mahalanobis(g, mean, cov)


# ----------------------------------------------------------------------------------------
# one component count k on R rows: k-means++ -> Lloyd -> EM


def _fit_k(
    data: _Data, k: int, rng: np.random.Generator, reg: float, tol: float, max_iter: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """theta (R, k, 6), final mean log-likelihood (R,), EM converged (R,) and valid (R,)
    (no k-means cluster left empty)."""
    centres = _kmeans_plusplus(data, k, rng)
    labels = _kmeans(data, centres, KMEANS_MAX_ITER, KMEANS_TOL)
    onehot = labels[:, None, :] == np.arange(k, dtype=labels.dtype)[None, :, None]
    stats = onehot.astype(np.float64) @ data.f  # (R, k, 6)
    ok = (stats[..., 5] > 0).all(axis=-1)
    # the most populous cluster first: component 0's moments are computed as the remainder
    order = np.argsort(-stats[..., 5], axis=1, kind="stable")
    stats = np.take_along_axis(stats, order[..., None], axis=1)
    stats, conv = _em(stats, data, reg, tol, max_iter)
    ll = _e_step(_weights_matrix(stats, reg), data.ft, data.fsum)[1]
    return _theta_from_stats(stats, reg), ll, conv, ok


def _kmeans_plusplus(data: _Data, k: int, rng: np.random.Generator) -> np.ndarray:
    """Greedy k-means++ seeding (scikit-learn's variant), batched: centres (R, k, 2).

    First centre a uniformly drawn sample; each next one the best (lowest potential) of
    ``2 + int(log k)`` candidates drawn with probability proportional to D^2. Squared
    distances use scikit-learn's expansion |x|^2 - 2 x.c + |c|^2, clipped at 0.
    """
    x = data.x
    r, s = x.shape[:2]
    rows = np.arange(r)
    trials = 2 + int(math.log(k))
    xx = data.f[..., 0] + data.f[..., 2]  # (R, S) |x|^2
    xy1 = data.ft[:, 3:6]  # (R, 3, S): x, y, 1

    def sq_dist(c: np.ndarray) -> np.ndarray:  # centres (R, m, 2) -> (R, m, S)
        cw = np.concatenate([-2.0 * c, (c * c).sum(axis=-1, keepdims=True)], axis=-1)
        d = cw @ xy1
        d += xx[:, None, :]
        return np.maximum(d, 0.0, out=d)

    centres = np.empty((r, k, 2))
    centres[:, 0] = x[rows, rng.integers(0, s, size=r)]
    closest = sq_dist(centres[:, :1])[:, 0]  # (R, S)
    for c in range(1, k):
        target = rng.random((r, trials))  # fraction of the potential
        cum = np.cumsum(closest, axis=-1)
        # np.searchsorted(cum, target * potential) row by row (side="left"), as one search:
        # row i's normalised cumulative sums, shifted by i, are increasing over the batch
        with np.errstate(invalid="ignore", divide="ignore"):
            cum /= cum[:, -1:]
        cum = np.nan_to_num(cum, nan=0.0) + rows[:, None]
        ids = np.searchsorted(cum.ravel(), (target + rows[:, None]).ravel())
        ids = np.minimum(ids.reshape(r, trials) - rows[:, None] * s, s - 1)
        cand = x[rows[:, None], ids]  # (R, trials, 2)
        dist = np.minimum(sq_dist(cand), closest[:, None, :])  # (R, trials, S)
        pick = dist.sum(axis=-1).argmin(axis=-1)
        centres[:, c] = cand[rows, pick]
        closest = dist[rows, pick]
    return centres


def _nearest(scores: np.ndarray) -> np.ndarray:
    """argmin over axis 1 of (R, K, S), first index on ties, as int8 (R, S)."""
    k = scores.shape[1]
    if k == 2:
        return (scores[:, 1] < scores[:, 0]).view(np.int8)
    best = scores[:, 0]
    lab = np.zeros(best.shape, dtype=np.int8)
    for j in range(1, k):
        closer = scores[:, j] < best
        np.copyto(lab, np.int8(j), where=closer)
        if j < k - 1:
            best = np.minimum(best, scores[:, j])
    return lab


def _drop_finished(
    live: np.ndarray, rows: tuple[np.ndarray, ...]
) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """The mask ``live`` (R,) of the rows still iterating and the per-row arrays ``rows``
    (leading axis R), with the finished rows dropped once they are half of the batch or more
    (then the mask is all True); unchanged before that."""
    n_live = int(live.sum())
    if 2 * n_live > live.size:
        return live, rows
    return np.ones(n_live, dtype=bool), tuple(a[live] for a in rows)


def _kmeans(data: _Data, centres: np.ndarray, max_iter: int, rel_tol: float) -> np.ndarray:
    """Lloyd iterations from ``centres`` (R, K, 2); labels (R, S) int8 as scikit-learn's KMeans.

    Per row: stop when the labels repeat ("strict convergence") or the squared centre shift
    drops to ``rel_tol`` x the mean per-axis variance; in the second case the labels are
    recomputed from the final centres. Empty clusters keep their centre. Distances
    (|c|^2 - 2 c.x) and cluster sums are computed in float32, the centres kept in float64.
    """
    r, s = data.x.shape[:2]
    k = centres.shape[1]
    ar = np.arange(k, dtype=np.int8)[None, :, None]
    out = np.empty((r, s), dtype=np.int8)
    idx = np.arange(r)
    tol = rel_tol * 0.5 * (data.fsum[:, 0] + data.fsum[:, 2]) / s  # x is centred
    xt = data.ft[:, 3:6].astype(np.float32)  # (R, 3, S): x, y, 1
    xa = data.f[:, :, 3:6].astype(np.float32)  # (R, S, 3)
    ca = centres
    old = np.full((r, s), -1, dtype=np.int8)
    live = np.ones(r, dtype=bool)

    def labels_for(c: np.ndarray, xs: np.ndarray) -> np.ndarray:
        cw = np.concatenate([-2.0 * c, (c * c).sum(axis=-1, keepdims=True)], axis=-1)
        return _nearest(cw.astype(np.float32) @ xs)

    for it in range(max_iter):
        lab = labels_for(ca, xt)  # (Ra, S)
        sums = (lab[:, None, :] == ar).astype(np.float32) @ xa  # (Ra, K, 3)
        cnt = sums[..., 2:]
        new = np.where(cnt > 0, sums[..., :2] / np.maximum(cnt, 1.0), ca)
        shift = ((new - ca) ** 2).sum(axis=(1, 2))
        strict = (lab == old).all(axis=-1)
        fin = live & (strict | (shift <= tol) | (it == max_iter - 1))
        ca, old = new, lab
        if not fin.any():
            continue
        loose = fin & ~strict
        if loose.any():
            lab[loose] = labels_for(ca[loose], xt[loose])
        out[idx[fin]] = lab[fin]
        live &= ~fin
        if not live.any():
            break
        live, (idx, ca, old, tol, xt, xa) = _drop_finished(live, (idx, ca, old, tol, xt, xa))
    return out


def _em(
    stats: np.ndarray, data: _Data, reg: float, tol: float, max_iter: int
) -> tuple[np.ndarray, np.ndarray]:
    """EM from ``stats`` (R, K, 6) until each row's mean log-likelihood changes by < ``tol``
    (scikit-learn's test: the likelihood is that of the parameters before the last M-step).
    Returns the final stats and whether each row converged."""
    r = stats.shape[0]
    out = stats.copy()
    conv = np.zeros(r, dtype=bool)
    idx = np.arange(r)
    live = np.ones(r, dtype=bool)
    f, ft, fsum, st = data.f, data.ft, data.fsum, stats
    prev = np.full(r, -np.inf)
    for it in range(1, max_iter + 1):
        resp, ll = _e_step(_weights_matrix(st, reg), ft, fsum)
        st = _next_stats(resp, f, fsum)
        met = np.abs(ll - prev) < tol
        prev = ll
        fin = live & (met | (it == max_iter))
        if not fin.any():
            continue
        out[idx[fin]] = st[fin]
        conv[idx[fin]] = met[fin]
        live &= ~fin
        if not live.any():
            break
        live, (idx, st, prev, f, ft, fsum) = _drop_finished(live, (idx, st, prev, f, ft, fsum))
    return out, conv
