"""A constant-velocity Kalman filter forecaster, as an outside package plugs into crowdenv.

Model, per axis (x and y independent, same noises), one step ``DT`` = 0.4 s:

- state ``(p, v)``: position [m] and velocity [m/s];
- motion ``p' = p + DT v + w_p``, ``v' = v + w_v``, with ``(w_p, w_v)`` the integrated white
  acceleration of spectral density ``q`` [m^2/s^3]:
  ``Q = q [[DT^3/3, DT^2/2], [DT^2/2, DT]]``;
- measurement ``z = p + e``, ``e ~ N(0, r)``, ``r`` [m^2] (the annotation noise).

``q`` and ``r`` are fitted on a split's training tracks by maximum likelihood of the filter's
innovations (:func:`fit_noise`). Each track starts from its first two positions (position = the
second, velocity = their difference / ``DT``, with that estimate's exact covariance, which is the
posterior of a flat prior), so the likelihood counts the innovations from the third position on.
Every covariance is linear in ``(q, r)``, so for a fixed ratio ``q / r`` the innovations do not
depend on the scale and the ML ``r`` is closed form; the ratio is found by a 1-D search.

Forecasts: each history is filtered over its observed frames only (the last ``observed[i]``
rows; the padded ones are ignored). A pedestrian seen once gets zero velocity with the spread
``v0`` [m/s] of the training tracks' velocities. Each sample draws the current state once from
the filtered posterior and then one process-noise path, so the samples are correlated across the
horizon as a real track is; every predicted position gets the measurement noise ``r`` too (the
forecast is of annotated positions).

Use it as ``make_forecaster(split="eth")`` (the entry point ``kalman`` in the group
``crowdenv.forecasters``), with ``q=...`` and/or ``r=...`` to fix the noises instead.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from crowdenv.data import ANNOTATION_DT, SPLITS, read_trajectories, split_files

DT = ANNOTATION_DT  #: [s] between two history or forecast frames
OBS_LEN = 8  #: history frames the forecaster takes
PRED_LEN = 12  #: forecast frames (0.4 s .. 4.8 s ahead)
#: search range of log(q / r) [log 1/s^3] for the maximum-likelihood fit
LOG_RATIO_RANGE = (-12.0, 12.0)
#: [m/s] per-axis velocity spread of a pedestrian seen once, where no training data are fitted
DEFAULT_V0 = 1.0


@dataclass(frozen=True)
class NoiseFit:
    """Fitted noises: ``q`` [m^2/s^3] white acceleration, ``r`` [m^2] measurement, ``v0`` [m/s]
    per-axis velocity spread, ``innovations`` the number of innovations the fit used."""

    q: float
    r: float
    v0: float
    innovations: int


def _transition(dt: float) -> np.ndarray:
    return np.array([[1.0, dt], [0.0, 1.0]])


def _process_unit(dt: float) -> np.ndarray:
    """Process noise per axis for q = 1 m^2/s^3 (2, 2)."""
    return np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])


def _two_point_covariance(q: float, r: float, dt: float) -> np.ndarray:
    """Covariance (2, 2) of the state (second position, difference velocity) estimated from two
    measurements: position error ``e1``, velocity error ``w_p/dt - w_v + (e1 - e0)/dt``."""
    return np.array([[r, r / dt], [r / dt, 2.0 * r / dt**2 + q * dt / 3.0]])


# ---------------------------------------------------------------- fitting


def _stack(tracks: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """1-D tracks of >= 3 positions, aligned at their start: (T, M) NaN-padded, lengths (M,)."""
    lengths = np.array([len(t) for t in tracks], dtype=np.int64)
    z = np.full((int(lengths.max()), len(tracks)), np.nan)
    for j, t in enumerate(tracks):
        z[: len(t), j] = t
    order = np.argsort(-lengths, kind="stable")  # longest first: active tracks are a prefix
    return z[:, order], lengths[order]


def _innovation_sums(z: np.ndarray, lengths: np.ndarray, ratio: float, dt: float) -> tuple[float, float, int]:
    """Run the filter with q = ``ratio``, r = 1 over every track; return (sum of nu^2 / s, sum of
    log s, count) over the innovations from each track's third position on."""
    f = _transition(dt)
    qm = ratio * _process_unit(dt)
    p = _two_point_covariance(ratio, 1.0, dt)
    pos = z[1].copy()
    vel = (z[1] - z[0]) / dt
    weighted = 0.0
    log_s = 0.0
    count = 0
    for k in range(2, z.shape[0]):
        m = int(np.searchsorted(-lengths, -k, side="left"))  # tracks with length > k
        pos, vel = pos[:m] + dt * vel[:m], vel[:m]
        p = f @ p @ f.T + qm
        s = p[0, 0] + 1.0
        gain = p[:, 0] / s
        nu = z[k, :m] - pos
        pos = pos + gain[0] * nu
        vel = vel + gain[1] * nu
        p = p - np.outer(gain, gain) * s
        weighted += float(np.dot(nu, nu)) / s
        log_s += m * math.log(s)
        count += m
    return weighted, log_s, count


def _profile_loglik(z: np.ndarray, lengths: np.ndarray, log_ratio: float, dt: float) -> tuple[float, float]:
    """(log-likelihood with r at its ML value, that r) for q / r = exp(log_ratio)."""
    weighted, log_s, count = _innovation_sums(z, lengths, math.exp(log_ratio), dt)
    r = weighted / count
    return -0.5 * (count * math.log(2.0 * math.pi * r) + log_s + count), r


def fit_noise(tracks: Sequence[np.ndarray], dt: float = DT) -> NoiseFit:
    """Maximum-likelihood (q, r) of the constant-velocity model on ``tracks``: 1-D or 2-D arrays
    of consecutive positions [m] ``dt`` [s] apart, (T,) or (T, 2) (each axis is one 1-D track).
    Tracks shorter than 3 positions carry no innovation and are skipped."""
    axes: list[np.ndarray] = []
    for i, t in enumerate(tracks):
        a = np.asarray(t, dtype=np.float64)
        if a.ndim == 1:
            a = a[:, None]
        if a.ndim != 2 or not np.isfinite(a).all():
            raise ValueError(f"track {i} must be a finite (T,) or (T, 2) array, got shape {np.shape(t)}")
        if len(a) >= 3:
            axes.extend(a.T)
    if not axes:
        raise ValueError("fit_noise needs at least one track of 3 or more positions")
    z, lengths = _stack(axes)
    grid = np.linspace(*LOG_RATIO_RANGE, 25)
    values = [_profile_loglik(z, lengths, g, dt)[0] for g in grid]
    best = int(np.argmax(values))
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - golden * (hi - lo), lo + golden * (hi - lo)
    fa, fb = _profile_loglik(z, lengths, a, dt)[0], _profile_loglik(z, lengths, b, dt)[0]
    while hi - lo > 1e-4:
        if fa > fb:
            hi, b, fb = b, a, fa
            a = hi - golden * (hi - lo)
            fa = _profile_loglik(z, lengths, a, dt)[0]
        else:
            lo, a, fa = a, b, fb
            b = lo + golden * (hi - lo)
            fb = _profile_loglik(z, lengths, b, dt)[0]
    log_ratio = 0.5 * (lo + hi)
    _, r = _profile_loglik(z, lengths, log_ratio, dt)
    steps = np.concatenate([np.diff(x) for x in axes])
    v0 = float(np.sqrt(np.mean(steps**2)) / dt)
    count = int(np.sum(lengths - 2))
    return NoiseFit(q=float(math.exp(log_ratio) * r), r=float(r), v0=v0, innovations=count)


def training_tracks(split: str) -> list[np.ndarray]:
    """The training tracks (T, 2) [m] of the leave-one-out ``split``: every pedestrian's runs of
    consecutive annotation steps, from the split's train files."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
    tracks: list[np.ndarray] = []
    for path in split_files(split, "train"):
        _, positions, present = read_trajectories(path, check_gaps=False).dense()
        for j in range(present.shape[1]):
            steps = np.flatnonzero(present[:, j])
            breaks = np.flatnonzero(np.diff(steps) > 1) + 1
            for run in np.split(steps, breaks):
                tracks.append(positions[run, j])
    return tracks


@functools.cache
def fit_split(split: str) -> NoiseFit:
    """:func:`fit_noise` on the training tracks of ``split``, computed once per process."""
    return fit_noise(training_tracks(split))


# ---------------------------------------------------------------- forecasting


def _check_inputs(
    histories: object, num_samples: object, rng: object, observed: object
) -> tuple[np.ndarray, int, np.ndarray]:
    h = np.asarray(histories, dtype=np.float64)
    if h.ndim != 3 or h.shape[1:] != (OBS_LEN, 2):
        raise ValueError(f"histories must have shape (N, {OBS_LEN}, 2), got {h.shape}")
    if not np.isfinite(h).all():
        raise ValueError("histories must be finite (NaN or inf found)")
    if isinstance(num_samples, bool) or not isinstance(num_samples, (int, np.integer)) or num_samples < 1:
        raise ValueError(f"num_samples must be a positive int, got {num_samples!r}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if observed is None:
        obs = np.full(len(h), OBS_LEN, dtype=np.int64)
    else:
        raw = np.asarray(observed)
        if raw.shape != (len(h),) or (raw.size and not np.issubdtype(raw.dtype, np.integer)):
            raise ValueError(f"observed must be ({len(h)},) integers, got shape {raw.shape} {raw.dtype}")
        obs = raw.astype(np.int64)
        if obs.size and (obs.min() < 1 or obs.max() > OBS_LEN):
            raise ValueError(f"observed must lie in 1..{OBS_LEN}, got {obs.min()}..{obs.max()}")
    return h, int(num_samples), obs


class KalmanForecaster:
    """Constant-velocity Kalman forecaster with fixed noises ``q`` [m^2/s^3], ``r`` [m^2] and
    one-frame velocity spread ``v0`` [m/s]; ``predict`` follows crowdenv's forecaster contract."""

    def __init__(self, q: float, r: float, v0: float = DEFAULT_V0, name: str = "kalman") -> None:
        for label, value in (("q", q), ("r", r), ("v0", v0)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{label} must be a finite positive number, got {value!r}")
        self.q, self.r, self.v0 = float(q), float(r), float(v0)
        self.name = name

    def __repr__(self) -> str:
        return f"KalmanForecaster(q={self.q:.4g}, r={self.r:.4g}, v0={self.v0:.4g}, name={self.name!r})"

    def filter(self, histories: np.ndarray, observed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior at the last frame: means (N, 2 axes, 2 [p, v]) and covariances (N, 2, 2), the
        same for both axes, using only each history's last ``observed[i]`` frames."""
        n = len(histories)
        f, qm = _transition(DT), self.q * _process_unit(DT)
        first = OBS_LEN - observed
        mean = np.zeros((n, 2, 2))
        cov = np.zeros((n, 2, 2))
        cov[:] = np.diag([self.r, self.v0**2])  # one-frame pedestrians keep this
        mean[:, :, 0] = histories[:, -1]
        two_point = _two_point_covariance(self.q, self.r, DT)
        for k in range(1, OBS_LEN):
            z = histories[:, k]
            start = first == k - 1  # second observed frame: two-point start
            if start.any():
                mean[start, :, 0] = z[start]
                mean[start, :, 1] = (z[start] - histories[start, k - 1]) / DT
                cov[start] = two_point
            go = first < k - 1  # later frames: predict and update
            if go.any():
                m = mean[go] @ f.T
                p = f @ cov[go] @ f.T + qm
                s = p[:, 0, 0] + self.r
                gain = p[:, :, 0] / s[:, None]  # (g, 2)
                nu = z[go] - m[:, :, 0]  # (g, 2 axes)
                mean[go] = m + nu[:, :, None] * gain[:, None, :]
                cov[go] = p - gain[:, :, None] * gain[:, None, :] * s[:, None, None]
        return mean, cov

    def predict(
        self,
        histories: np.ndarray,
        num_samples: int,
        rng: np.random.Generator,
        observed: np.ndarray | None = None,
    ) -> np.ndarray:
        """Samples (N, 12, S, 2) float32 [m] of the positions 0.4 .. 4.8 s after the last row of
        ``histories`` (N, 8, 2) [m]; ``observed`` (N,) frames seen (None: all 8)."""
        h, s, obs = _check_inputs(histories, num_samples, rng, observed)
        n = len(h)
        if n == 0:
            return np.zeros((0, PRED_LEN, s, 2), dtype=np.float32)
        mean, cov = self.filter(h, obs)
        # state draw from the posterior: (N, S, 2 axes, 2 [p, v])
        chol = np.linalg.cholesky(cov + 1e-12 * np.eye(2))
        state = mean[:, None] + np.einsum("nij,nsaj->nsai", chol, rng.standard_normal((n, s, 2, 2)))
        f = _transition(DT)
        process = np.linalg.cholesky(self.q * _process_unit(DT))
        path = rng.standard_normal((PRED_LEN, n, s, 2, 2)) @ process.T
        noise = math.sqrt(self.r) * rng.standard_normal((PRED_LEN, n, s, 2))
        out = np.empty((n, PRED_LEN, s, 2), dtype=np.float32)
        for k in range(PRED_LEN):
            state = state @ f.T + path[k]
            out[:, k] = state[..., 0] + noise[k]
        return out


def make_forecaster(
    split: str, *, q: float | None = None, r: float | None = None, **unknown: object
) -> KalmanForecaster:
    """The Kalman forecaster for the leave-one-out ``split`` (eth, hotel, univ, zara1, zara2):
    noises fitted on its training data, or fixed by ``q`` [m^2/s^3] and ``r`` [m^2] (give both
    to skip the fit and the data; one given replaces that value of the fit)."""
    if unknown:
        raise ValueError(f"kalman forecaster: unknown keys {sorted(unknown)}; it takes q and r")
    if split not in SPLITS:
        raise ValueError(f"kalman forecaster: unknown split {split!r}; expected one of {SPLITS}")
    if q is not None and r is not None:
        return KalmanForecaster(q, r, DEFAULT_V0, name=f"kalman-{split}")
    fit = fit_split(split)
    return KalmanForecaster(
        fit.q if q is None else q, fit.r if r is None else r, fit.v0, name=f"kalman-{split}"
    )


__all__ = [
    "DEFAULT_V0",
    "DT",
    "KalmanForecaster",
    "NoiseFit",
    "fit_noise",
    "fit_split",
    "make_forecaster",
    "training_tracks",
]
