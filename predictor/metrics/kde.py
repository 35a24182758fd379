"""KDE negative log-likelihood of the ground truth under the samples (Trajectron++ style) [nats].

Per point, a Gaussian KDE of the S samples with scipy's defaults (``scipy.stats.gaussian_kde``:
kernel covariance = unbiased sample covariance x Scott's factor^2, factor = S^(-1/6) in 2-D),
evaluated at the ground truth; the log-density is clipped from below at ``clip``
(:data:`KDE_CLIP`, -20) and
negated. Vectorised over points (a logsumexp over samples), no per-point scipy object.

Degenerate points -- S < 3, or samples on a line or a single location (the sample covariance
is singular, det <= 1e-12 trace^2), where scipy's KDE raises -- have no density; they are left
out of the average (the published evaluation skips points with at most two distinct samples,
but divides by the count including them). If every valid point is degenerate the NLL is
undefined and ``ValueError`` is raised.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from scipy.special import logsumexp

from ._backend import kernels
from ._inputs import prepare, scatter, scene_chunks

KDE_CLIP = -20.0  #: [nats] the log-density floor of the KDE NLL (every site that clips uses this)
CHUNK_SAMPLES = 1 << 21  # points x samples per chunk

_LOG_2PI = math.log(2.0 * math.pi)


def _log_density(gt: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """log KDE(gt) (P,) for ground truths (P, 2) and samples (P, S, 2); NaN if degenerate."""
    kern = kernels()
    if kern is not None:
        return kern.kde_log_density(np.ascontiguousarray(gt), np.ascontiguousarray(pts))
    n = pts.shape[1]
    out = np.full(len(gt), np.nan)
    if n < 3:
        return out
    mu = pts.mean(axis=1, keepdims=True)
    d = pts - mu
    a = np.einsum("ps,ps->p", d[..., 0], d[..., 0]) / (n - 1)
    b = np.einsum("ps,ps->p", d[..., 0], d[..., 1]) / (n - 1)
    c = np.einsum("ps,ps->p", d[..., 1], d[..., 1]) / (n - 1)
    det = a * c - b * b
    ok = det > 1e-12 * (a + c) ** 2
    if not ok.any():
        return out
    f2 = n ** (-1.0 / 3.0)  # Scott's factor squared, d = 2
    ka, kb, kc, kdet = a[ok] * f2, b[ok] * f2, c[ok] * f2, det[ok] * f2 * f2
    diff = gt[ok][:, None, :] - pts[ok]  # (P', S, 2)
    dx, dy = diff[..., 0], diff[..., 1]
    quad = (kc[:, None] * dx * dx - 2.0 * kb[:, None] * dx * dy + ka[:, None] * dy * dy) / kdet[:, None]
    out[ok] = logsumexp(-0.5 * quad, axis=1) - math.log(n) - _LOG_2PI - 0.5 * np.log(kdet)
    return out


def kde_log_density(gt: np.ndarray, samples: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Unclipped log KDE density [log m^-2] of each ground-truth point, shaped (T, N) or
    (B, T, N); NaN at masked-out agents and at degenerate points."""
    out = []
    for gc, sc_, mc in scene_chunks(gt, samples, mask):  # large batches: a few scenes at a time
        sc = prepare(gc, sc_, mc, (None, 2), require_valid=False)
        pm = sc.point_mask
        g, pts = sc.at_points(sc.gt), sc.at_points(sc.other)
        step = max(1, CHUNK_SAMPLES // pts.shape[1])
        logp = [_log_density(g[i : i + step], pts[i : i + step]) for i in range(0, len(g), step)]
        out.append(scatter(np.concatenate(logp) if logp else np.empty(0), pm, np.nan))
        batched = sc.batched
    full = np.concatenate(out)
    return full if batched else full[0]


def kde_nll(
    gt: np.ndarray,
    samples: np.ndarray,
    mask: np.ndarray | None = None,
    clip: float = KDE_CLIP,
    *,
    reduction: Literal["scene", "point"] = "scene",
) -> float:
    """KDE NLL [nats]: mean of -max(log KDE(gt), clip) over the non-degenerate valid points.

    Shapes as ``amd_amv``. For a batch, ``reduction="scene"`` (default, as the published
    evaluation) averages per scene and then over scenes; ``"point"`` pools all points.
    """
    if reduction not in ("scene", "point"):
        raise ValueError(f"reduction must be 'scene' or 'point', got {reduction!r}")
    logp = kde_log_density(gt, samples, mask)
    if logp.ndim == 2:
        logp = logp[None]
    if not np.isfinite(logp).any():
        raise ValueError(
            "KDE NLL undefined: every valid point has degenerate samples "
            "(S < 3, identical or collinear samples)"
        )
    nll = -np.maximum(logp, clip) if clip is not None else -logp
    if reduction == "point":
        return float(np.nanmean(nll))
    per_scene = [np.nanmean(s) for s in nll if np.isfinite(s).any()]
    return float(np.mean(per_scene))
