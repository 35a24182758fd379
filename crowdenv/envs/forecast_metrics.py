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
    finished: bool = False  # the episode has ended (:meth:`finish`)

    def reset(self, seed: int) -> None:
        """Forget everything; ``seed`` drives the GMM initialisation of this episode."""
        self.__init__(self.horizon, seed, self.max_components)  # type: ignore[misc]

    def add(self, step: int, columns: np.ndarray, samples: np.ndarray) -> None:
        """Keep a forecast made at ``step`` for replay ``columns``: samples (n, T, S, 2) [m]."""
        if len(columns):
            self.pending.append(_Pending(step, np.asarray(columns), np.asarray(samples)))

    def reveal(self, step: int, replay: PedestrianReplay, score: bool = True) -> None:
        """The replay has reached ``step``: move every forecast whose future is known to scoring
        (``score`` False: leave a full batch to :func:`score_together`)."""
        while self.pending and self.pending[0].step + self.horizon <= step:
            f = self.pending.pop(0)
            gt, full = replay.future(f.columns, f.step, self.horizon)  # (n, T, 2), (n, T)
            keep = full.all(axis=1)
            if keep.any():
                self.ready.append((gt[keep], f.samples[keep]))
            else:
                self.dropped += 1
        if score and len(self.ready) >= BATCH:
            self._score()

    def finish(self, score: bool = True) -> None:
        """Episode end: score what is ready (``score`` False: leave it to
        :func:`score_together`), drop forecasts with an incomplete future."""
        self.dropped += len(self.pending)
        self.pending.clear()
        self.finished = True
        if score and self.ready:
            self._score()

    @property
    def due(self) -> bool:
        """Whether :meth:`reveal` or :meth:`finish` would have scored what is ready now."""
        return len(self.ready) >= BATCH or (self.finished and bool(self.ready))

    def _score(self) -> None:
        self._add_scores(_scores(self.ready, self.seed + self.count, self.max_components))

    def _add_scores(self, scores: _Scores) -> None:
        """Add the scores of what was ready (in order) to the running sums; forget it."""
        self._agents += len(scores.best_ade)
        self._ade += float(scores.best_ade.sum())
        self._fde += float(scores.best_fde.sum())
        self._md += float(np.sum(scores.amd))
        self._amv += float(np.sum(scores.amv))
        has = np.isfinite(scores.kde)
        if has.any():
            self._kde += float(scores.kde[has].sum())
            self._kde_count += int(has.sum())
        self.count += len(scores.amd)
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


@dataclass
class _Scores:
    """Per-forecast scores of a list of ready forecasts (agents of all of them in order)."""

    best_ade: np.ndarray  # (A,) [m] best-of-S ADE of every scored agent
    best_fde: np.ndarray  # (A,) [m]
    amd: np.ndarray  # (B,) per forecast
    amv: np.ndarray  # (B,) [m^2]
    kde: np.ndarray  # (B,) [nats] mean KDE NLL over its non-degenerate points; NaN: none
    agents: np.ndarray  # (B,) scored agents of each forecast

    def part(self, start: int, stop: int) -> _Scores:
        """The scores of forecasts ``start:stop``."""
        first = np.concatenate([[0], np.cumsum(self.agents)])
        a, b = int(first[start]), int(first[stop])
        return _Scores(self.best_ade[a:b], self.best_fde[a:b], self.amd[start:stop],
                       self.amv[start:stop], self.kde[start:stop], self.agents[start:stop])


def _scores(ready: list[tuple[np.ndarray, np.ndarray]], seed: int, max_components: int) -> _Scores:
    """Score ready forecasts ``(gt (n, T, 2), samples (n, T, S, 2))`` in one vectorised call."""
    from predictor.metrics import KDE_CLIP, amd_amv, kde_log_density, per_sample_errors

    b = len(ready)
    n = max(gt.shape[0] for gt, _ in ready)
    horizon, s = ready[0][1].shape[1:3]
    gt = np.zeros((b, horizon, n, 2))
    samples = np.zeros((b, horizon, n, s, 2))
    mask = np.zeros((b, n), dtype=bool)
    for i, (g, x) in enumerate(ready):
        gt[i, :, : len(g)] = g.transpose(1, 0, 2)
        samples[i, :, : len(g)] = x.transpose(1, 0, 2, 3)
        mask[i, : len(g)] = True
    ade, fde, _ = per_sample_errors(gt, samples, mask)  # (A, S) each
    result = amd_amv(gt, samples, mask=mask, seed=seed, max_components=max_components)
    nll = -np.maximum(kde_log_density(gt, samples, mask), KDE_CLIP)  # (B, T, N), NaN: none
    finite = np.isfinite(nll).reshape(b, -1)
    total = np.where(finite, nll.reshape(b, -1), 0.0).sum(axis=1)
    count = finite.sum(axis=1)
    kde = np.full(b, np.nan)
    kde[count > 0] = total[count > 0] / count[count > 0]
    return _Scores(ade.min(axis=1), fde.min(axis=1), np.asarray(result.scene_amd),
                   np.asarray(result.scene_amv), kde, mask.sum(axis=1))


def score_together(metrics: list[OnlineForecastMetrics]) -> None:
    """Score what is due in each of ``metrics`` (several episodes' online metrics), as each
    one's :meth:`~OnlineForecastMetrics.reveal` and :meth:`~OnlineForecastMetrics.finish`
    would, in one vectorised call where the fit is closed form (one GMM component: the seed
    plays no part); otherwise one call each."""
    due = [m for m in metrics if m.due]
    if not due:
        return
    if len(due) == 1 or any(m.max_components != 1 for m in due):
        for m in due:
            m._score()
        return
    ready = [r for m in due for r in m.ready]
    scores = _scores(ready, 0, 1)
    start = 0
    for m in due:
        stop = start + len(m.ready)
        m._add_scores(scores.part(start, stop))
        start = stop
