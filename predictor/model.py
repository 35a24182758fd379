"""Social-Implicit (Mohamed et al., ECCV 2022): Social-Zones routing agents to Social-Cells.

Tensors: observed relative displacements ``obs_rel`` (B, N, T_o=8, 2) [m per 0.4 s step] with
the first displacement 0, an agent mask (B, N), and the output displacements
(B, K, N, T_p=12, 2) [m per step] for K samples. Positions are the cumulative sum of the
displacements from the last observed position (:func:`displacements_to_positions`).

Each Social-Cell has a global stream (Conv2D over the scene tensor K x 2 x T_o x N, then a
temporal Conv2D treating the T_o steps as channels) and a local stream (the same with Conv1D,
per agent), fused as ``global_w * global + local_w * local``. The input gets
``noise_w * sigma_zone * eps`` added, ``eps`` ~ N(0, I_2) drawn once per (scene, sample) and
shared by every agent and step of that scene sample, as in the authors' code. ``noise_w``,
``global_w`` and ``local_w`` start at zero.

Zones (``zones=``):

* ``"paper"`` (default): maximum observed speed ``max_t |d_t| / 0.4 s`` [m/s] bucketed at
  0.01, 0.1 and 1.2 m/s, as the paper describes.
* ``"reference"``: every agent in cell 0. The authors' code assigned zones from the first
  observed displacement, which is always zero in this data format, so all agents went to
  cell 0 and cells 1-3 of the released checkpoints were never trained (their scalar weights
  are exactly zero). Use this to run the official checkpoints.

Agents of one zone form their own sub-scene for the global stream (the cell sees only them,
in their scene order), exactly like the authors' per-zone slicing; scenes of a batch are
zero padded and masked so that batching does not change any result.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn

from predictor.history import DT

ZONE_EDGES = (0.01, 0.1, 1.2)  # [m/s] upper edges of zones 0, 1, 2 (zone 3 is above 1.2 m/s)
NOISE_SIGMAS = (0.05, 1.0, 4.0, 8.0)  # zone noise std (paper's zone table)
NOISE_SIGMAS_ETH = (0.175, 1.5, 4.0, 8.0)  # the ETH split's own sigmas
ZoneMode = Literal["paper", "reference"]


def noise_sigmas_for(split: str) -> tuple[float, ...]:
    """The zone noise standard deviations of the paper's table for ``split``."""
    return NOISE_SIGMAS_ETH if split == "eth" else NOISE_SIGMAS


class LocalStream(nn.Module):
    """Per-agent stream: Conv1D spatial (2->2, k3 p1) + ReLU + 1x1 residual, then Conv1D
    temporal (T_o->T_p, k3 p1) + 1x1 residual. Parameter names match the official ``ped.*``."""

    def __init__(self, p: int = 2, t_obs: int = 8, t_pred: int = 12) -> None:
        super().__init__()
        self.feat = nn.Conv1d(p, p, 3, padding=1)
        self.highway_input = nn.Conv1d(p, p, 1, padding=0)
        self.highway = nn.Conv1d(t_obs, t_pred, 1, padding=0)
        self.tpcnn = nn.Conv1d(t_obs, t_pred, 3, padding=1)


class SocialCell(nn.Module):
    """One Social-Cell (Table "Social-Cell configuration"); names match the official files."""

    def __init__(self, p: int = 2, t_obs: int = 8, t_pred: int = 12) -> None:
        super().__init__()
        self.noise_w = nn.Parameter(torch.zeros(1))
        self.global_w = nn.Parameter(torch.zeros(1))
        self.local_w = nn.Parameter(torch.zeros(1))
        self.feat = nn.Conv2d(p, p, 3, padding=1)
        self.highway_input = nn.Conv2d(p, p, 1, padding=0)
        self.highway = nn.Conv2d(t_obs, t_pred, 1, padding=0)
        self.tpcnn = nn.Conv2d(t_obs, t_pred, 3, padding=1)
        self.ped = LocalStream(p, t_obs, t_pred)


def zone_of(obs_rel: torch.Tensor, mode: ZoneMode = "paper") -> torch.Tensor:
    """Zone index (..., N) int64 of every agent from its observed displacements (..., N, T, 2)."""
    if mode == "reference":
        return torch.zeros(obs_rel.shape[:-2], dtype=torch.long, device=obs_rel.device)
    if mode != "paper":
        raise ValueError(f"zones must be 'paper' or 'reference', got {mode!r}")
    speed = torch.linalg.vector_norm(obs_rel, dim=-1).amax(dim=-1) / DT  # [m/s]
    edges = torch.tensor(ZONE_EDGES, dtype=speed.dtype, device=speed.device)
    return torch.bucketize(speed, edges, right=True)


class SocialImplicit(nn.Module):
    """Social-Implicit: ``len(noise_sigmas)`` Social-Cells, one per speed zone (5,836 params)."""

    def __init__(
        self,
        noise_sigmas: Sequence[float] = NOISE_SIGMAS,
        zones: ZoneMode = "paper",
        p: int = 2,
        t_obs: int = 8,
        t_pred: int = 12,
    ) -> None:
        super().__init__()
        if zones not in ("paper", "reference"):
            raise ValueError(f"zones must be 'paper' or 'reference', got {zones!r}")
        if len(noise_sigmas) != len(ZONE_EDGES) + 1:
            raise ValueError(f"need {len(ZONE_EDGES) + 1} noise sigmas, got {len(noise_sigmas)}")
        self.zones: ZoneMode = zones
        self.p, self.t_obs, self.t_pred = p, t_obs, t_pred
        self.implicit_cells = nn.ModuleList(
            SocialCell(p, t_obs, t_pred) for _ in range(len(noise_sigmas))
        )
        self.register_buffer(
            "noise_sigmas", torch.tensor(list(noise_sigmas), dtype=torch.float32), persistent=False
        )
        self._cache: tuple[tuple, dict[str, torch.Tensor]] | None = None

    @property
    def num_zones(self) -> int:
        return len(self.implicit_cells)

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def noise_scales(self) -> torch.Tensor:
        """Effective noise std per zone, ``noise_w * sigma_zone`` (Z,) [m per step]."""
        return self.noise_sigmas * torch.cat([c.noise_w for c in self.implicit_cells])

    # -- stacked (grouped-convolution) weights of all cells -----------------------------------
    def _stacked(self) -> dict[str, torch.Tensor]:
        cells = self.implicit_cells
        use_cache = not torch.is_grad_enabled()
        key = tuple((p.data_ptr(), p._version, p.dtype) for p in self.parameters())
        if use_cache and self._cache is not None and self._cache[0] == key:
            return self._cache[1]

        def cat(get) -> torch.Tensor:
            return torch.cat([get(c) for c in cells], dim=0)

        w = {
            "g_feat_w": cat(lambda c: c.feat.weight),
            "g_feat_b": cat(lambda c: c.feat.bias),
            "g_hin_w": cat(lambda c: c.highway_input.weight),
            "g_hin_b": cat(lambda c: c.highway_input.bias),
            "g_tp_w": cat(lambda c: c.tpcnn.weight),
            "g_tp_b": cat(lambda c: c.tpcnn.bias),
            "g_hw_w": cat(lambda c: c.highway.weight),
            "g_hw_b": cat(lambda c: c.highway.bias),
            # Conv1d weights (out, in, k) used as Conv2d kernels (k x 1): same per-agent maths
            "l_feat_w": cat(lambda c: c.ped.feat.weight).unsqueeze(-1),
            "l_feat_b": cat(lambda c: c.ped.feat.bias),
            "l_hin_w": cat(lambda c: c.ped.highway_input.weight).unsqueeze(-1),
            "l_hin_b": cat(lambda c: c.ped.highway_input.bias),
            "l_tp_w": cat(lambda c: c.ped.tpcnn.weight).unsqueeze(-1),
            "l_tp_b": cat(lambda c: c.ped.tpcnn.bias),
            "l_hw_w": cat(lambda c: c.ped.highway.weight).unsqueeze(-1),
            "l_hw_b": cat(lambda c: c.ped.highway.bias),
            "global_w": cat(lambda c: c.global_w),
            "local_w": cat(lambda c: c.local_w),
        }
        if use_cache:
            self._cache = (key, {k: v.detach() for k, v in w.items()})
        return w

    def forward(
        self,
        obs_rel: torch.Tensor,
        mask: torch.Tensor | None = None,
        num_samples: int = 20,
        *,
        noise: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
        zone: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Future displacements (B, K, N, T_p, 2) [m/step] for ``obs_rel`` (B, N, T_o, 2).

        ``noise`` (B, K, 2) standard normal overrides the internal draw (from ``generator``);
        ``zone`` (B, N) overrides the zone assignment.
        """
        if obs_rel.ndim != 4 or obs_rel.shape[-2:] != (self.t_obs, self.p):
            raise ValueError(
                f"obs_rel must be (B, N, {self.t_obs}, {self.p}), got {tuple(obs_rel.shape)}"
            )
        b, n = obs_rel.shape[:2]
        k = int(noise.shape[1]) if noise is not None else int(num_samples)
        dtype, dev = obs_rel.dtype, obs_rel.device
        if mask is None:
            mask = torch.ones(b, n, dtype=torch.bool, device=dev)
        if noise is None:
            noise = torch.randn(b, k, self.p, generator=generator, dtype=dtype, device=dev)
        noise = noise.to(dtype)
        z_count = self.num_zones
        if n == 0 or b == 0:
            return obs_rel.new_zeros(b, k, n, self.t_pred, self.p)
        if zone is None:
            zone = zone_of(obs_rel, self.zones)
        zone = zone.clamp(0, z_count - 1)
        if not torch.is_grad_enabled():
            return self._forward_matmul(obs_rel, mask, noise, zone)
        return self._forward_conv(obs_rel, mask, noise, zone)

    def _sizes(self, obs_rel: torch.Tensor, noise: torch.Tensor) -> tuple:
        """(scenes B, agents N, samples K, dtype, device, zone count) of a forward call."""
        b, n = obs_rel.shape[:2]
        return b, n, noise.shape[1], obs_rel.dtype, obs_rel.device, self.num_zones

    def _forward_conv(
        self, obs_rel: torch.Tensor, mask: torch.Tensor, noise: torch.Tensor, zone: torch.Tensor
    ) -> torch.Tensor:
        """Convolution implementation (differentiable; used for training)."""
        b, n, k, dtype, dev, z_count = self._sizes(obs_rel, noise)

        # -- Social-Zones: every zone's agents form their own sub-scenes. All sub-scenes of the
        # batch are laid side by side along one agent axis with an empty (zero) column between
        # two scenes; kernels reach one column, so this equals zero padding at each scene edge.
        onehot = (zone.unsqueeze(-1) == torch.arange(z_count, device=dev)) & mask.unsqueeze(-1)
        counts = onehot.sum(dim=1)  # (B, Z)
        width = counts + (counts > 0).long()  # agents + one gap column
        offset = torch.cumsum(width, dim=0) - width  # (B, Z) first column of each sub-scene
        slot = torch.cumsum(onehot.long(), dim=1) - 1  # (B, N, Z) position inside the sub-scene
        length = max(int(width.sum(dim=0).max()), 1)
        bi, ni, zi = torch.nonzero(onehot, as_tuple=True)
        col = offset[bi, zi] + slot[bi, ni, zi]
        x = obs_rel.new_zeros(z_count, length, self.t_obs, self.p)
        x[zi, col] = obs_rel[bi, ni]
        cmask = torch.zeros(z_count, length, dtype=dtype, device=dev)
        cmask[zi, col] = 1.0
        scene_of = torch.zeros(z_count, length, dtype=torch.long, device=dev)
        scene_of[zi, col] = bi

        w = self._stacked()
        sig = self.noise_scales().to(dtype)  # (Z,)
        eps = noise.transpose(0, 1)[:, scene_of]  # (K, Z, L, P): each column its scene's draw
        xin = (x.unsqueeze(0) + sig.view(1, z_count, 1, 1, 1) * eps.unsqueeze(3)) * cmask.view(
            1, z_count, length, 1, 1
        )  # (K, Z, L, T, P); padding columns are zero again
        m = k
        v = xin.permute(0, 1, 4, 3, 2).reshape(m, z_count * self.p, self.t_obs, length)
        cm = cmask.view(1, z_count, 1, length)

        # global stream
        g = F.relu(F.conv2d(v, w["g_feat_w"], w["g_feat_b"], padding=1, groups=z_count))
        g = g + F.conv2d(v, w["g_hin_w"], w["g_hin_b"], groups=z_count)
        g = (g.view(m, z_count, self.p * self.t_obs, length) * cm).view(
            m, z_count, self.p, self.t_obs, length
        )
        g = g.transpose(2, 3).reshape(m, z_count * self.t_obs, self.p, length)
        g = F.conv2d(g, w["g_tp_w"], w["g_tp_b"], padding=1, groups=z_count) + F.conv2d(
            g, w["g_hw_w"], w["g_hw_b"], groups=z_count
        )  # (M, Z*T_p, P, L)

        # local stream (per agent: kernels run along T, then along P, never across agents)
        lo = F.relu(F.conv2d(v, w["l_feat_w"], w["l_feat_b"], padding=(1, 0), groups=z_count))
        lo = lo + F.conv2d(v, w["l_hin_w"], w["l_hin_b"], groups=z_count)
        lo = lo.view(m, z_count, self.p, self.t_obs, length).transpose(2, 3)
        lo = lo.reshape(m, z_count * self.t_obs, self.p, length)
        lo = F.conv2d(lo, w["l_tp_w"], w["l_tp_b"], padding=(1, 0), groups=z_count) + F.conv2d(
            lo, w["l_hw_w"], w["l_hw_b"], groups=z_count
        )

        shape = (m, z_count, self.t_pred, self.p, length)
        out = w["global_w"].view(1, z_count, 1, 1, 1) * g.view(shape) + w["local_w"].view(
            1, z_count, 1, 1, 1
        ) * lo.view(shape)
        res = out[:, zi, :, :, col]  # (A, K, T_p, P)
        full = obs_rel.new_zeros(b, n, k, self.t_pred, self.p)
        full[bi, ni] = res
        return full.transpose(1, 2)


    # -- inference: the two layers of every cell as dense per-column matrices ------------------
    @torch.no_grad()
    def column_matrices(self) -> tuple[torch.Tensor, ...]:
        """Per zone: layer 1 (Z, 48, 64) + bias (Z, 64) and layer 2 (Z, 64, 24) + bias (Z, 24).

        Layer 1 maps the (P x T_o) inputs of columns l-1, l, l+1 to the global spatial conv,
        its 1x1 residual, the local spatial conv and its residual at column l; layer 2 maps the
        global features of l-1, l, l+1 and the local features of l to the fused (T_p x P)
        output. They are read off the convolutions by probing them with unit inputs, so they
        match the conv implementation exactly. Cached until a parameter changes.
        """
        params = getattr(self, "_param_list", None)
        if params is None:
            params = self._param_list = list(self.parameters())
        key = (params[0].data_ptr(), params[0].dtype, *(q._version for q in params))
        cached = getattr(self, "_mat_cache", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        p, t, tp = self.p, self.t_obs, self.t_pred
        f = p * t
        dt = self.implicit_cells[0].feat.weight.dtype
        eye = torch.eye(3 * f, dtype=dt).view(3 * f, 3, p, t).permute(0, 2, 3, 1)  # (48,P,T,3)
        zero3 = torch.zeros(1, p, t, 3, dtype=dt)
        eye_mid = torch.eye(f, dtype=dt).view(f, p, t)
        zero1 = torch.zeros(1, p, t, dtype=dt)
        heye = torch.eye(3 * f, dtype=dt).view(3 * f, 3, p, t).permute(0, 3, 2, 1)  # (48,T,P,3)
        hzero = torch.zeros(1, t, p, 3, dtype=dt)
        leye = torch.eye(f, dtype=dt).view(f, p, t).transpose(1, 2)  # (16, T, P)
        lzero = torch.zeros(1, t, p, dtype=dt)
        w1s, b1s, w2s, b2s = [], [], [], []

        def lin(fn, basis, zero):  # linear part and bias of an affine map
            z0 = fn(zero)
            return fn(basis) - z0, z0

        for c in self.implicit_cells:
            cg, bg = lin(lambda x, c=c: c.feat(x)[..., 1], eye, zero3)
            rg, brg = lin(lambda x, c=c: c.highway_input(x)[..., 1], eye, zero3)
            cl, bl = lin(lambda x, c=c: c.ped.feat(x), eye_mid, zero1)
            rl, brl = lin(lambda x, c=c: c.ped.highway_input(x), eye_mid, zero1)
            pad = torch.zeros(f, f, dtype=dt)
            cl_full = torch.cat([pad, cl.reshape(f, f), pad], 0)  # only column l matters
            rl_full = torch.cat([pad, rl.reshape(f, f), pad], 0)
            w1 = torch.cat([cg.reshape(3 * f, f), rg.reshape(3 * f, f), cl_full, rl_full], 1)
            b1 = torch.cat([bg.reshape(f), brg.reshape(f), bl.reshape(f), brl.reshape(f)])
            g2, gb = lin(lambda x, c=c: (c.tpcnn(x) + c.highway(x))[..., 1], heye, hzero)
            l2, lb = lin(lambda x, c=c: c.ped.tpcnn(x) + c.ped.highway(x), leye, lzero)
            w2 = torch.cat(
                [c.global_w * g2.reshape(3 * f, tp * p), c.local_w * l2.reshape(f, tp * p)], 0
            )
            b2 = c.global_w * gb.reshape(tp * p) + c.local_w * lb.reshape(tp * p)
            w1s.append(w1)
            b1s.append(b1)
            w2s.append(w2)
            b2s.append(b2)
        mats = (torch.stack(w1s), torch.stack(b1s), torch.stack(w2s), torch.stack(b2s))
        self._mat_cache = (key, mats)
        return mats

    def _forward_matmul(
        self, obs_rel: torch.Tensor, mask: torch.Tensor, noise: torch.Tensor, zone: torch.Tensor
    ) -> torch.Tensor:
        """Same maths as :meth:`_forward_conv` with two batched matmuls (fast inference)."""
        b, n, k, dtype, dev, z_count = self._sizes(obs_rel, noise)
        p, t, tp = self.p, self.t_obs, self.t_pred
        f = p * t
        w1, b1, w2, b2 = (m.to(dtype) for m in self.column_matrices())
        # zone-major layout: zone 0's sub-scenes of all scenes, then zone 1's, ...; one empty
        # column after every sub-scene
        onehot = (zone.unsqueeze(-1) == torch.arange(z_count, device=dev)) & mask.unsqueeze(-1)
        counts = onehot.sum(dim=1)  # (B, Z)
        width = (counts + (counts > 0).long()).t().reshape(-1)  # (Z*B,) zone-major
        offset = (torch.cumsum(width, 0) - width).view(z_count, b)
        slot = torch.cumsum(onehot.long(), dim=1) - 1
        length = max(int(width.sum()), 1)
        bi, ni, zi = torch.nonzero(onehot, as_tuple=True)
        col = offset[zi, bi] + slot[bi, ni, zi]
        x = obs_rel.new_zeros(length, f)
        x[col] = obs_rel[bi, ni].transpose(1, 2).reshape(-1, f)  # (p, t) order
        cmask = torch.zeros(length, 1, dtype=dtype, device=dev)
        cmask[col] = 1.0
        scol = torch.zeros(length, dtype=torch.long, device=dev)
        scol[col] = bi
        sig = self.noise_scales().to(dtype)
        ends = torch.cumsum(width.view(z_count, b).sum(1), 0).tolist()
        out = obs_rel.new_zeros(k, length, tp * p)
        start = 0
        for z, end in enumerate(ends):
            if end == start:
                continue
            sl = slice(start, end)
            cm = cmask[sl]
            eps = noise.transpose(0, 1)[:, scol[sl]] if b > 1 else noise[0].unsqueeze(1)
            xin = (x[sl] + (sig[z] * eps).repeat_interleave(t, dim=2)) * cm  # (K, Lz, 16)
            xp = F.pad(xin, (0, 0, 1, 1))
            x3 = torch.cat([xp[:, :-2], xp[:, 1:-1], xp[:, 2:]], dim=2)  # (K, Lz, 48)
            y = torch.addmm(b1[z], x3.reshape(-1, 3 * f), w1[z]).view(k, end - start, 4 * f)
            hg = (F.relu(y[..., :f]) + y[..., f : 2 * f]) * cm
            hl = F.relu(y[..., 2 * f : 3 * f]) + y[..., 3 * f :]
            hp = F.pad(hg, (0, 0, 1, 1))
            h3 = torch.cat([hp[:, :-2], hp[:, 1:-1], hp[:, 2:], hl], dim=2)  # (K, Lz, 64)
            out[:, sl] = torch.addmm(b2[z], h3.reshape(-1, 4 * f), w2[z]).view(k, end - start, -1)
            start = end
        full = obs_rel.new_zeros(b, n, k, tp, p)
        full[bi, ni] = out[:, col].transpose(0, 1).reshape(-1, k, tp, p)
        return full.transpose(1, 2)


def displacements_to_positions(disp: torch.Tensor, last_pos: torch.Tensor) -> torch.Tensor:
    """Positions (..., N, T_p, 2) [m]: cumulative sum of ``disp`` from ``last_pos`` (..., N, 2)."""
    return torch.cumsum(disp, dim=-2) + last_pos.unsqueeze(-2)
