"""Constant-velocity forecaster with Gaussian velocity noise: the standard sampling baseline."""

from __future__ import annotations

import numpy as np

from predictor.history import DT


def lead_times(horizon: int) -> np.ndarray:
    """(horizon,) float64 lead times [s] of the predicted steps: DT, 2 DT, ..., horizon DT."""
    return np.arange(1, horizon + 1) * DT


def checked_histories(histories: np.ndarray, num_samples: int) -> np.ndarray:
    """``histories`` as float64 (N, H, 2) [m]; ``ValueError`` for a wrong shape, NaN/inf or
    ``num_samples`` < 1."""
    h = np.asarray(histories, dtype=np.float64)
    if h.ndim != 3 or h.shape[-1] != 2 or h.shape[1] < 1:
        raise ValueError(f"histories must have shape (N, H, 2), got {h.shape}")
    if not np.isfinite(h).all():
        raise ValueError("histories contain NaN or inf")
    if num_samples < 1:
        raise ValueError(f"num_samples must be >= 1, got {num_samples}")
    return h


class ConstantVelocityPredictor:
    """Each sample keeps the last observed velocity plus a draw from N(0, noise_std^2 I).

    ``predict`` has the same contract as the Social-Implicit forecaster: absolute histories
    (N, H, 2) [m], 0.4 s apart, last entry the current position, give (N, horizon, S, 2) sample
    positions [m]. The velocity is the last observed displacement over 0.4 s (zero for H = 1 or
    a history padded with its first position).
    """

    def __init__(self, noise_std: float = 0.3, horizon: int = 12) -> None:
        if noise_std < 0:
            raise ValueError(f"noise_std must be >= 0 [m/s], got {noise_std}")
        self.noise_std = noise_std  # [m/s]
        self.horizon = horizon

    def predict(
        self, histories: np.ndarray, num_samples: int, rng: np.random.Generator,
        observed: np.ndarray | None = None,
    ) -> np.ndarray:
        """Samples (N, horizon, S, 2) [m]; ``observed`` (frames actually seen) is accepted for
        the forecaster interface and not used (a padded history's last displacement is already
        its first observed one)."""
        del observed
        h = checked_histories(histories, num_samples)
        n = h.shape[0]
        noise = rng.standard_normal((n, 1, num_samples, 2)) * self.noise_std
        return self._positions(h, noise)

    def predict_scenes(
        self, histories: np.ndarray, sizes: np.ndarray, num_samples: int,
        rngs: list[np.random.Generator], observed: np.ndarray | None = None,
    ) -> np.ndarray:
        """Independent scenes in one call (``sizes`` (E,) agents each, in order, one generator
        per scene): scene ``e``'s samples are :meth:`predict` of its agents with ``rngs[e]``."""
        del observed
        h = checked_histories(histories, num_samples)
        sizes = np.asarray(sizes, dtype=np.int64)
        if sizes.ndim != 1 or len(sizes) != len(rngs) or sizes.sum() != len(h):
            raise ValueError(f"sizes must be (E,) counts summing to {len(h)}, one per generator")
        noise = np.concatenate([
            rng.standard_normal((int(n), 1, num_samples, 2)) for rng, n in zip(rngs, sizes, strict=True)
        ]) if len(sizes) else np.zeros((0, 1, num_samples, 2))
        return self._positions(h, noise * self.noise_std)

    def _positions(self, h: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """Samples (N, horizon, S, 2) float32 [m] from histories ``h`` (N, H, 2) [m] and velocity
        noise ``noise`` (N, 1, S, 2) [m/s]."""
        n = h.shape[0]
        v = (h[:, -1] - h[:, -2]) / DT if h.shape[1] > 1 else np.zeros((n, 2))
        t = lead_times(self.horizon)[None, :, None, None]  # [s]
        out = h[:, -1][:, None, None, :] + (v[:, None, None, :] + noise) * t
        return out.astype(np.float32)


class StaticPredictor:
    """The static assumption: every sample of every future step is the current position.

    Same contract as :class:`ConstantVelocityPredictor`; deterministic (``rng`` is unused), so
    its sample clouds are single points (AMV 0; KDE NLL undefined).
    """

    def __init__(self, horizon: int = 12) -> None:
        self.horizon = horizon

    def predict(
        self, histories: np.ndarray, num_samples: int, rng: np.random.Generator,
        observed: np.ndarray | None = None,
    ) -> np.ndarray:
        """Samples (N, horizon, S, 2) [m]; ``rng`` and ``observed`` are accepted for the
        forecaster interface and not used."""
        del rng, observed
        h = checked_histories(histories, num_samples)
        out = np.broadcast_to(h[:, -1][:, None, None, :], (h.shape[0], self.horizon, num_samples, 2))
        return out.astype(np.float32)

    def predict_scenes(
        self, histories: np.ndarray, sizes: np.ndarray, num_samples: int,
        rngs: list[np.random.Generator], observed: np.ndarray | None = None,
    ) -> np.ndarray:
        """Independent scenes in one call: the same as :meth:`predict` of all their agents (no draw)."""
        del sizes, rngs
        return self.predict(histories, num_samples, None, observed)
