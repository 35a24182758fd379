"""Numba GMM kernels behind ``gmm.py``: one point set at a time, single-threaded, float64, no
temporaries larger than a few (k, S) work buffers.

Per point set, the same steps as the numpy implementation in ``gmm.py`` (k-means++ seeding from
random numbers drawn beforehand by numpy, Lloyd k-means, EM with scikit-learn's stopping rule, a
final log-likelihood), so results agree with it to rounding; unlike the numpy path it keeps
k-means in float64 and takes the exponentials in float64 (as scikit-learn does). Loops are
written over the samples with the components outside, so that LLVM vectorises them (AVX2 on the
dev VM); the exponential is :func:`._fastexp.exp_nonpos`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._fastexp import EPS as _EPS
from ._fastexp import FM as _FM
from ._fastexp import FM_EXP as _FM_EXP
from ._fastexp import LOG_2PI as _LOG_2PI
from ._fastexp import exp_nonpos as _exp_nonpos

_LOG_CHUNK = 64  # samples whose (<= max_components) likelihood totals are multiplied before log

# ----------------------------------------------------------------------------------------
# centring and moments


@njit(cache=True, error_model="numpy")
def _put_sums(out: np.ndarray, a: float, b: float, c: float, sx: float, sy: float, n: float) -> None:
    """out (6,) = the feature sums of (x^2, xy, y^2, x, y, 1), in that order."""
    out[0] = a
    out[1] = b
    out[2] = c
    out[3] = sx
    out[4] = sy
    out[5] = n


@njit(cache=True, fastmath=_FM, error_model="numpy")
def centre(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Point sets (R, S, 2) [m] -> centred coordinates x, y (R, S) [m], their offsets (R, 2)
    [m] (the sample means) and the feature sums (R, 6) of (x^2, xy, y^2, x, y, 1) [m^2, m, 1]."""
    rows, s = pts.shape[0], pts.shape[1]
    px = np.empty((rows, s))
    py = np.empty((rows, s))
    offset = np.empty((rows, 2))
    fsum = np.empty((rows, 6))
    for r in range(rows):
        mx = 0.0
        my = 0.0
        for i in range(s):
            mx += pts[r, i, 0]
            my += pts[r, i, 1]
        mx /= s
        my /= s
        a = b = c = sx = sy = 0.0
        for i in range(s):
            x = pts[r, i, 0] - mx
            y = pts[r, i, 1] - my
            px[r, i] = x
            py[r, i] = y
            a += x * x
            b += x * y
            c += y * y
            sx += x
            sy += y
        offset[r, 0] = mx
        offset[r, 1] = my
        _put_sums(fsum[r], a, b, c, sx, sy, s)
    return px, py, offset, fsum


# ----------------------------------------------------------------------------------------
# k-means++ and Lloyd on one point set (x, y: (S,) centred coordinates [m])


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _sq_dist(x: np.ndarray, y: np.ndarray, xx: np.ndarray, cx: float, cy: float, out: np.ndarray) -> None:
    """out = max(|p|^2 - 2 p.c + |c|^2, 0) [m^2] for the samples p (scikit-learn's expansion)."""
    cc = cx * cx + cy * cy
    ax = -2.0 * cx
    ay = -2.0 * cy
    for i in range(x.size):
        out[i] = max(xx[i] + (ax * x[i] + ay * y[i] + cc), 0.0)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _min_into_sum(a: np.ndarray, b: np.ndarray) -> float:
    """a = min(a, b) elementwise; returns sum(a)."""
    acc = 0.0
    for i in range(a.size):
        v = min(a[i], b[i])
        a[i] = v
        acc += v
    return acc


@njit(cache=True, error_model="numpy")
def _search_left(cum: np.ndarray, value: float) -> int:
    """numpy.searchsorted(cum, value, side="left") for increasing ``cum``."""
    lo, hi = 0, cum.size
    while lo < hi:
        mid = (lo + hi) // 2
        if cum[mid] < value:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, error_model="numpy")
def _kmeans_plusplus(
    x: np.ndarray,
    y: np.ndarray,
    xx: np.ndarray,
    first: int,
    targets: np.ndarray,
    centres: np.ndarray,
    closest: np.ndarray,
    cand: np.ndarray,
    cum: np.ndarray,
) -> None:
    """Greedy k-means++ (scikit-learn's): centres (k, 2) [m] from sample ``first`` and, for
    each further centre, ``trials`` candidates at the fractions ``targets`` (k - 1, trials) of
    the cumulative D^2 potential; the lowest-potential candidate wins (first on ties)."""
    s = x.size
    k = centres.shape[0]
    trials = targets.shape[1]
    centres[0, 0] = x[first]
    centres[0, 1] = y[first]
    _sq_dist(x, y, xx, x[first], y[first], closest)
    for c in range(1, k):
        acc = 0.0
        for i in range(s):  # sequential, as numpy.cumsum
            acc += closest[i]
            cum[i] = acc
        total = cum[s - 1]
        best_pot = np.inf
        best_t = 0
        for t in range(trials):
            frac = targets[c - 1, t]
            if total > 0.0:  # as scikit-learn: searchsorted(cumsum(D^2), u * potential)
                idx = _search_left(cum, frac * total)
            else:  # zero potential (every sample on a centre): the numpy path picks the last
                idx = 0 if frac <= 0.0 else s - 1
            idx = min(idx, s - 1)
            row = cand[t]
            _sq_dist(x, y, xx, x[idx], y[idx], row)
            pot = _min_into_sum(row, closest)
            if pot < best_pot:
                best_pot = pot
                best_t = t
                centres[c, 0] = x[idx]
                centres[c, 1] = y[idx]
        for i in range(s):
            closest[i] = cand[best_t, i]


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _assign(x: np.ndarray, y: np.ndarray, centres: np.ndarray, lab: np.ndarray, best: np.ndarray) -> None:
    """lab = nearest centre (first on ties) by |c|^2 - 2 c.p, best its score [m^2]."""
    k = centres.shape[0]
    ax = -2.0 * centres[0, 0]
    ay = -2.0 * centres[0, 1]
    cc = centres[0, 0] ** 2 + centres[0, 1] ** 2
    for i in range(x.size):
        best[i] = ax * x[i] + ay * y[i] + cc
        lab[i] = 0
    for j in range(1, k):
        ax = -2.0 * centres[j, 0]
        ay = -2.0 * centres[j, 1]
        cc = centres[j, 0] ** 2 + centres[j, 1] ** 2
        for i in range(x.size):
            v = ax * x[i] + ay * y[i] + cc
            if v < best[i]:
                best[i] = v
                lab[i] = j


@njit(cache=True, error_model="numpy")
def _same_labels(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the label arrays a and b (S,) are equal."""
    for i in range(a.size):
        if a[i] != b[i]:
            return False
    return True


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _cluster_sums(x: np.ndarray, y: np.ndarray, lab: np.ndarray, sums: np.ndarray) -> None:
    """sums (k, 3): per cluster sum of x [m], sum of y [m] and the count."""
    for j in range(sums.shape[0]):
        sx = sy = n = 0.0
        for i in range(x.size):
            m = 1.0 if lab[i] == j else 0.0
            sx += m * x[i]
            sy += m * y[i]
            n += m
        sums[j, 0] = sx
        sums[j, 1] = sy
        sums[j, 2] = n


@njit(cache=True, error_model="numpy")
def _lloyd(
    x: np.ndarray,
    y: np.ndarray,
    centres: np.ndarray,
    max_iter: int,
    tol: float,
    lab: np.ndarray,
    old: np.ndarray,
    best: np.ndarray,
    sums: np.ndarray,
) -> None:
    """Lloyd iterations from ``centres`` (k, 2) [m], updated in place; final labels in ``lab``.

    Stops when the labels repeat, or the squared centre shift is <= ``tol`` [m^2] (then the
    labels are recomputed from the final centres), or after ``max_iter`` iterations. Empty
    clusters keep their centre."""
    k = centres.shape[0]
    for i in range(x.size):
        old[i] = -1
    for it in range(max_iter):
        _assign(x, y, centres, lab, best)
        _cluster_sums(x, y, lab, sums)
        shift = 0.0
        for j in range(k):
            n = sums[j, 2]
            if n > 0.0:
                nx = sums[j, 0] / n
                ny = sums[j, 1] / n
                shift += (nx - centres[j, 0]) ** 2 + (ny - centres[j, 1]) ** 2
                centres[j, 0] = nx
                centres[j, 1] = ny
        strict = _same_labels(lab, old)
        if strict or shift <= tol or it == max_iter - 1:
            if not strict:
                _assign(x, y, centres, lab, best)
            return
        for i in range(x.size):
            old[i] = lab[i]


# ----------------------------------------------------------------------------------------
# EM on one point set; stats (k, 6) are responsibility-weighted sums of (x^2, xy, y^2, x, y, 1)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _weighted_stats(x: np.ndarray, y: np.ndarray, r: np.ndarray, stats: np.ndarray) -> None:
    """stats (k, 6): per component j the sums over the samples i of r_ji (x_i^2, x_i y_i,
    y_i^2, x_i, y_i, 1), for the weights r (k, S) (responsibilities, or 0/1 memberships)."""
    for j in range(r.shape[0]):
        a = b = c = sx = sy = n = 0.0
        for i in range(x.size):
            rx = r[j, i] * x[i]
            ry = r[j, i] * y[i]
            a += rx * x[i]
            b += rx * y[i]
            c += ry * y[i]
            sx += rx
            sy += ry
            n += r[j, i]
        _put_sums(stats[j], a, b, c, sx, sy, n)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _label_stats(
    x: np.ndarray, y: np.ndarray, lab: np.ndarray, member: np.ndarray, stats: np.ndarray
) -> None:
    """stats (k, 6) of the hard assignment ``lab``; ``member`` (k, S) is overwritten with the
    0/1 memberships."""
    for j in range(member.shape[0]):
        for i in range(x.size):
            member[j, i] = 1.0 if lab[i] == j else 0.0
    _weighted_stats(x, y, member, stats)


@njit(cache=True, error_model="numpy")
def _total_count(stats: np.ndarray) -> float:
    """The sum over the components of their counts stats[j, 5] + 10 eps (the count each M-step
    uses, as scikit-learn's)."""
    total = 0.0
    for j in range(stats.shape[0]):
        total += stats[j, 5] + 10.0 * _EPS
    return total


@njit(cache=True, error_model="numpy")
def _log_weights(stats: np.ndarray, reg: float, w: np.ndarray) -> None:
    """w (k, 6) such that w_j . (x^2, xy, y^2, x, y, 1) = log(pi_j N(x | mu_j, Sigma_j)), for the
    M-step on ``stats`` (as ``gmm._weights_matrix``)."""
    total = _total_count(stats)
    for j in range(stats.shape[0]):
        nk = stats[j, 5] + 10.0 * _EPS
        inv = 1.0 / nk
        mx = stats[j, 3] * inv
        my = stats[j, 4] * inv
        cxx = stats[j, 0] * inv - mx * mx + reg
        cxy = stats[j, 1] * inv - mx * my
        cyy = stats[j, 2] * inv - my * my + reg
        det = cxx * cyy - cxy * cxy
        if reg <= 1e-12:  # rounding of E[x^2] - E[x]^2 for a cluster of identical points
            cxx = max(cxx, reg)
            cyy = max(cyy, reg)
            det = max(cxx * cyy - cxy * cxy, 1e-300)
        inv_det = 1.0 / det
        p11 = cyy * inv_det
        q12 = cxy * inv_det  # minus the off-diagonal precision
        p22 = cxx * inv_det
        pmx = p11 * mx - q12 * my
        pmy = p22 * my - q12 * mx
        w[j, 0] = -0.5 * p11
        w[j, 1] = q12
        w[j, 2] = -0.5 * p22
        w[j, 3] = pmx
        w[j, 4] = pmy
        w[j, 5] = math.log(nk * (math.sqrt(inv_det) / total)) - (0.5 * (mx * pmx + my * pmy) + _LOG_2PI)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _log_densities(x: np.ndarray, y: np.ndarray, w: np.ndarray, d: np.ndarray) -> None:
    """d (k, S): log(pi_j N(x_i | mu_j, Sigma_j)) [nats] from the log-weight matrix w (k, 6)."""
    for j in range(w.shape[0]):
        a, b, c, ex, ey, g = w[j, 0], w[j, 1], w[j, 2], w[j, 3], w[j, 4], w[j, 5]
        for i in range(x.size):
            xi = x[i]
            yi = y[i]
            d[j, i] = (a * xi + b * yi + ex) * xi + (c * yi + ey) * yi + g


@njit(cache=True, fastmath=_FM_EXP, error_model="numpy")
def _exponentiate(d: np.ndarray, top: np.ndarray, tot: np.ndarray) -> None:
    """Per sample i: top_i = max_j d_ji, d_ji <- exp(d_ji - top_i), tot_i = sum_j d_ji (>= 1).
    No reassociation here (``_exp_nonpos`` is inlined)."""
    k, s = d.shape[0], d.shape[1]
    for i in range(s):
        top[i] = d[0, i]
    for j in range(1, k):
        for i in range(s):
            top[i] = max(top[i], d[j, i])
    for i in range(s):
        tot[i] = 0.0
    for j in range(k):
        for i in range(s):
            e = _exp_nonpos(d[j, i] - top[i])
            d[j, i] = e
            tot[i] += e


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _log_likelihood(top: np.ndarray, tot: np.ndarray) -> float:
    """sum_i (top_i + log tot_i) [nats]; tot_i in [1, k], multiplied in chunks before the log."""
    s = top.size
    acc = 0.0
    for i in range(s):
        acc += top[i]
    for lo in range(0, s, _LOG_CHUNK):
        prod = 1.0
        for i in range(lo, min(s, lo + _LOG_CHUNK)):
            prod *= tot[i]
        acc += math.log(prod)
    return acc


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _m_step_stats(x: np.ndarray, y: np.ndarray, e: np.ndarray, tot: np.ndarray, stats: np.ndarray) -> None:
    """stats (k, 6) weighted by the responsibilities e_ji / tot_i (``e`` is normalised in place
    to them, ``tot`` overwritten)."""
    s = x.size
    for i in range(s):
        tot[i] = 1.0 / tot[i]
    for j in range(e.shape[0]):
        for i in range(s):
            e[j, i] = e[j, i] * tot[i]
    _weighted_stats(x, y, e, stats)


@njit(cache=True, error_model="numpy")
def _mean_log_likelihood(
    x: np.ndarray,
    y: np.ndarray,
    stats: np.ndarray,
    reg: float,
    w: np.ndarray,
    d: np.ndarray,
    top: np.ndarray,
    tot: np.ndarray,
) -> float:
    """E-step for the M-step on ``stats``: responsibilities (unnormalised) in d, their totals in
    tot; returns the mean log-likelihood per sample [nats]."""
    _log_weights(stats, reg, w)
    _log_densities(x, y, w, d)
    _exponentiate(d, top, tot)
    return _log_likelihood(top, tot) / x.size


@njit(cache=True, error_model="numpy")
def _em(
    x: np.ndarray,
    y: np.ndarray,
    stats: np.ndarray,
    reg: float,
    tol: float,
    max_iter: int,
    w: np.ndarray,
    d: np.ndarray,
    top: np.ndarray,
    tot: np.ndarray,
) -> tuple[float, bool]:
    """EM from ``stats`` (k, 6), updated in place, until the mean log-likelihood [nats] changes
    by < ``tol`` (scikit-learn's rule); returns the final parameters' mean log-likelihood and
    whether EM converged within ``max_iter`` iterations."""
    prev = -np.inf
    conv = False
    for _ in range(max_iter):
        ll = _mean_log_likelihood(x, y, stats, reg, w, d, top, tot)
        _m_step_stats(x, y, d, tot, stats)
        if abs(ll - prev) < tol:
            conv = True
            break
        prev = ll
    return _mean_log_likelihood(x, y, stats, reg, w, d, top, tot), conv


@njit(cache=True, error_model="numpy")
def _theta(stats: np.ndarray, reg: float, out: np.ndarray) -> None:
    """out (k, 6): weight, mean x, mean y [m], cov xx, xy, yy [m^2] (as ``gmm._theta_from_stats``)."""
    total = _total_count(stats)
    for j in range(stats.shape[0]):
        nk = stats[j, 5] + 10.0 * _EPS
        mx = stats[j, 3] / nk
        my = stats[j, 4] / nk
        out[j, 0] = nk / total
        out[j, 1] = mx
        out[j, 2] = my
        out[j, 3] = max(stats[j, 0] / nk - mx * mx + reg, reg)
        out[j, 4] = stats[j, 1] / nk - mx * my
        out[j, 5] = max(stats[j, 2] / nk - my * my + reg, reg)


@njit(cache=True, error_model="numpy")
def fit_components(
    px: np.ndarray,
    py: np.ndarray,
    rows: np.ndarray,
    k: int,
    first: np.ndarray,
    targets: np.ndarray,
    km_tol: np.ndarray,
    reg: float,
    tol: float,
    max_iter: int,
    km_max_iter: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fit k components to the point sets ``rows`` of the centred coordinates px, py (R, S) [m].

    ``first`` (n,) is each set's first k-means++ centre (a sample index), ``targets``
    (k - 1, n, trials) the uniform draws choosing the further candidates, ``km_tol`` (n,)
    [m^2] the Lloyd centre-shift tolerances. Returns theta (n, k, 6) (weight, mean [m],
    cov xx, xy, yy [m^2]), the mean log-likelihood per sample (n,) [nats], EM converged (n,)
    and valid (n,) (no k-means cluster empty; invalid sets are not fitted by EM)."""
    n = rows.size
    s = px.shape[1]
    trials = targets.shape[2]
    theta = np.empty((n, k, 6))
    ll = np.empty(n)
    conv = np.empty(n, dtype=np.bool_)
    ok = np.empty(n, dtype=np.bool_)
    xx = np.empty(s)
    closest = np.empty(s)
    cand = np.empty((trials, s))
    cum = np.empty(s)
    lab = np.empty(s, dtype=np.int64)
    old = np.empty(s, dtype=np.int64)
    best = np.empty(s)
    centres = np.empty((k, 2))
    sums = np.empty((k, 3))
    hard = np.empty((k, 6))
    stats = np.empty((k, 6))
    w = np.empty((k, 6))
    d = np.empty((k, s))
    top = np.empty(s)
    tot = np.empty(s)
    tg = np.empty((k - 1, trials))
    order = np.empty(k, dtype=np.int64)
    for q in range(n):
        x = px[rows[q]]
        y = py[rows[q]]
        for i in range(s):
            xx[i] = x[i] * x[i] + y[i] * y[i]
        for c in range(k - 1):
            for t in range(trials):
                tg[c, t] = targets[c, q, t]
        _kmeans_plusplus(x, y, xx, first[q], tg, centres, closest, cand, cum)
        _lloyd(x, y, centres, km_max_iter, km_tol[q], lab, old, best, sums)
        _label_stats(x, y, lab, d, hard)
        valid = True
        for j in range(k):
            valid = valid and hard[j, 5] > 0.0
        ok[q] = valid
        if not valid:  # rejected: not fitted
            ll[q] = -np.inf
            conv[q] = False
            for j in range(k):
                for f in range(6):
                    theta[q, j, f] = 0.0
            continue
        # the most populous cluster first (stable), as the numpy path
        for j in range(k):
            order[j] = j
        for j in range(1, k):
            m = order[j]
            i = j - 1
            while i >= 0 and hard[order[i], 5] < hard[m, 5]:
                order[i + 1] = order[i]
                i -= 1
            order[i + 1] = m
        for j in range(k):
            for f in range(6):
                stats[j, f] = hard[order[j], f]
        ll[q], conv[q] = _em(x, y, stats, reg, tol, max_iter, w, d, top, tot)
        _theta(stats, reg, theta[q])
    return theta, ll, conv, ok
