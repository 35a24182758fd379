"""Social-navigation metrics of one episode (definitions and sources: docs/metrics.md).

* ``spl``: success weighted by path length, S * l / max(p, l) (Anderson et al. 2018), with l the
  straight start-goal distance [m] and p the robot's path length [m];
* ``min_ttc`` [s]: the smallest constant-velocity time-to-collision between the robot's and any
  pedestrian's body over the episode (inf if never on a collision course);
* ``path_irregularity`` [rad/m]: total turning of the robot's direction of motion per metre of
  path (Guzzi et al. 2013);
* ``jerk`` [m/s^3]: mean norm of the third finite difference of the robot's positions;
* ``space_compliance``: share of control steps with a pedestrian surface within
  :data:`SPACE_COMPLIANCE_DISTANCE` of the robot's surface.
"""

from __future__ import annotations

import math

import numpy as np

from crowdenv.sim.avoidance import min_time_to_collision

SPACE_COMPLIANCE_DISTANCE = 0.5  # [m] between surfaces
MOVING = 1e-3  # [m] a step shorter than this has no direction of motion


class SocialStats:
    """Per-step accumulation of the time-to-collision and the space-compliance count."""

    def __init__(self) -> None:
        self.min_ttc = math.inf  # [s]
        self.steps = 0
        self.close_steps = 0

    def record(
        self,
        robot_position: np.ndarray,
        robot_velocity: np.ndarray,
        pedestrian_positions: np.ndarray,
        pedestrian_velocities: np.ndarray,
        contact_distance: float,
        nearest: float,
    ) -> None:
        """One control step: bodies at these positions [m] and velocities [m/s], touching at
        centre distance ``contact_distance`` [m]; nearest surface ``nearest`` [m]."""
        self.steps += 1
        if nearest < SPACE_COMPLIANCE_DISTANCE:
            self.close_steps += 1
        if len(pedestrian_positions):
            ttc = min_time_to_collision(
                robot_position, robot_velocity, pedestrian_positions, pedestrian_velocities,
                contact_distance,
            )
            self.min_ttc = min(self.min_ttc, float(ttc))

    def summary(
        self, path: np.ndarray, start: np.ndarray, goal: np.ndarray, success: bool, dt: float
    ) -> dict[str, float]:
        """The social metrics of the episode from the robot's ``path`` (T, 2) [m], one position
        per control step of ``dt`` [s] from the start."""
        steps = np.diff(path, axis=0)
        lengths = np.sqrt((steps * steps).sum(axis=1))
        travelled = float(lengths.sum())
        shortest = float(np.linalg.norm(goal - start))
        spl = shortest / max(travelled, shortest) if success and shortest > 0 else 0.0
        moving = steps[lengths > MOVING]
        if len(moving) >= 2 and travelled > 0:
            heading = np.arctan2(moving[:, 1], moving[:, 0])
            turn = np.abs((np.diff(heading) + math.pi) % (2 * math.pi) - math.pi)
            irregularity = float(turn.sum()) / travelled
        else:
            irregularity = 0.0
        if len(path) >= 4:
            jerk_vectors = np.diff(path, n=3, axis=0) / dt**3
            jerk = float(np.sqrt((jerk_vectors * jerk_vectors).sum(axis=1)).mean())
        else:
            jerk = 0.0
        return {
            "spl": spl,
            "min_ttc": self.min_ttc,
            "path_irregularity": irregularity,
            "jerk": jerk,
            "space_compliance": self.close_steps / self.steps if self.steps else 0.0,
        }
