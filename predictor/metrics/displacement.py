"""Average / final displacement errors (ADE / FDE) of sample forecasts [m].

Per agent, ADE is the displacement averaged over the T predicted steps and FDE the
displacement at the last step. ``best_of_n_ade_fde`` keeps, per agent, the sample with the
lowest ADE and (independently) the sample with the lowest FDE, as the Social-Implicit
evaluation does; ``mean_ade_fde`` averages over the samples instead. Both then average over
the valid agents of all scenes (pooled, agents weighted equally).
"""

from __future__ import annotations

import numpy as np

from ._inputs import prepare


def per_sample_errors(
    gt: np.ndarray, samples: np.ndarray, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per agent and sample ADE and FDE [m], each (A, S) over the A valid agents, and the mask.

    ``gt`` (T, N, 2) or (B, T, N, 2), ``samples`` (T, N, S, 2) or (B, T, N, S, 2) [m];
    ``mask`` (N,) or (B, N) bool.
    """
    sc = prepare(gt, samples, mask, (None, 2))
    g = sc.gt.transpose(0, 2, 1, 3)[sc.mask]  # (A, T, 2)
    s = sc.other.transpose(0, 2, 1, 3, 4)[sc.mask]  # (A, T, S, 2)
    d = np.sqrt(np.sum((s - g[:, :, None, :]) ** 2, axis=-1))  # (A, T, S) [m]
    return d.mean(axis=1), d[:, -1], sc.mask


def best_of_n_ade_fde(
    gt: np.ndarray, samples: np.ndarray, mask: np.ndarray | None = None
) -> tuple[float, float]:
    """Best-of-S (minimum over samples, per agent) ADE and FDE [m], averaged over agents.

    ``gt`` (T, N, 2) or (B, T, N, 2); ``samples`` (T, N, S, 2) or (B, T, N, S, 2);
    ``mask`` (N,) or (B, N) bool selects the valid agents.
    """
    ade, fde, _ = per_sample_errors(gt, samples, mask)
    return float(ade.min(axis=1).mean()), float(fde.min(axis=1).mean())


def mean_ade_fde(gt: np.ndarray, samples: np.ndarray, mask: np.ndarray | None = None) -> tuple[float, float]:
    """ADE and FDE [m] averaged over samples and then over agents (same inputs as
    ``best_of_n_ade_fde``)."""
    ade, fde, _ = per_sample_errors(gt, samples, mask)
    return float(ade.mean()), float(fde.mean())
