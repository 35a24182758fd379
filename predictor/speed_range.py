"""The speed range a forecaster is trusted in (stage 5 of the shipped weights).

A model extrapolates badly beyond the speeds of the crowds it was trained and calibrated on: the
ETH test scene's newcomers walk 2.3 m/s on average, faster than 99 % of the people in the ETH
split's validation scenes. :class:`predictor.inference.Forecaster` forecasts an agent faster than
its ``speed_ref`` on the history slowed down to that speed and scales the forecast displacements
back (``speed_ref`` in its docstring). The reference is a fixed statistic of the split's online
**val** points, the :data:`SPEED_REF_QUANTILE` quantile of the last observed speed of everyone
seen for at least two frames (whose speed is known), so nothing is tuned on the test scene.

Stage 6 adds the crowd's speed for people seen once (``crowd_speed_ref`` of the forecaster):
their forecast is scaled up when the others in the scene walk faster than the
:data:`CROWD_SPEED_QUANTILE` quantile (the median) of the same val speeds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from predictor.model import DT
from predictor.online import OnlinePoints, load_points

SPEED_REF_QUANTILE = 0.99  #: the share of the val points' speeds the model is trusted with
CROWD_SPEED_QUANTILE = 0.5  #: the val speed a one-frame agent's forecast is taken to have


def last_speeds(points: OnlinePoints) -> np.ndarray:
    """Last observed speed [m/s] of every point seen for at least two frames."""
    moving = points.observed >= 2
    step = points.histories[moving, -1] - points.histories[moving, -2]  # [m] per DT
    return np.sqrt((step.astype(np.float64) ** 2).sum(-1)) / DT


def speed_reference(points: OnlinePoints, quantile: float = SPEED_REF_QUANTILE) -> float:
    """The ``quantile`` of :func:`last_speeds` [m/s]; ``ValueError`` without such points."""
    if not 0.0 < quantile <= 1.0:
        raise ValueError(f"quantile must be in (0, 1], got {quantile}")
    v = last_speeds(points)
    if not len(v):
        raise ValueError("no point observed for at least two frames: no speed to take a quantile of")
    return float(np.quantile(v, quantile))


def calibrate_speed_ref_file(path: Path, split: str) -> float:
    """Set ``speed_ref`` of the weights file ``path`` (trained with ``split`` held out) to the
    reference of ``split``'s online val points; stored in its meta with the quantile and the
    point count (rewritten atomically; the model's weights are unchanged)."""
    return _calibrate_reference_file(path, split, "speed_ref", SPEED_REF_QUANTILE)


def calibrate_crowd_speed_file(path: Path, split: str) -> float:
    """Set ``crowd_speed_ref`` of the weights file ``path`` to the :data:`CROWD_SPEED_QUANTILE`
    quantile of ``split``'s online val speeds (stored as :func:`calibrate_speed_ref_file` does)."""
    return _calibrate_reference_file(path, split, "crowd_speed_ref", CROWD_SPEED_QUANTILE)


def _calibrate_reference_file(path: Path, split: str, key: str, quantile: float) -> float:
    """Store the ``quantile`` of ``split``'s online val speeds as ``key`` in ``path``'s meta."""
    from predictor.checkpoint import update_meta

    points = load_points(split, "val")
    ref = speed_reference(points, quantile)
    update_meta(path, {key: ref, f"{key}_calibration": {
        "quantile": quantile, "part": "val", "points": int((points.observed >= 2).sum())}})
    print(f"{key}: {ref:.3f} m/s (the {quantile:g} quantile of {split}'s online val speeds) -> {path}")
    return ref
