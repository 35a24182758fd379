"""The env's uses of the scene map: free-space checks for starts and goals, reachability on the
occupancy grid, and the observation's range readings (``map`` config block)."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy import ndimage

from crowdenv.envs.config import ScenarioConfig
from crowdenv.maps import OccupancyGrid, SceneMap, load_map


class MapChecks:
    """Queries of ``cfg.scene``'s map for a robot of ``cfg.robot.radius`` inside ``extent``."""

    def __init__(self, cfg: ScenarioConfig, extent: tuple[float, float, float, float]) -> None:
        self.map: SceneMap = load_map(cfg.scene)
        self.extent = extent
        self.clearance = cfg.robot.radius + cfg.map.obstacle_clearance  # [m] centre to obstacle
        self.grid, self.components = _free_components(
            cfg.scene, cfg.map.grid_resolution, cfg.robot.radius, extent)
        self.beams = cfg.map.lidar_beams
        self.lidar_range = cfg.map.lidar_range
        self._beam_angles = 2.0 * math.pi * np.arange(self.beams) / self.beams

    @staticmethod
    def scene_map(cfg: ScenarioConfig) -> SceneMap:
        """The map of ``cfg.scene``."""
        return load_map(cfg.scene)

    def clear(self, point: np.ndarray) -> bool:
        """``point`` [m] is outside every obstacle with at least :attr:`clearance` to spare."""
        p = np.asarray(point, dtype=np.float64).reshape(1, 2)
        return bool(not self.map.contains(p)[0] and self.map.distance(p)[0] >= self.clearance)

    def reachable(self, start: np.ndarray, goal: np.ndarray) -> bool:
        """A path of free cells (at the robot's radius) joins ``start`` and ``goal`` [m]."""
        (r0, c0), (r1, c1) = self.grid.cell_of(np.stack([start, goal]))
        label = self.components[r0, c0]
        return bool(label != 0 and label == self.components[r1, c1])

    def why_not(self, point: np.ndarray) -> str | None:
        """Why an explicit start or goal cannot be used (None when it can)."""
        p = np.asarray(point, dtype=np.float64).reshape(1, 2)
        if self.map.contains(p)[0]:
            return "it lies inside an obstacle of the scene map"
        return None

    def ranges(self, origin: np.ndarray, heading: float) -> np.ndarray:
        """(beams,) float32 [m] to the nearest obstacle along each beam (robot frame: beam i at
        ``2 pi i / beams`` from the heading), capped at ``lidar_range``."""
        return self.map.ranges(origin, heading + self._beam_angles, self.lidar_range).astype(np.float32)


@lru_cache(maxsize=32)
def _free_components(
    scene: str, resolution: float, radius: float, extent: tuple[float, float, float, float]
) -> tuple[OccupancyGrid, np.ndarray]:
    """The occupancy grid of ``scene`` inflated by ``radius`` [m] and its free cells' connected
    components (4-neighbours; label 0 = occupied): a goal in the start's component is reachable."""
    grid = load_map(scene).occupancy(resolution, inflate=radius, extent=extent)
    components, _ = ndimage.label(~grid.occupied)
    return grid, components
