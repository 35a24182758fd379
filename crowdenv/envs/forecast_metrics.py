"""Online scoring of the forecasts the robot saw, once the replay reveals their future.

A forecast made at annotation step ``k`` for the pedestrians in the robot's observation is kept
until step ``k + horizon``; then, for every pedestrian whose track covers all ``horizon`` future
steps, it is scored with :mod:`predictor.metrics`: best-of-S ADE/FDE [m], AMD (Tipping's mixture
Mahalanobis distance of each true point to a BIC-selected GMM of the samples) and AMV [m^2].

Rules (tested):

* only complete futures are scored, as in the standard 8 + 12 frame protocol: a pedestrian who
  leaves the recording within the horizon is dropped from that forecast;
* at the end of an episode, forecasts whose future is not yet fully revealed are dropped
  (counted in ``pred_dropped``), so no metric mixes horizons;
* the GMM of each point may use up to ``predictor.online_max_components`` components (default 1:
  with S = 20 samples a multi-component BIC fit is unstable, and one Gaussian is closed-form
  fast); offline evaluation with S = 1000 uses the paper's full rule (up to 4);
* matured forecasts are scored in batches of :data:`BATCH` (one vectorised call), and the rest at
  the episode end, so running values in ``info`` move in steps.

Running values: ``pred_ade`` and ``pred_fde`` average over scored pedestrians; ``pred_kde`` is the
KDE NLL [nats] of :func:`predictor.metrics.kde_log_density` (clipped at
:data:`predictor.metrics.KDE_CLIP`), averaged per forecast over its non-degenerate points and
then over forecasts, and is absent while no
forecast had a non-degenerate point (deterministic forecasts: S < 3 or identical samples); ``pred_amd`` and
``pred_amv`` follow the Table-1 reading of :func:`predictor.metrics.amd_amv`, each forecast being
one "scene" (per-forecast AMD and AMV, averaged over forecasts). ``pred_count`` is the number of
scored forecasts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from crowdenv.sim.replay import PedestrianReplay

BATCH = 8  # matured forecasts scored together


@dataclass
class _Pending:
    step: int  # annotation step the forecast was made at
    columns: np.ndarray  # (n,) replay columns
    samples: np.ndarray  # (n, T, S, 2) [m]


@dataclass
class OnlineForecastMetrics:
    horizon: int
    seed: int = 0
    max_components: int = 1  # GMM components allowed in the AMD/AMV fit (BIC rule up to this)
    pending: list[_Pending] = field(default_factory=list)
    ready: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # (gt, samples)
    count: int = 0
    dropped: int = 0
    _agents: int = 0
    _ade: float = 0.0
    _fde: float = 0.0
    _md: float = 0.0
    _amv: float = 0.0
    _kde: float = 0.0
    _kde_count: int = 0

    def reset(self, seed: int) -> None:
        """Forget everything; ``seed`` drives the GMM initialisation of this episode."""
        self.__init__(self.horizon, seed, self.max_components)  # type: ignore[misc]

    def add(self, step: int, columns: np.ndarray, samples: np.ndarray) -> None:
        """Keep a forecast made at ``step`` for replay ``columns``: samples (n, T, S, 2) [m]."""
        if len(columns):
            self.pending.append(_Pending(step, np.asarray(columns), np.asarray(samples)))

    def reveal(self, step: int, replay: PedestrianReplay) -> None:
        """The replay has reached ``step``: move every forecast whose future is known to scoring."""
        while self.pending and self.pending[0].step + self.horizon <= step:
            f = self.pending.pop(0)
            gt, full = replay.future(f.columns, f.step, self.horizon)  # (n, T, 2), (n, T)
            keep = full.all(axis=1)
            if keep.any():
                self.ready.append((gt[keep], f.samples[keep]))
            else:
                self.dropped += 1
        if len(self.ready) >= BATCH:
            self._score()

    def finish(self) -> None:
        """Episode end: score what is ready, drop forecasts with an incomplete future."""
        self.dropped += len(self.pending)
        self.pending.clear()
        if self.ready:
            self._score()

    def _score(self) -> None:
        from predictor.metrics import KDE_CLIP, amd_amv, kde_log_density, per_sample_errors

        b = len(self.ready)
        n = max(gt.shape[0] for gt, _ in self.ready)
        horizon, s = self.ready[0][1].shape[1:3]
        gt = np.zeros((b, horizon, n, 2))
        samples = np.zeros((b, horizon, n, s, 2))
        mask = np.zeros((b, n), dtype=bool)
        for i, (g, x) in enumerate(self.ready):
            gt[i, :, : len(g)] = g.transpose(1, 0, 2)
            samples[i, :, : len(g)] = x.transpose(1, 0, 2, 3)
            mask[i, : len(g)] = True
        ade, fde, _ = per_sample_errors(gt, samples, mask)  # (A, S) each
        result = amd_amv(
            gt, samples, mask=mask, seed=self.seed + self.count, max_components=self.max_components
        )
        self._agents += len(ade)
        self._ade += float(ade.min(axis=1).sum())
        self._fde += float(fde.min(axis=1).sum())
        self._md += float(np.sum(result.scene_amd))
        self._amv += float(np.sum(result.scene_amv))
        nll = -np.maximum(kde_log_density(gt, samples, mask), KDE_CLIP)  # (B, T, N), NaN: none
        finite = np.isfinite(nll).reshape(b, -1)
        has = finite.any(axis=1)
        if has.any():
            total = np.where(finite, nll.reshape(b, -1), 0.0).sum(axis=1)
            per_forecast = total[has] / finite.sum(axis=1)[has]
            self._kde += float(per_forecast.sum())
            self._kde_count += int(has.sum())
        self.count += b
        self.ready.clear()

    def values(self) -> dict[str, float]:
        """Running values (only the counts until something has been scored)."""
        out: dict[str, float] = {"pred_count": float(self.count), "pred_dropped": float(self.dropped)}
        if self.count:
            out.update(
                pred_ade=self._ade / self._agents,
                pred_fde=self._fde / self._agents,
                pred_amd=self._md / self.count,
                pred_amv=self._amv / self.count,
            )
        if self._kde_count:
            out["pred_kde"] = self._kde / self._kde_count
        return out
