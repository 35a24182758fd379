"""The scene graph Social-STGCNN reads, from the agents' absolute positions.

For observed positions (N, T, 2) [m]:

* ``V`` (T, N, 2) [m]: every agent's relative displacement per step, the first one 0;
* ``A`` (T, N, N): per step the normalised graph Laplacian ``I - D^-1/2 W D^-1/2`` of the
  weights ``W_ii = 1`` and ``W_ij = 1 / |d_ti - d_tj|`` (0 where the two displacements are
  equal), ``D`` the row sums of ``W``. The distances are between the agents' *displacements*
  ``d_t``, not their positions, as the authors' graph construction computed them and as the
  released checkpoints were trained.

The displacements are rounded to float32 before the distances are taken (the authors' data
are float32 tensors at that point); the Laplacian is computed in float64, returned in float32.
"""

from __future__ import annotations

import numpy as np


def displacements(positions: np.ndarray) -> np.ndarray:
    """Relative displacements (N, T, 2) float32 [m] of positions (N, T, 2) [m], the first 0."""
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[-1] != 2:
        raise ValueError(f"positions must have shape (N, T, 2), got {pos.shape}")
    if not np.isfinite(pos).all():
        raise ValueError("positions contain NaN or inf")
    rel = np.zeros(pos.shape, dtype=np.float32)
    rel[:, 1:] = pos[:, 1:] - pos[:, :-1]
    return rel


def normalised_laplacian(rel: np.ndarray) -> np.ndarray:
    """Per-step normalised Laplacians (T, N, N) float32 of displacements (N, T, 2) [m]."""
    d = np.asarray(rel, dtype=np.float64).transpose(1, 0, 2)  # (T, N, 2)
    dist = np.sqrt(((d[:, :, None, :] - d[:, None, :, :]) ** 2).sum(-1))  # (T, N, N)
    with np.errstate(divide="ignore"):
        w = np.where(dist > 0, 1.0 / dist, 0.0)
    n = d.shape[1]
    w[:, np.arange(n), np.arange(n)] = 1.0
    scale = 1.0 / np.sqrt(w.sum(-1))  # every degree >= 1 (the self-loop)
    lap = np.eye(n) - scale[:, :, None] * w * scale[:, None, :]
    return lap.astype(np.float32)


def scene_graph(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(V, A)``: node features (T, N, 2) float32 [m] and graphs (T, N, N) float32 of the
    absolute positions (N, T, 2) [m] (see the module docstring)."""
    rel = displacements(positions)
    return np.ascontiguousarray(rel.transpose(1, 0, 2)), normalised_laplacian(rel)
