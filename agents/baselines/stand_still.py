"""Stand-still baseline: the inert robot, the zero action every step."""

from __future__ import annotations

from typing import Any

import numpy as np


class StandStillPolicy:
    """The inert robot: the zero action every step (what the crowd does to a robot that waits)."""

    def predict(
        self, obs: dict[str, np.ndarray], state: Any = None, episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        robot = np.asarray(obs["robot"])
        return np.zeros(robot.shape[:-1] + (2,), dtype=np.float32), None
