"""Fast numpy sampling of one scene with a Social-Implicit model (inference only).

The environment forecasts the whole scene every 0.4 s, so this is its hot path. It computes
the same maths as :meth:`SocialImplicit.forward` (tested against it) with three rewrites:

* **Noise factored out of layer 1.** The noise ``sigma * eps_k`` is one 2-vector per sample,
  shared by every agent and observed step, and layer 1 is affine, so its noise part is
  ``eps_k @ G[type]`` with ``G`` (2, 64) summed off the layer-1 matrix; ``type`` says which of
  the agent's neighbour columns exist (interior, first, last or only agent). Layer 1 then runs
  once per agent instead of once per (agent, sample): 24x fewer multiply-adds.
* **Cumulative sum folded into layer 2.** Positions are the cumulative sum of the predicted
  displacements, a linear map, so layer 2's matrix is multiplied by it once.
* **numpy throughout**: the per-call overhead of ~30 small torch operations was most of the
  cost at the env's sizes (N <= 100 agents, S = 20).

Shapes: relative histories ``rel`` (N, T_o, 2) [m per 0.4 s], noise ``eps`` (S, 2) standard
normal, zones (N,); output (N, T_p, S, 2) float32 positions [m] relative to the last observed
position.
"""

from __future__ import annotations

import numpy as np

from predictor.history import DT
from predictor.model import ZONE_EDGES, SocialImplicit

# neighbour-column types of an agent inside its zone's sub-scene
_INTERIOR, _FIRST, _LAST, _ONLY = 0, 1, 2, 3
_FIRST_ROW = np.zeros(1, dtype=np.int64)  # the sub-scenes of one scene begin at row 0
#: many scenes are sampled in groups of whole scenes of about this many agents: the layer-2
#: inputs of one group, (agents, S, 64) float32, stay in the CPU's caches
CHUNK_AGENTS = 192


class SceneSampler:
    """Snapshot of a model's weights as numpy matrices, and the sampling maths.

    The snapshot is taken at construction: build a new one after changing the model.
    """

    def __init__(self, model: SocialImplicit) -> None:
        w1, b1, w2, b2 = (m.detach().double().numpy() for m in model.column_matrices())
        self.t_obs, self.t_pred, self.p = model.t_obs, model.t_pred, model.p
        self.zones = model.zones
        f = self.p * self.t_obs
        self.sigmas = model.noise_scales().detach().double().numpy()  # (Z,) noise_w * sigma
        self.w1 = w1.astype(np.float32)  # (Z, 3f, 4f)
        self.b1 = b1.astype(np.float32)  # (Z, 4f)
        # layer 2 followed by the cumulative sum over the T_p output steps ((t, p) columns)
        tp, p = self.t_pred, self.p
        cum = np.kron(np.triu(np.ones((tp, tp))), np.eye(p))  # (tp*p, tp*p): out_t = sum_{t'<=t}
        self.w2 = (w2 @ cum).astype(np.float32)  # (Z, 4f, tp*p)
        self.b2 = (b2 @ cum).astype(np.float32)
        # noise part of layer 1 per neighbour type: rows of W1 for column j, summed over t
        g = w1.reshape(-1, 3, p, self.t_obs, 4 * f).sum(axis=3)  # (Z, 3 columns, P, 4f)
        self.column_noise = g.astype(np.float32)  # (Z, 3, P, 4f) left, own, right column
        self.noise_basis = np.stack(
            [g.sum(1), g[:, 1] + g[:, 2], g[:, 0] + g[:, 1], g[:, 1]], axis=1
        ).astype(np.float32)  # (Z, 4 types, P, 4f)

    def zone_of(self, rel: np.ndarray) -> np.ndarray:
        """Zone index (N,) of each agent, as :func:`predictor.model.zone_of`."""
        if self.zones == "reference":
            return np.zeros(rel.shape[0], dtype=np.int64)
        speed = np.sqrt((rel * rel).sum(-1)).max(-1) / np.float32(DT)  # [m/s]
        return np.searchsorted(np.asarray(ZONE_EDGES, dtype=rel.dtype), speed, side="right")

    def sample(
        self, rel: np.ndarray, eps: np.ndarray, origin: np.ndarray,
        noise_factor: np.ndarray | None = None, sizes: np.ndarray | None = None,
    ) -> np.ndarray:
        """Positions (N, T_p, S, 2) float32 [m]: ``origin`` (N, 2) [m] (each agent's last
        observed position) plus the predicted cumulative displacements.

        ``noise_factor`` (N,) multiplies each agent's input noise (None: 1 for everyone, the
        model as trained). ``sizes`` (E,): the agents are E independent scenes of these sizes,
        in order, ``eps`` (E, S, 2) their noise; each scene's samples are those of sampling it
        alone (None: one scene, ``eps`` (S, 2))."""
        n = rel.shape[0]
        eps = np.asarray(eps, dtype=np.float32)
        if sizes is None:
            sizes, eps = np.array([n]), eps[None]
        s = eps.shape[1]
        out = np.empty((n, self.t_pred, s, self.p), dtype=np.float32)
        if n == 0:
            return out
        if len(sizes) > 1 and n > CHUNK_AGENTS:  # whole scenes in groups of about CHUNK_AGENTS
            first = np.concatenate([[0], np.cumsum(sizes)])
            group = first[:-1] // CHUNK_AGENTS  # scenes starting in the same chunk go together
            for g in np.unique(group):
                scenes = np.flatnonzero(group == g)
                a, b = first[scenes[0]], first[scenes[-1] + 1]
                fac = None if noise_factor is None else noise_factor[a:b]
                out[a:b] = self._sample(rel[a:b], eps[scenes], origin[a:b], fac, sizes[scenes])
            return out
        return self._sample(rel, eps, origin, noise_factor, sizes, out)

    def _sample(
        self, rel: np.ndarray, eps: np.ndarray, origin: np.ndarray,
        noise_factor: np.ndarray | None, sizes: np.ndarray, out: np.ndarray | None = None,
    ) -> np.ndarray:
        """:meth:`sample` of scenes ``sizes`` in one pass (``eps`` (E, S, 2)), into ``out``."""
        n, s = rel.shape[0], eps.shape[1]
        if out is None:
            out = np.empty((n, self.t_pred, s, self.p), dtype=np.float32)
        x = np.ascontiguousarray(rel.transpose(0, 2, 1), dtype=np.float32).reshape(n, -1)
        origin = np.asarray(origin, dtype=np.float32)
        one = len(sizes) == 1
        scene = np.zeros(n, dtype=np.int64) if one else np.repeat(np.arange(len(sizes)), sizes)
        zone = self.zone_of(rel)
        kernels = numba_kernels()
        layer2_inputs = kernels.layer2_inputs if kernels else self._layer2_inputs
        scatter = kernels.scatter_positions if kernels else _scatter_positions
        f = self.p * self.t_obs
        for z in np.unique(zone):
            idx = np.flatnonzero(zone == z)  # each scene's sub-scene of the zone, in scene order
            fac = None if noise_factor is None else noise_factor[idx]
            starts = _FIRST_ROW if one else np.flatnonzero(np.diff(scene[idx], prepend=-1))
            h3 = layer2_inputs(*self._layer1(x[idx], eps, int(z), fac, scene[idx], starts))
            if len(starts) > 1:  # no neighbour columns across the sub-scenes' borders
                h3[starts[1:], :, :f] = 0.0
                h3[starts[1:] - 1, :, 2 * f : 3 * f] = 0.0
            o = (h3.reshape(-1, h3.shape[-1]) @ self.w2[z]).reshape(len(idx), s, -1)
            o += self.b2[z]
            scatter(o, origin[idx], idx, out)
        return out

    def _layer1(
        self, x: np.ndarray, eps: np.ndarray, z: int, factor: np.ndarray | None,
        scene: np.ndarray, starts: np.ndarray,
    ) -> tuple[np.ndarray, ...]:
        """Sub-scene inputs x (L, f) in (p, t) order, the agents of sub-scenes beginning at rows
        ``starts`` (scene ``scene`` (L,) of each, noise ``eps`` (E, S, 2) per scene) -> layer-1
        outputs without the noise (L, 4f), a table of noise parts (R, S, 4f) and each agent's
        row in it (L,).

        A sub-scene's table is its noise part per neighbour type (4 rows, read by the agent's
        type: interior, first, last or only agent), or with per-agent noise factors (not all 1)
        one row per agent (the left, own and right columns' noise scaled by their agents'
        factors)."""
        length, f = x.shape
        ends = (length,) if len(starts) == 1 else np.append(starts[1:], length)
        zero = np.zeros((1, f), dtype=np.float32)
        left = np.concatenate([zero, x[:-1]])
        right = np.concatenate([x[1:], zero])
        if len(starts) > 1:  # each sub-scene's first has no left, its last no right neighbour
            left[starts] = 0.0
            right[np.asarray(ends) - 1] = 0.0
        a = np.concatenate([left, x, right], axis=1) @ self.w1[z] + self.b1[z]
        sigma = np.float32(self.sigmas[z])
        if len(starts) == 1:  # one scene: its table as the model's single-scene sampling has it
            return a, *self._noise_table(eps[scene[0]], z, factor, sigma, length)
        return a, *self._noise_tables(eps, z, factor, sigma, scene, starts, ends)

    def _noise_table(
        self, e: np.ndarray, z: int, factor: np.ndarray | None, sigma: np.float32, length: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """One sub-scene's noise table and rows (see :meth:`_layer1`), noise ``e`` (S, 2)."""
        if factor is not None and not np.all(factor == 1.0):
            g = self.column_noise[z]  # (3 columns, P, 4f)
            fl = np.concatenate([[0.0], factor[:-1]]).astype(np.float32)
            fr = np.concatenate([factor[1:], [0.0]]).astype(np.float32)
            basis = (fl[:, None, None] * g[0] + factor.astype(np.float32)[:, None, None] * g[1]
                     + fr[:, None, None] * g[2])  # (L, P, 4f)
            noise = sigma * np.einsum("sp,lpf->lsf", e, basis)
            return np.ascontiguousarray(noise, dtype=np.float32), np.arange(length)
        kind = np.full(length, _INTERIOR)
        if length == 1:
            kind[0] = _ONLY
        else:
            kind[0], kind[-1] = _FIRST, _LAST
        return np.ascontiguousarray(sigma * (e @ self.noise_basis[z]), dtype=np.float32), kind

    def _noise_tables(
        self, eps: np.ndarray, z: int, factor: np.ndarray | None, sigma: np.float32,
        scene: np.ndarray, starts: np.ndarray, ends: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The noise table and rows of several sub-scenes (see :meth:`_layer1`) in two batched
        operations: the 4-row tables of those without noise factors, the per-agent rows of the
        others."""
        length = len(scene)
        sizes = ends - starts
        seg = np.repeat(np.arange(len(starts)), sizes)  # sub-scene of each row
        pos = np.arange(length) - starts[seg]  # row within its sub-scene
        kind = np.full(length, _INTERIOR)
        kind[pos == 0] = _FIRST
        kind[pos == sizes[seg] - 1] = _LAST
        kind[sizes[seg] == 1] = _ONLY
        if factor is None:
            plain = np.ones(len(starts), dtype=bool)
        else:
            off = factor != 1.0
            plain = ~np.logical_or.reduceat(off, starts)  # sub-scenes with every factor 1
        shared = np.flatnonzero(plain)
        parts, rows = [], np.empty(length, dtype=np.int64)
        count = 0
        if len(shared):  # (G, 4, S, 4f): each sub-scene's noise part per neighbour type
            table = sigma * (eps[scene[starts[shared]]][:, None] @ self.noise_basis[z][None])
            parts.append(table.reshape(-1, *table.shape[2:]))
            slot = np.full(len(starts), -1)
            slot[shared] = np.arange(len(shared))
            mine = plain[seg]
            rows[mine] = 4 * slot[seg[mine]] + kind[mine]
            count = 4 * len(shared)
        own = np.flatnonzero(~plain[seg])
        if len(own):  # per-agent rows: left, own and right columns' noise by their factors
            assert factor is not None
            g = self.column_noise[z]
            f32 = factor.astype(np.float32)
            fl = np.where(pos > 0, np.concatenate([[np.float32(0)], f32[:-1]]), 0).astype(np.float32)
            fr = np.where(pos < sizes[seg] - 1, np.concatenate([f32[1:], [np.float32(0)]]), 0
                          ).astype(np.float32)
            basis = (fl[own, None, None] * g[0] + f32[own, None, None] * g[1]
                     + fr[own, None, None] * g[2])  # (M, P, 4f)
            parts.append(sigma * (eps[scene[own]] @ basis))  # (M, S, 4f)
            rows[own] = count + np.arange(len(own))
        table = parts[0] if len(parts) == 1 else np.concatenate(parts)
        return np.ascontiguousarray(table, dtype=np.float32), rows

    @staticmethod
    def _layer2_inputs(a: np.ndarray, noise: np.ndarray, kind: np.ndarray) -> np.ndarray:
        """numpy version of the kernel's first half: layer-2 inputs (L, S, 4f)."""
        length, four_f = a.shape
        f = four_f // 4
        y = a[:, None, :] + noise[kind]  # (L, S, 4f)
        hg = np.maximum(y[..., :f], 0.0)
        hg += y[..., f : 2 * f]
        h3 = np.empty((length, noise.shape[1], four_f), dtype=np.float32)
        h3[:, :, f : 2 * f] = hg
        h3[0, :, :f] = 0.0
        h3[1:, :, :f] = hg[:-1]
        h3[-1, :, 2 * f : 3 * f] = 0.0
        h3[:-1, :, 2 * f : 3 * f] = hg[1:]
        np.maximum(y[..., 2 * f : 3 * f], 0.0, out=h3[..., 3 * f :])
        h3[..., 3 * f :] += y[..., 3 * f :]
        return h3


def _scatter_positions(o: np.ndarray, origin: np.ndarray, rows: np.ndarray, out: np.ndarray) -> None:
    """numpy version of the kernel of the same name: ``out[rows[n], t, k] = origin[n] +
    o[n, k, 2t:2t+2]`` for o (L, S, T_p * 2)."""
    length, s, m = o.shape
    pos = o.reshape(length, s, m // 2, 2) + origin[:, None, None, :]
    out[rows] = pos.transpose(0, 2, 1, 3)


USE_NUMBA = True  # False selects the numpy path (tests compare the two)


def numba_kernels():  # the numba kernels module, or None (disabled or numba missing)
    if not USE_NUMBA:
        return None
    try:
        from predictor import _sampler_kernel
    except ImportError:
        return None
    return _sampler_kernel
