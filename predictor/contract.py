"""The forecaster contract: what any forecaster (built in or a plug-in) takes and returns.

Stated once, here:

- **Frame and units.** Positions are absolute world coordinates of the recording [m] (the frame of
  the ETH/UCY annotations), never robot-relative. Frames are :data:`~predictor.history.DT`
  (0.4 s) apart.
- **Input.** ``histories`` (N, 8, 2) [m], oldest first, the last row each agent's current
  position. An agent observed for fewer than 8 frames is padded at the front by the one padding
  rule of :mod:`predictor.history` (continued backwards at its first observed velocity; a
  single frame stands still), exactly as the env pads it. ``observed`` (N,) int counts the frames
  actually observed (1..8), or is ``None`` when every history is complete.
- **Output.** ``(N, 12, S, 2)`` [m], floating point and finite: S sample positions of each agent
  at 0.4 s, 0.8 s, ..., 4.8 s ahead, in the same frame. N = 0 gives an empty (0, 12, S, 2) array.
- **Randomness.** Every draw comes from ``rng`` (a :class:`numpy.random.Generator`): the same
  generator state gives the same samples.
- **Size.** ``num_samples`` is 1..:data:`MAX_SAMPLES`.
- **Construction.** A plug-in is built by a factory called as ``factory(split=<name>, **options)``
  (see :mod:`predictor.plugins`): ``split`` is the scene or split the forecaster serves (its
  held-out split, for leave-one-out weights), ``options`` the extra keys of the caller's config.

:func:`check_forecast` checks a forecaster's output against this contract at the boundary;
its ``ValueError`` names the forecaster and what was wrong. Nothing is clipped or repaired.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from predictor.history import PRED_LEN

#: the most samples per agent and step a caller may ask for (20 is the benchmark's default;
#: beyond this an env's forecasts alone take gigabytes)
MAX_SAMPLES = 1000


@runtime_checkable
class ForecasterProtocol(Protocol):
    """Anything with this ``predict`` is a forecaster (see the module docstring for the contract)."""

    def predict(
        self, histories: np.ndarray, num_samples: int, rng: np.random.Generator,
        observed: np.ndarray | None = None,
    ) -> np.ndarray:
        """Histories (N, 8, 2) [m] and observed-frame counts (N,) or None -> samples
        (N, 12, num_samples, 2) [m]."""
        ...


def check_num_samples(num_samples: object, key: str = "num_samples") -> int:
    """``num_samples`` as an int in 1..:data:`MAX_SAMPLES`; ``ValueError`` naming ``key`` otherwise."""
    if isinstance(num_samples, bool) or not isinstance(num_samples, (int, np.integer)):
        raise ValueError(f"{key}: expected an integer, got {num_samples!r}")
    if not 1 <= num_samples <= MAX_SAMPLES:
        raise ValueError(f"{key}: must be in 1..{MAX_SAMPLES} (the documented cap), got {num_samples}")
    return int(num_samples)


def check_forecast(
    samples: object, n: int, num_samples: int, name: str, *, horizon: int = PRED_LEN
) -> np.ndarray:
    """``samples`` as an array after checking it is what forecaster ``name`` owed for ``n`` agents:
    shape (n, horizon, num_samples, 2), a floating dtype, every value finite.

    Raises ``ValueError`` naming ``name`` and what was wrong; never alters the values.
    """
    out = np.asarray(samples)
    want = (n, horizon, num_samples, 2)
    if out.shape != want:
        raise ValueError(f"forecaster {name!r} returned shape {out.shape}; expected {want} "
                         f"(agents, {horizon} steps, samples, xy)")
    if not np.issubdtype(out.dtype, np.floating):
        raise ValueError(f"forecaster {name!r} returned dtype {out.dtype}; expected floating point")
    if out.size and not np.isfinite(out).all():
        bad = "NaN" if np.isnan(out).any() else "inf"
        raise ValueError(f"forecaster {name!r} returned {bad} in {int((~np.isfinite(out)).sum())} values")
    return out


def check_within(relative: np.ndarray, limit: float, name: str, *, what: str = "the robot") -> None:
    """``ValueError`` naming forecaster ``name`` if any coordinate of ``relative`` [m] (positions
    relative to ``what``) lies beyond +-``limit`` [m], where a caller would otherwise clip it."""
    if relative.size:
        worst = float(np.abs(relative).max())
        if worst > limit:
            raise ValueError(f"forecaster {name!r} returned a position {worst:.1f} m from {what}, "
                             f"beyond the +-{limit:g} m the observation holds")

