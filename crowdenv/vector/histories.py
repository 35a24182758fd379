"""The forecaster's inputs of many envs' scenes, gathered together.

What :meth:`crowdenv.envs.crowd_nav.CrowdNavEnv._forecaster_inputs` gives one env
(``track.history(columns, k, OBS_LEN, pad="extrapolate")`` and the observed-frame counts), for
the scenes of several envs with one gather per track they share (replayed pedestrians: every env
of a recording reads the same replay): the same values, bit for bit (the same positions, the
same padding rule per agent)."""

from __future__ import annotations

import numpy as np

from crowdenv.sim.replay import PedestrianReplay
from predictor.history import OBS_LEN, extrapolate_back


def forecaster_inputs_together(
    tracks: list[PedestrianReplay], columns: list[np.ndarray], steps: list[int],
) -> list[tuple[np.ndarray, np.ndarray]]:
    """(histories (n, OBS_LEN, 2) [m], observed frames (n,)) of scene ``e``: ``columns[e]`` of
    ``tracks[e]`` at annotation step ``steps[e]``."""
    out: list[tuple[np.ndarray, np.ndarray] | None] = [None] * len(tracks)
    groups: dict[int, list[int]] = {}
    for e, track in enumerate(tracks):
        groups.setdefault(id(track), []).append(e)
    lags = np.arange(1 - OBS_LEN, 1)  # frames k - 7 .. k
    for members in groups.values():
        track = tracks[members[0]]
        cols = np.concatenate([columns[e] for e in members])
        k = np.concatenate([np.full(len(columns[e]), steps[e]) for e in members])
        frames = k[:, None] + lags[None, :]  # (M, OBS_LEN)
        inside = (frames >= 0) & (frames < track.num_steps)
        clipped = np.clip(frames, 0, track.num_steps - 1)
        pos = track.positions[clipped, cols[:, None]]  # (M, OBS_LEN, 2)
        valid = track.present[clipped, cols[:, None]] & inside
        if not valid.all():  # a track has no gaps: pad each prefix by the forecaster's rule
            fill = extrapolate_back(pos, np.argmax(valid, axis=1))
            pos = np.where(valid[..., None], pos, fill)
        observed = valid.sum(axis=1)
        first = 0
        for e in members:
            n = len(columns[e])
            out[e] = (pos[first:first + n], observed[first:first + n])
            first += n
    return [x for x in out if x is not None]
