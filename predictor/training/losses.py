"""Social-Loss with IMLE sample selection (paper, Sec. "The Social-Loss").

For every scene, of the K predicted samples the one closest (L1 over all its agents and steps)
to the ground truth is selected (IMLE) and back-propagated:

    L = L1(closest) + a1 * triplet + a2 * G-distance + a3 * G-angle

* triplet = L1(closest, second closest) - L1(closest, farthest) (anchor/positive/negative);
* G-distance: mean over step pairs t < j of | |p_t - p_j| - |p~_t - p~_j| | [m], per agent;
* G-angle: mean over step pairs t < j of | angle(p_t, p_j) - angle(p~_t, p~_j) | [rad], the
  angle between the two position vectors measured from the last observed position.

All terms are averaged over the valid agents of the scene, then over the scenes.
The paper's weights are a1 = a2 = a3 = 1e-4 (a2 may be 1e-5).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class LossWeights:
    """Social-Loss weights (paper values)."""

    triplet: float = 1e-4
    g_distance: float = 1e-4
    g_angle: float = 1e-4


def _pair_index(t: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.triu_indices(t, t, offset=1, device=device).unbind(0)


def _angle_between(a: torch.Tensor, b: torch.Tensor, eps: float = 1e-2) -> torch.Tensor:
    """Angle [rad] between vectors a and b (..., 2) [m]; norms are clamped at ``eps`` [m] and
    the cosine to (-1, 1) so the gradient stays bounded for (near) stationary agents."""
    na = torch.linalg.vector_norm(a, dim=-1).clamp(min=eps)
    nb = torch.linalg.vector_norm(b, dim=-1).clamp(min=eps)
    cos = (a * b).sum(-1) / (na * nb)
    return torch.acos(cos.clamp(-1.0 + 1e-6, 1.0 - 1e-6))


def social_loss(
    pred: torch.Tensor,
    target: torch.Tensor,
    mask: torch.Tensor | None = None,
    weights: LossWeights | None = None,
    *,
    select: str = "scene",
) -> tuple[torch.Tensor, dict[str, float]]:
    """Social-Loss of displacement samples ``pred`` (B, K, N, T, 2) vs ``target`` (B, N, T, 2).

    ``mask`` (B, N) marks real agents. ``select="scene"`` picks one sample per scene (the
    authors' choice); ``"agent"`` picks per agent. Returns the loss and its parts (floats).
    """
    if pred.ndim != 5 or target.ndim != 4 or pred.shape[2:] != target.shape[1:]:
        raise ValueError(f"pred (B,K,N,T,2) / target (B,N,T,2) mismatch: {pred.shape}, {target.shape}")
    w = weights or LossWeights()
    b, k, n, t, _ = pred.shape
    if mask is None:
        mask = torch.ones(b, n, dtype=torch.bool, device=pred.device)
    fm = mask.to(pred.dtype)  # (B, N)
    per_agent = (fm.sum(1).clamp(min=1.0) * t * 2)  # elements per scene
    err = (pred - target.unsqueeze(1)).abs().sum(dim=(-1, -2))  # (B, K, N)
    err = err * fm.unsqueeze(1)
    if select == "scene":
        order = torch.argsort(err.sum(-1), dim=1)  # (B, K)
        idx = order.unsqueeze(-1).expand(b, k, n)
    elif select == "agent":
        idx = torch.argsort(err, dim=1)  # (B, K, N)
    else:
        raise ValueError(f"select must be 'scene' or 'agent', got {select!r}")

    def pick(rank: int) -> torch.Tensor:
        ii = idx[:, rank].view(b, 1, n, 1, 1).expand(b, 1, n, t, 2)
        return pred.gather(1, ii).squeeze(1)  # (B, N, T, 2)

    best, second, worst = pick(0), pick(min(1, k - 1)), pick(k - 1)

    def l1(a: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        s = ((a - c).abs().sum(dim=(-1, -2)) * fm).sum(-1) / per_agent
        return s.mean()

    l_main = l1(best, target)
    l_trip = l1(best, second) - l1(best, worst)

    pos_p = torch.cumsum(best, dim=-2)  # positions relative to the last observation
    pos_t = torch.cumsum(target, dim=-2)
    i, j = _pair_index(t, pred.device)
    d_p = ((pos_p[..., i, :] - pos_p[..., j, :]).pow(2).sum(-1) + 1e-12).sqrt()
    d_t = torch.linalg.vector_norm(pos_t[..., i, :] - pos_t[..., j, :], dim=-1)
    n_valid = fm.sum(1).clamp(min=1.0)
    l_dist = (((d_p - d_t).abs().mean(-1) * fm).sum(-1) / n_valid).mean()
    a_p = _angle_between(pos_p[..., i, :], pos_p[..., j, :])
    a_t = _angle_between(pos_t[..., i, :], pos_t[..., j, :])
    l_ang = (((a_p - a_t).abs().mean(-1) * fm).sum(-1) / n_valid).mean()

    total = l_main + w.triplet * l_trip + w.g_distance * l_dist + w.g_angle * l_ang
    parts = {
        "l1": float(l_main.detach()),
        "triplet": float(l_trip.detach()),
        "g_distance": float(l_dist.detach()),
        "g_angle": float(l_ang.detach()),
    }
    return total, parts
