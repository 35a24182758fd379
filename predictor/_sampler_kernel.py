"""numba kernels of :class:`predictor.sampler.SceneSampler`: the per-(agent, sample) parts
around layer 2's matrix product (which stays with BLAS).

``layer2_inputs`` fuses the noise addition, both ReLU branches and the neighbour columns into
one pass; ``scatter_positions`` writes layer 2's (L, S, T_p * 2) output in the (N, T_p, S, 2)
layout plus each agent's origin. numpy needs ~15 operations on (L, S, 64) temporaries and a
strided transpose for the same (several times slower at the env's sizes). Compiled on first
use and cached on disk (``cache=True``).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, fastmath=True, boundscheck=False)
def layer2_inputs(a: np.ndarray, noise: np.ndarray, kind: np.ndarray) -> np.ndarray:
    """Layer-1 outputs without noise ``a`` (L, 4f), noise part per neighbour type ``noise``
    (4, S, 4f) and types ``kind`` (L,) -> layer-2 inputs (L, S, 4f): global features of the
    left, own and right columns, then the local features."""
    length, four_f = a.shape
    f = four_f // 4
    s = noise.shape[1]
    zero = np.float32(0.0)
    h = np.zeros((length, s, four_f), dtype=np.float32)
    for n in range(length):
        an = a[n]
        nz = noise[kind[n]]
        for k in range(s):
            e = nz[k]
            for j in range(f):
                g = max(an[j] + e[j], zero) + an[f + j] + e[f + j]
                h[n, k, f + j] = g
                if n + 1 < length:
                    h[n + 1, k, j] = g  # left neighbour of agent n + 1
                if n > 0:
                    h[n - 1, k, 2 * f + j] = g  # right neighbour of agent n - 1
                h[n, k, 3 * f + j] = max(an[2 * f + j] + e[2 * f + j], zero) + an[3 * f + j] + e[3 * f + j]
    return h


@njit(cache=True, fastmath=True, boundscheck=False)
def scatter_positions(o: np.ndarray, origin: np.ndarray, rows: np.ndarray, out: np.ndarray) -> None:
    """``out[rows[n], t, k] = origin[n] + o[n, k, 2t:2t+2]`` for o (L, S, T_p * 2)."""
    length, s, m = o.shape
    for n in range(length):
        r = rows[n]
        ox, oy = origin[n, 0], origin[n, 1]
        for t in range(m // 2):
            for k in range(s):
                out[r, t, k, 0] = o[n, k, 2 * t] + ox
                out[r, t, k, 1] = o[n, k, 2 * t + 1] + oy


@njit(cache=True, boundscheck=False)  # no fastmath: the numpy path's float32 operations, in order
def recentre(out: np.ndarray, idx: np.ndarray, w: np.ndarray, last: np.ndarray, vel: np.ndarray,
             lead: np.ndarray) -> None:
    """In place, for each agent ``idx[m]`` of the samples ``out`` (N, T, S, 2) [m]: add ``w[m]``
    x (its constant-velocity path ``last[m] + vel[m] x lead`` - the samples' mean) to every
    sample. The mean sums the samples in order, as numpy's ``mean(axis=2)`` does, so the result
    equals :meth:`predictor.inference.Forecaster.predict`'s numpy path bit for bit."""
    n_t, n_s = out.shape[1], out.shape[2]
    count = np.float32(n_s)
    for m in range(idx.shape[0]):
        i = idx[m]
        for t in range(n_t):
            for k in range(2):
                acc = out[i, t, 0, k]
                for s in range(1, n_s):
                    acc += out[i, t, s, k]
                step = w[m] * ((last[m, k] + vel[m, k] * lead[t]) - acc / count)
                for s in range(n_s):
                    out[i, t, s, k] += step


@njit(cache=True, boundscheck=False)  # no fastmath: the numpy path's float32 operations, in order
def corrections(out: np.ndarray, w: np.ndarray, last: np.ndarray, vel: np.ndarray, lead: np.ndarray,
                offsets: np.ndarray, std: np.ndarray, fast: np.ndarray, fast_c: np.ndarray,
                crowd: np.ndarray, crowd_c: np.ndarray, origin: np.ndarray) -> None:
    """In place, the shipped forecaster's corrections of the samples ``out`` (N, T, S, 2) [m],
    agent by agent in :meth:`predictor.inference.Forecaster.predict`'s order: recentring by
    ``w`` (N,) (agents with ``w > 0``; path ``last + vel x lead``, as :func:`recentre`), the
    velocity noise ``offsets`` (N, S, 2) x ``std`` (N,) [m/s] x lead (agents with ``std > 0``;
    no term when ``offsets`` is empty), then the displacements from ``origin`` (N, 2) [m] scaled
    by ``fast_c`` where ``fast`` and by ``crowd_c`` where ``crowd``. Every value equals the numpy
    path's bit for bit (the same float32 operations in the same order). ``out`` and
    ``offsets`` are C-contiguous: each (S, 2) block is read as one row of 2S values."""
    n, n_t, n_s = out.shape[0], out.shape[1], out.shape[2]
    m = 2 * n_s
    count = np.float32(n_s)
    noise = offsets.shape[0] > 0
    flat = out.reshape(n, n_t, m)
    offs = offsets.reshape(offsets.shape[0], m)
    acc = np.empty(2 * n_t, dtype=np.float32)
    for i in range(n):
        if w[i] > 0:
            for t in range(n_t):
                acc[2 * t] = flat[i, t, 0]
                acc[2 * t + 1] = flat[i, t, 1]
            for s in range(1, n_s):
                for t in range(n_t):
                    acc[2 * t] += flat[i, t, 2 * s]
                    acc[2 * t + 1] += flat[i, t, 2 * s + 1]
            for t in range(n_t):
                sx = w[i] * ((last[i, 0] + vel[i, 0] * lead[t]) - acc[2 * t] / count)
                sy = w[i] * ((last[i, 1] + vel[i, 1] * lead[t]) - acc[2 * t + 1] / count)
                row = flat[i, t]
                for s in range(n_s):
                    row[2 * s] += sx
                    row[2 * s + 1] += sy
        if noise and std[i] > 0:
            sd = std[i]
            o = offs[i]
            for t in range(n_t):
                lt = lead[t]
                row = flat[i, t]
                for j in range(m):
                    row[j] += (o[j] * sd) * lt
        for flag, c in ((fast[i], fast_c[i]), (crowd[i], crowd_c[i])):
            if flag:
                ox, oy = origin[i, 0], origin[i, 1]
                for t in range(n_t):
                    row = flat[i, t]
                    for s in range(n_s):
                        row[2 * s] = ox + (row[2 * s] - ox) * c
                        row[2 * s + 1] = oy + (row[2 * s + 1] - oy) * c
