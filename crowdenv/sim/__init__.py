"""The pymunk crowd simulator (no Gymnasium, rendering, rerun or torch imports)."""

from crowdenv.sim.replay import PedestrianReplay
from crowdenv.sim.world import CrowdWorld

__all__ = ["CrowdWorld", "PedestrianReplay"]
