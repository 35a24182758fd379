"""Numba kernels behind ``gmm.py`` and ``kde.py``: one point set at a time, single-threaded,
float64, no temporaries larger than a few (k, S) work buffers.

The GMM kernel runs, per point set, the same steps as the numpy implementation in ``gmm.py``
(k-means++ seeding from random numbers drawn beforehand by numpy, Lloyd k-means, EM with
scikit-learn's stopping rule, a final log-likelihood), so results agree with it to rounding;
unlike the numpy path it keeps k-means in float64 and takes the exponentials in float64
(as scikit-learn does).

Loops are written over the samples with the components outside, so that LLVM vectorises them
(AVX2 on the dev VM). The exponential is evaluated by ``_exp_nonpos`` (Cody-Waite reduction and
a degree-12 Taylor polynomial in Estrin's scheme, within 4 ulp of numpy's exp), which, unlike
a libm call, vectorises.
Functions that only sum carry the fast-math flag ``reassoc`` (sums may be reordered, i.e.
rounded differently); ``_exp_nonpos`` and the functions that call it only ``contract`` (fused
multiply-adds), since its rounding trick must not be reassociated.

Imported lazily by ``gmm.py`` (``numba`` is optional): the first use in a fresh process loads
the compiled machine code from numba's cache (``__pycache__``), or compiles it (seconds).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core.typing import Signature
from numba.extending import intrinsic

_FM = {"reassoc", "nsz", "contract"}  # fast-math flags of the pure summation kernels
_FM_EXP = {"contract"}  # functions calling _exp_nonpos: fused multiply-adds only, no reordering
_EPS = float(np.finfo(np.float64).eps)
_LOG_2PI = math.log(2.0 * math.pi)

# exp(x) = 2^n exp(r), x = n ln 2 + r, |r| <= ln(2) / 2
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # ln 2 rounded to 32 significant bits: n * _LN2_HI is exact
_LN2_LO = 1.90821492927058770002e-10  # ln 2 - _LN2_HI
_ROUNDER = 6755399441055744.0  # 1.5 * 2^52: t + _ROUNDER - _ROUNDER rounds t to an integer
_EXP_MIN = -700.0  # exp(-700) ~ 1e-304, still a normal float64
_F2, _F3, _F4, _F5, _F6, _F7 = (1.0 / math.factorial(i) for i in range(2, 8))
_F8, _F9, _F10, _F11, _F12 = (1.0 / math.factorial(i) for i in range(8, 13))
_LOG_CHUNK = 64  # samples whose (<= max_components) likelihood totals are multiplied before log


@intrinsic
def _bits_of(typingctx: object, value: types.Type) -> tuple[Signature, object]:
    """The IEEE-754 bit pattern of a float64, as an int64."""
    sig = types.int64(types.float64)

    def codegen(context: object, builder: ir.IRBuilder, signature: object, args: list) -> ir.Value:
        return builder.bitcast(args[0], ir.IntType(64))

    return sig, codegen


@intrinsic
def _float_of(typingctx: object, bits: types.Type) -> tuple[Signature, object]:
    """The float64 with the given bit pattern (an int64)."""
    sig = types.float64(types.int64)

    def codegen(context: object, builder: ir.IRBuilder, signature: object, args: list) -> ir.Value:
        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


@njit(cache=True, fastmath=_FM_EXP, error_model="numpy")
def _exp_nonpos(x: float) -> float:
    """exp(x) for x <= 0 (dimensionless); x below -700 is raised to -700. Relative error
    within 4 ulp; arithmetic only, so loops calling it vectorise."""
    x = max(x, _EXP_MIN)
    t = x * _LOG2E + _ROUNDER  # round(x / ln 2) in the low mantissa bits of t
    n = t - _ROUNDER
    r = (x - n * _LN2_HI) - n * _LN2_LO
    r2 = r * r  # Estrin's scheme: a short dependency chain, so vectorised loops pipeline
    r4 = r2 * r2
    p01 = 1.0 + r
    p23 = _F2 + _F3 * r
    p45 = _F4 + _F5 * r
    p67 = _F6 + _F7 * r
    p89 = _F8 + _F9 * r
    p1011 = _F10 + _F11 * r
    q0 = p01 + p23 * r2
    q1 = p45 + p67 * r2
    q2 = p89 + p1011 * r2
    p = (q0 + q1 * r4) + (q2 + _F12 * r4) * (r4 * r4)
    # 2^n: the exponent field n + 1023 taken from t's low bits (n in [-1010, 0])
    return p * _float_of((_bits_of(t) + 1023) << 52)


@njit(cache=True, fastmath=_FM_EXP, error_model="numpy")
def exp_nonpos_array(x: np.ndarray) -> np.ndarray:
    """``_exp_nonpos`` elementwise on a 1-D array (for tests)."""
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = _exp_nonpos(x[i])
    return out


# ----------------------------------------------------------------------------------------
# centring and moments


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
        fsum[r, 0] = a
        fsum[r, 1] = b
        fsum[r, 2] = c
        fsum[r, 3] = sx
        fsum[r, 4] = sy
        fsum[r, 5] = s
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
def _same_labels(a: np.ndarray, b: np.ndarray) -> bool:
    for i in range(a.size):
        if a[i] != b[i]:
            return False
    return True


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
def _label_stats(x: np.ndarray, y: np.ndarray, lab: np.ndarray, stats: np.ndarray) -> None:
    """stats (k, 6) of the hard assignment ``lab``."""
    for j in range(stats.shape[0]):
        a = b = c = sx = sy = n = 0.0
        for i in range(x.size):
            m = 1.0 if lab[i] == j else 0.0
            mx = m * x[i]
            my = m * y[i]
            a += mx * x[i]
            b += mx * y[i]
            c += my * y[i]
            sx += mx
            sy += my
            n += m
        stats[j, 0] = a
        stats[j, 1] = b
        stats[j, 2] = c
        stats[j, 3] = sx
        stats[j, 4] = sy
        stats[j, 5] = n


@njit(cache=True, error_model="numpy")
def _log_weights(stats: np.ndarray, reg: float, w: np.ndarray) -> None:
    """w (k, 6) such that w_j . (x^2, xy, y^2, x, y, 1) = log(pi_j N(x | mu_j, Sigma_j)), for the
    M-step on ``stats`` (as ``gmm._weights_matrix``)."""
    k = stats.shape[0]
    total = 0.0
    for j in range(k):
        total += stats[j, 5] + 10.0 * _EPS
    for j in range(k):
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
    """stats (k, 6) weighted by the responsibilities e_ji / tot_i (``tot`` is overwritten)."""
    s = x.size
    for i in range(s):
        tot[i] = 1.0 / tot[i]
    for j in range(e.shape[0]):
        a = b = c = sx = sy = n = 0.0
        for i in range(s):
            r = e[j, i] * tot[i]
            rx = r * x[i]
            ry = r * y[i]
            a += rx * x[i]
            b += rx * y[i]
            c += ry * y[i]
            sx += rx
            sy += ry
            n += r
        stats[j, 0] = a
        stats[j, 1] = b
        stats[j, 2] = c
        stats[j, 3] = sx
        stats[j, 4] = sy
        stats[j, 5] = n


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
    k = stats.shape[0]
    total = 0.0
    for j in range(k):
        total += stats[j, 5] + 10.0 * _EPS
    for j in range(k):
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
        _label_stats(x, y, lab, hard)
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


# ----------------------------------------------------------------------------------------
# one Gaussian per point set (the k = 1 closed form) and the KDE


@njit(cache=True, error_model="numpy")
def gaussian_md(gt: np.ndarray, pts: np.ndarray, reg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """k = 1 fit in closed form for each point set pts (P, S, 2) [m]: mean (P, 2) [m], covariance
    (P, 2, 2) [m^2] (biased sample covariance + ``reg`` I, as ``gmm`` computes its k = 1 fit) and
    the classical Mahalanobis distance (P,) of gt (P, 2) [m] from it [std. deviations]."""
    p_n = pts.shape[0]
    px, py, offset, fsum = centre(pts)
    mean = np.empty((p_n, 2))
    cov = np.empty((p_n, 2, 2))
    md = np.empty(p_n)
    th = np.empty((1, 6))
    for p in range(p_n):
        _theta(fsum[p : p + 1], reg, th)
        mx = th[0, 1] + offset[p, 0]
        my = th[0, 2] + offset[p, 1]
        a, b, c = th[0, 3], th[0, 4], th[0, 5]
        mean[p, 0] = mx
        mean[p, 1] = my
        cov[p, 0, 0] = a
        cov[p, 0, 1] = b
        cov[p, 1, 0] = b
        cov[p, 1, 1] = c
        det = a * c - b * b
        vx = mx - gt[p, 0]
        vy = my - gt[p, 1]
        q = (c * vx * vx - 2.0 * b * vx * vy + a * vy * vy) / det
        md[p] = math.sqrt(max(q, 0.0))
    return mean, cov, md


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _kde_quad(
    gt_x: float,
    gt_y: float,
    pts: np.ndarray,
    ka: float,
    kb: float,
    kc: float,
    kdet: float,
    dx: np.ndarray,
    dy: np.ndarray,
    q: np.ndarray,
) -> None:
    """q_i = -d_i' K^-1 d_i / 2 for d_i = gt - sample i, kernel covariance K = [[ka, kb], [kb, kc]]
    [m^2] (dx, dy: work buffers)."""
    inv = 1.0 / kdet
    for i in range(q.size):
        dx[i] = gt_x - pts[i, 0]
        dy[i] = gt_y - pts[i, 1]
    for i in range(q.size):
        u = dx[i]
        v = dy[i]
        q[i] = -0.5 * ((kc * u * u - 2.0 * kb * u * v + ka * v * v) * inv)


@njit(cache=True, error_model="numpy")
def _max(a: np.ndarray) -> float:
    """max(a) of a non-empty array without NaN."""
    top = a[0]
    for i in range(1, a.size):
        top = max(top, a[i])
    return top


@njit(cache=True, fastmath=_FM_EXP, error_model="numpy")
def _exp_shifted(q: np.ndarray, top: float) -> None:
    """q <- exp(q - top), elementwise (no reassociation: ``_exp_nonpos`` is inlined)."""
    for i in range(q.size):
        q[i] = _exp_nonpos(q[i] - top)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _sum(a: np.ndarray) -> float:
    acc = 0.0
    for i in range(a.size):
        acc += a[i]
    return acc


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _sample_cov(pts: np.ndarray, dx: np.ndarray, dy: np.ndarray) -> tuple[float, float, float]:
    """Unbiased sample covariance (xx, xy, yy) [m^2] of pts (S, 2) [m] (dx, dy: work buffers)."""
    n = pts.shape[0]
    mx = 0.0
    my = 0.0
    for i in range(n):
        mx += pts[i, 0]
        my += pts[i, 1]
    mx /= n
    my /= n
    for i in range(n):
        dx[i] = pts[i, 0] - mx
        dy[i] = pts[i, 1] - my
    a = b = c = 0.0
    for i in range(n):
        a += dx[i] * dx[i]
        b += dx[i] * dy[i]
        c += dy[i] * dy[i]
    return a / (n - 1), b / (n - 1), c / (n - 1)


@njit(cache=True, error_model="numpy")
def kde_log_density(gt: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """log KDE(gt) [log m^-2] (P,) for ground truths gt (P, 2) and samples pts (P, S, 2), the
    kernel scipy's default (Scott); NaN where degenerate (S < 3, singular sample covariance),
    as ``kde._log_density``."""
    p_n, n = pts.shape[0], pts.shape[1]
    out = np.empty(p_n)
    for p in range(p_n):
        out[p] = np.nan
    if n < 3:
        return out
    f2 = n ** (-1.0 / 3.0)  # Scott's factor squared, d = 2
    q = np.empty(n)
    dx = np.empty(n)
    dy = np.empty(n)
    for p in range(p_n):
        a, b, c = _sample_cov(pts[p], dx, dy)
        det = a * c - b * b
        if not det > 1e-12 * (a + c) ** 2:
            continue
        ka, kb, kc, kdet = a * f2, b * f2, c * f2, det * f2 * f2
        _kde_quad(gt[p, 0], gt[p, 1], pts[p], ka, kb, kc, kdet, dx, dy, q)
        top = _max(q)
        _exp_shifted(q, top)
        out[p] = top + math.log(_sum(q)) - math.log(n) - _LOG_2PI - 0.5 * math.log(kdet)
    return out
