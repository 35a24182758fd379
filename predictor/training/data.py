"""Training data: the augmentations of the 8+12 windows (:mod:`predictor.windows`).

Each takes absolute scene positions (N, 20, 2) [m] and a numpy Generator and returns a new
array; :func:`augment_scene` applies one chosen uniformly, as the authors' training does.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from predictor.history import OBS_LEN, truncate_histories
from predictor.windows import SceneSet


def aug_rotate(traj: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Rotate the whole scene about the origin by a uniform random angle (keeps all distances)."""
    a = rng.uniform(0.0, 2.0 * np.pi)
    c, s = np.cos(a), np.sin(a)
    rot = np.array([[c, -s], [s, c]])
    return traj @ rot.T


def aug_reverse(traj: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Play the scene backwards in time (keeps the set of positions and the speeds)."""
    del rng
    return traj[:, ::-1].copy()


def aug_flip(traj: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Mirror the scene by swapping x and y (a reflection: keeps distances and speeds)."""
    del rng
    return traj[..., ::-1].copy()


def aug_jitter(traj: np.ndarray, rng: np.random.Generator, scale: float = 0.01) -> np.ndarray:
    """Add uniform noise in [-scale, scale] [m] to every coordinate."""
    return traj + rng.uniform(-scale, scale, size=traj.shape)


def aug_speed(
    traj: np.ndarray, rng: np.random.Generator, low: float = 0.8, high: float = 1.2
) -> np.ndarray:
    """Scale every agent's displacements by one factor in [low, high] (paths keep their shape)."""
    f = rng.uniform(low, high)
    return traj[:, :1] + f * (traj - traj[:, :1])


def aug_combine(traj: np.ndarray, others: Sequence[np.ndarray]) -> np.ndarray:
    """Put the agents of other scenes into this one (every trajectory is kept unchanged)."""
    return np.concatenate([traj, *others], axis=0)


def aug_truncate(
    traj: np.ndarray, rng: np.random.Generator, prob: float, *, obs_len: int = OBS_LEN
) -> np.ndarray:
    """Shorten observed histories as the environment sees them: each agent, with probability
    ``prob``, keeps only its last ``n`` observed frames, ``n`` uniform in 1..obs_len-1, the
    earlier ones replaced by the padding rule (:func:`predictor.history.truncate_histories`).
    The future frames are unchanged."""
    if not 0.0 <= prob <= 1.0:
        raise ValueError(f"truncation probability must be in [0, 1], got {prob}")
    n = traj.shape[0]
    cut = rng.random(n) < prob
    observed = np.where(cut, rng.integers(1, obs_len, size=n), obs_len)
    if not cut.any():
        return traj
    out = traj.copy()
    out[:, :obs_len] = truncate_histories(traj[:, :obs_len], observed)
    return out


AUGMENTATIONS = ("none", "jitter", "flip", "reverse", "combine", "rotate", "speed")


def augment_scene(
    traj: np.ndarray,
    rng: np.random.Generator,
    scenes: SceneSet | None = None,
    *,
    max_combined: int = 3,
    max_agents: int = 64,
) -> np.ndarray:
    """Apply one augmentation chosen uniformly from :data:`AUGMENTATIONS` (as the authors do).

    ``combine`` draws 1..``max_combined`` random scenes of ``scenes`` and appends their agents,
    stopping at ``max_agents`` agents.
    """
    choice = AUGMENTATIONS[int(rng.integers(len(AUGMENTATIONS)))]
    if choice == "none":
        return traj
    if choice == "jitter":
        return aug_jitter(traj, rng)
    if choice == "flip":
        return aug_flip(traj, rng)
    if choice == "reverse":
        return aug_reverse(traj, rng)
    if choice == "rotate":
        return aug_rotate(traj, rng)
    if choice == "speed":
        return aug_speed(traj, rng)
    if scenes is None or len(scenes) == 0:
        return traj
    others: list[np.ndarray] = []
    total = len(traj)
    for _ in range(int(rng.integers(1, max_combined + 1))):
        other = scenes.scene(int(rng.integers(len(scenes))))
        if total + len(other) > max_agents:
            break
        others.append(other)
        total += len(other)
    return aug_combine(traj, others)
