"""One forecast call for the scenes of many envs, each env's noise from its own generator.

A forecaster with a ``predict_scenes(histories, sizes, num_samples, rngs, observed)`` method
(the built-in Social-Implicit and constant-velocity forecasters: :mod:`predictor.inference`,
:mod:`predictor.constant_velocity`) forecasts all envs' people in one batched call, scene ``e``
drawing only from ``rngs[e]``: env i's samples are those of the single env, whatever the other
envs. A forecaster with only the contract's ``predict`` (a plug-in) is called once per env with
that env's generator: one ``predict`` over the concatenated people of all envs would draw every
env's noise from one stream (and let people of different envs interact in a scene-level model),
so env i's samples would depend on N and on the others.

The forecast memo (``predictor.memoise``) stays per env: each env looks its scene up in its own
memo and only the misses are forecast, together.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from crowdenv.envs.forecasts import MemoForecaster

#: one request: (histories (n, 8, 2) [m], observed frames (n,), the env's generator)
Request = tuple[np.ndarray, np.ndarray, np.random.Generator]


def scenes_forecaster(forecaster: Any) -> Any | None:
    """What forecasts many scenes in one call for ``forecaster`` (through a memo, its inner
    forecaster), or None when it has no ``predict_scenes``."""
    inner = forecaster.inner if isinstance(forecaster, MemoForecaster) else forecaster
    return inner if callable(getattr(inner, "predict_scenes", None)) else None


def forecast_together(
    forecasters: list[Any], requests: list[Request], num_samples: int
) -> list[np.ndarray]:
    """Samples (n_e, T, S, 2) [m] of each request, ``forecasters[e]`` being env e's forecaster
    (all of one configuration). Memo hits are answered by each env's memo; the rest go to one
    ``predict_scenes`` call where the forecaster has it, else to one ``predict`` each."""
    out: list[np.ndarray | None] = [None] * len(requests)
    todo: list[int] = []
    keys: dict[int, tuple[Any, ...]] = {}
    for e, (fc, (hist, observed, _)) in enumerate(zip(forecasters, requests, strict=True)):
        if isinstance(fc, MemoForecaster):
            keys[e], out[e] = fc.recall(hist, num_samples, observed)
            if out[e] is not None:
                continue
        todo.append(e)
    batched = scenes_forecaster(forecasters[todo[0]]) if todo else None
    if batched is not None and len(todo) > 1:
        hist = np.concatenate([requests[e][0] for e in todo])
        observed = np.concatenate([requests[e][1] for e in todo])
        sizes = np.array([len(requests[e][0]) for e in todo])
        samples = batched.predict_scenes(
            hist, sizes, num_samples, [requests[e][2] for e in todo], observed=observed)
        first = np.concatenate([[0], np.cumsum(sizes)])
        fresh = {e: samples[first[j]:first[j + 1]] for j, e in enumerate(todo)}
    else:
        fresh = {}
        for e in todo:
            fc = forecasters[e]
            inner = fc.inner if isinstance(fc, MemoForecaster) else fc
            hist, observed, rng = requests[e]
            fresh[e] = inner.predict(hist, num_samples, rng, observed=observed)
    for e, samples in fresh.items():
        fc = forecasters[e]  # a memo keeps its own copy, not a view of the whole batch
        out[e] = fc.remember(keys[e], np.array(samples)) if isinstance(fc, MemoForecaster) else samples
    return [x for x in out if x is not None]
