"""Per-episode bookkeeping: the navigation metrics reported in ``info["episode_metrics"]``."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass
class EpisodeStats:
    """Accumulates one episode. Distances are between body surfaces [m]."""

    intrusion_distance: float  # [m]
    steps: int = 0
    path_length: float = 0.0  # [m]
    min_distance: float = math.inf  # [m]
    _distance_sum: float = 0.0
    _distance_count: int = 0
    _intrusions: int = 0
    extra: dict[str, float] = field(default_factory=dict)

    def record(self, travelled: float, nearest: float) -> None:
        """One control step: the robot moved ``travelled`` [m]; nearest pedestrian at ``nearest`` [m]."""
        self.steps += 1
        self.path_length += travelled
        if math.isfinite(nearest):
            self.min_distance = min(self.min_distance, nearest)
            self._distance_sum += nearest
            self._distance_count += 1
            if nearest < self.intrusion_distance:
                self._intrusions += 1

    def summary(
        self, *, success: bool, collision: bool, timeout: bool, out_of_bounds: bool, elapsed: float
    ) -> dict[str, float]:
        """The final-step metrics. ``time_to_goal`` [s] is inf unless the robot succeeded;
        ``min_distance`` and ``mean_distance`` are inf if no pedestrian was ever present (inf, not
        NaN, so that infos compare equal; averages must skip non-finite values)."""
        never = math.inf
        out = {
            "success": float(success),
            "collision": float(collision),
            "timeout": float(timeout),
            "out_of_bounds": float(out_of_bounds),
            "time_to_goal": elapsed if success else never,
            "episode_time": elapsed,
            "path_length": self.path_length,
            "min_distance": self.min_distance if math.isfinite(self.min_distance) else never,
            "mean_distance": (
                self._distance_sum / self._distance_count if self._distance_count else never
            ),
            "intrusion_ratio": self._intrusions / self.steps if self.steps else 0.0,
            "steps": float(self.steps),
        }
        out.update(self.extra)
        return out
