"""Training starts drawn more often from the episodes a planner fails: a curriculum on the
training windows.

The env's training windows are easier than its evaluation windows (ETH: the MPC succeeds in 0.90
of the first and 0.68 of the second), so a policy trained there meets the collisions it should
learn from rarely. :class:`HardStarts` makes a share of the training resets start one of a list
of episodes, given by their reset seeds on the training windows; ``python agents/hard_seeds.py``
lists the seeds where a policy collided.

The list holds training-window seeds only (``reset(seed=s, options={"window": "train"})``), so the
evaluation windows stay unseen.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np


class HardStarts(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """With probability ``share``, an unseeded ``reset`` restarts episode ``reset(seed=s)`` for an
    ``s`` drawn from ``seeds``; otherwise the env draws its start as usual. The draws come from a
    generator seeded by the first seeded reset (same seed, same sequence of starts)."""

    def __init__(self, env: gym.Env, seeds: Sequence[int], share: float) -> None:
        if not seeds:
            raise ValueError("hard starts: the list of seeds is empty")
        if not 0.0 <= share <= 1.0:
            raise ValueError(f"hard starts: share must be in [0, 1], got {share}")
        gym.utils.RecordConstructorArgs.__init__(self, seeds=list(seeds), share=share)
        gym.Wrapper.__init__(self, env)
        self._seeds = np.asarray(seeds, dtype=np.int64)
        self._share = float(share)
        self._rng = np.random.default_rng(0)
        self.last_hard: int | None = None  #: the seed of the last hard start (None: a usual one)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        self.last_hard = None
        if seed is not None:
            self._rng = np.random.default_rng([int(seed), 0x4A5D])  # derived from the reset seed
        elif self._rng.random() < self._share:
            seed = self.last_hard = int(self._rng.choice(self._seeds))
        return self.env.reset(seed=seed, options=options)


def load_hard_seeds(path: str | Path) -> list[int]:
    """The seeds of a JSON file written by ``agents/hard_seeds.py`` (``{"seeds": [...], ...}``)."""
    data = json.loads(Path(path).read_text())
    seeds = data.get("seeds") if isinstance(data, dict) else None
    if not isinstance(seeds, list) or not all(isinstance(s, int) and s >= 0 for s in seeds):
        raise ValueError(f"{path}: expected {{\"seeds\": [non-negative ints, ...]}}")
    return seeds
