"""Builds the forecaster named by ``predictor.type``: the env gets its forecaster from this one
factory (:func:`make_forecaster`), configured by the scenario's ``predictor`` section."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from crowdenv.envs.config import SOCIAL_IMPLICIT_TYPES, PredictorConfig, is_builtin_predictor
from crowdenv.sim.replay import PedestrianReplay
from predictor.contract import ForecasterProtocol, check_forecast

#: what the env calls: the one forecaster contract (:mod:`predictor.contract`)
Forecaster = ForecasterProtocol


class CheckedForecaster:
    """A plug-in forecaster whose every output is checked against the contract
    (:func:`predictor.contract.check_forecast`): a wrong shape, a non-floating dtype or NaN/inf
    is a ``ValueError`` naming the plug-in, never passed on. ``name`` is what ``predictor.type``
    called it."""

    def __init__(self, inner: Forecaster, name: str, horizon: int) -> None:
        self.inner = inner
        self.name = name
        self.horizon = horizon

    def predict(
        self, histories: np.ndarray, num_samples: int, rng: np.random.Generator,
        observed: np.ndarray | None = None,
    ) -> np.ndarray:
        out = self.inner.predict(histories, num_samples, rng, observed=observed)
        return check_forecast(out, len(histories), num_samples, self.name, horizon=self.horizon)


class MemoForecaster:
    """Memoise a forecaster by its input histories (``predictor.memoise``, for training speed).

    The pedestrians are replayed, so the scene histories at a given annotation step are the same
    in every episode covering that step; the samples drawn the first time are returned again
    (each step's S samples are then fixed for the whole run instead of redrawn per episode).
    """

    def __init__(self, inner: Forecaster, max_items: int = 20_000) -> None:
        self.inner = inner
        self.max_items = max_items
        self._cache: dict[tuple[Any, ...], np.ndarray] = {}
        self.hits = 0
        self.misses = 0

    def predict(
        self, histories: np.ndarray, num_samples: int, rng: np.random.Generator,
        observed: np.ndarray | None = None,
    ) -> np.ndarray:
        key, out = self.recall(histories, num_samples, observed)
        if out is None:
            out = self.remember(key, self.inner.predict(histories, num_samples, rng, observed=observed))
        return out

    def recall(
        self, histories: np.ndarray, num_samples: int, observed: np.ndarray | None = None,
    ) -> tuple[tuple[Any, ...], np.ndarray | None]:
        """The memo's key of an input and its samples, or None (counted as a miss) if new."""
        h = np.ascontiguousarray(histories)
        obs = None if observed is None else np.asarray(observed, dtype=np.int64).tobytes()
        key = (h.shape, h.dtype.str, h.tobytes(), obs, int(num_samples))
        out = self._cache.get(key)
        if out is None:
            self.misses += 1
        else:
            self.hits += 1
        return key, out

    def remember(self, key: tuple[Any, ...], samples: np.ndarray) -> np.ndarray:
        """Keep the inner forecaster's ``samples`` of a missed input (read-only) under ``key``."""
        out = np.asarray(samples)
        out.setflags(write=False)
        if len(self._cache) < self.max_items:
            self._cache[key] = out
        return out


class GroundTruthForecaster:
    """The replay's true future as the forecast (an oracle: separates planning from forecast error).

    Every one of the S samples of a pedestrian is its recorded future at steps ``k+1 .. k+horizon``.
    A track that ends within the horizon holds its last recorded position for the remaining steps
    (the pedestrian leaves the recording there; the simulator removes it then, so holding it is
    conservative for a planner). The env calls :meth:`from_replay` instead of ``predict``.
    """

    def __init__(self, horizon: int = 12) -> None:
        self.horizon = horizon

    def predict(self, *args: Any, **kwargs: Any) -> np.ndarray:
        """Not available: the oracle needs the replay (:meth:`from_replay`), not histories."""
        raise TypeError("GroundTruthForecaster needs the replay: call from_replay(replay, columns, k, S)")

    def from_replay(
        self, replay: PedestrianReplay, columns: np.ndarray, k: int, num_samples: int
    ) -> np.ndarray:
        """True future of replay ``columns`` after annotation step ``k``: (n, horizon, S, 2) float32 [m]."""
        pos, valid = replay.future(np.asarray(columns), k, self.horizon)  # (n, T, 2), (n, T)
        # a track has no gaps: the valid steps are a prefix; hold the last valid (or current) point
        last = replay.positions[k, columns]  # (n, 2), present at k
        out = np.empty_like(pos)
        for t in range(self.horizon):
            last = np.where(valid[:, t, None], pos[:, t], last)
            out[:, t] = last
        return np.repeat(out[:, :, None, :], num_samples, axis=2).astype(np.float32)


def one_thread() -> None:
    """One thread for the numerical libraries loaded in this process (BLAS, OpenMP, torch).

    An env forecasts a few people per step: intra-op threads gain nothing there, and their
    spinning workers slow the rest of the step (the Kalman example's Univ env stepped 2.3x slower
    with OpenBLAS's default threads on 2 cores, every part of the step slowed alike), and with
    several env processes on few cores the thread pools fight. Vector envs parallelise across
    processes instead."""
    import sys

    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def make_forecaster(cfg: PredictorConfig, scene: str) -> Forecaster | GroundTruthForecaster | None:
    """The forecaster for an env of ``scene``; ``None`` for ``type: none``. A plug-in ``type``
    is built by its factory with ``split=scene`` and ``cfg.options``, and checked
    (:class:`CheckedForecaster`)."""
    if not is_builtin_predictor(cfg.type):
        from predictor.plugins import make_plugin

        plugin = make_plugin(cfg.type, split=scene, **cfg.options)
        one_thread()  # after the factory, so the libraries it loaded are limited too
        fc: Forecaster = CheckedForecaster(plugin, cfg.type, cfg.horizon)
        return MemoForecaster(fc) if cfg.memoise else fc
    if cfg.type == "none":
        return None
    if cfg.type == "ground_truth":  # reads the replay; nothing to memoise
        return GroundTruthForecaster(horizon=cfg.horizon)
    if cfg.type == "constant_velocity":
        from predictor.constant_velocity import ConstantVelocityPredictor

        fc = ConstantVelocityPredictor(noise_std=cfg.noise_std, horizon=cfg.horizon)
    elif cfg.type == "static":
        from predictor.constant_velocity import StaticPredictor

        fc = StaticPredictor(horizon=cfg.horizon)
    elif cfg.type in SOCIAL_IMPLICIT_TYPES:
        import torch

        from predictor import load_official, load_pretrained

        # A 5.8K-parameter model gains nothing from intra-op threads, and with several env
        # processes on few cores the thread pools fight (a 10x slow-down measured): vector
        # envs parallelise across processes instead (:func:`one_thread` for plug-ins).
        torch.set_num_threads(1)
        if cfg.type == "official":  # the authors' checkpoint for the split testing on this scene
            fc = load_official(scene)
        else:  # by default the weights trained with this scene held out (never saw the test scene)
            fc = load_pretrained(scene, path=Path(cfg.weights) if cfg.weights else None)
    else:
        raise ValueError(f"predictor.type: unknown predictor {cfg.type!r}")
    return MemoForecaster(fc) if cfg.memoise else fc
