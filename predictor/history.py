"""The one padding rule for observed histories shorter than the forecaster's 8 frames.

A pedestrian seen for ``n < 8`` annotation frames is *continued backwards at its first observed
velocity*: the missing earlier positions are ``p_0 - j * (p_1 - p_0)`` for ``j = 1, 2, ...``
frames before the first observation ``p_0`` (``p_1`` the second). A pedestrian seen for one frame
stands still (every padded position is ``p_0``). The environment pads the forecaster's input this
way (``crowdenv.sim.replay.PedestrianReplay.history(..., pad="extrapolate")`` calls
:func:`extrapolate_back`), and so do the online evaluation and the training augmentation
(:func:`truncate_histories`), so all three see the same inputs.

numpy only (the simulator imports this module; no torch). The one step ``DT`` of the
predictor package is defined here.
"""

from __future__ import annotations

import numpy as np

from crowdenv.data.trajectories import ANNOTATION_DT

DT = ANNOTATION_DT  #: [s] between two frames the forecaster takes or predicts (the annotation step)
OBS_LEN = 8  #: observed frames the forecaster takes (0.4 s apart)
PRED_LEN = 12  #: predicted frames


def extrapolate_back(positions: np.ndarray, first: np.ndarray) -> np.ndarray:
    """Histories (n, L, 2) [m] with entries before ``first`` (n,) replaced by the backward
    continuation of each track's first observed velocity.

    ``positions[i, first[i]:]`` are the observed positions of track ``i`` (the others may hold
    anything, NaN included); ``first[i]`` in ``0 .. L-1``. Returns a new float array; entries at
    and after ``first`` are copied unchanged.
    """
    pos = np.asarray(positions, dtype=np.float64)
    first = np.asarray(first, dtype=np.int64)
    if pos.ndim != 3 or pos.shape[-1] != 2:
        raise ValueError(f"positions must have shape (n, L, 2), got {pos.shape}")
    n, length = pos.shape[:2]
    if first.shape != (n,):
        raise ValueError(f"first must have shape ({n},), got {first.shape}")
    if n == 0:
        return pos.copy()
    if first.min() < 0 or first.max() >= length:
        raise ValueError(f"first must lie in 0..{length - 1}, got {first.min()}..{first.max()}")
    rows = np.arange(n)
    start = pos[rows, first]  # (n, 2)
    second = np.minimum(first + 1, length - 1)
    step = np.where((first + 1 < length)[:, None], pos[rows, second] - start, 0.0)
    back = (first[:, None] - np.arange(length)[None, :])[..., None]  # frames before the start
    fill = start[:, None, :] - back * step[:, None, :]
    return np.where(back > 0, fill, pos)


def pad_history(track: np.ndarray, length: int = OBS_LEN) -> np.ndarray:
    """One observed track (n_observed, 2) [m], oldest first, ``1 <= n_observed <= length``,
    padded at the front to (length, 2) by :func:`extrapolate_back`."""
    t = np.asarray(track, dtype=np.float64)
    if t.ndim != 2 or t.shape[1] != 2 or not 1 <= t.shape[0] <= length:
        raise ValueError(f"track must have shape (n, 2) with 1 <= n <= {length}, got {t.shape}")
    out = np.zeros((1, length, 2))
    out[0, length - t.shape[0] :] = t
    return extrapolate_back(out, np.array([length - t.shape[0]]))[0]


def truncate_histories(
    histories: np.ndarray, observed: np.ndarray
) -> np.ndarray:
    """Pretend agent ``i`` of ``histories`` (n, L, 2) [m] was observed for only its last
    ``observed[i]`` (1..L) frames: the earlier ones are replaced by the padding rule."""
    h = np.asarray(histories, dtype=np.float64)
    obs = np.asarray(observed, dtype=np.int64)
    if h.ndim != 3 or obs.shape != (h.shape[0],):
        raise ValueError(f"histories (n, L, 2) and observed (n,) needed, got {h.shape}, {obs.shape}")
    if len(obs) and (obs.min() < 1 or obs.max() > h.shape[1]):
        raise ValueError(f"observed must lie in 1..{h.shape[1]}, got {obs.min()}..{obs.max()}")
    return extrapolate_back(h, h.shape[1] - obs)
