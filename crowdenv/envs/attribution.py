"""Who caused a robot-pedestrian contact (the rule, applied in this order; docs/settings.md).

1. ``just_appeared``: the pedestrian's track began at most :data:`JUST_APPEARED_TIME` before the
   contact (people who step into the annotated area next to the robot);
2. ``robot``: the robot moved towards the pedestrian at contact, i.e. the component of its
   velocity along the line from its centre to the pedestrian's exceeds :data:`FAULT_SPEED`;
3. ``pedestrian``: otherwise (the pedestrian walked into a robot that stood or moved away).

A wall contact is the robot's fault.
"""

from __future__ import annotations

import math

from crowdenv.data.trajectories import ANNOTATION_DT
from crowdenv.sim.replay import PedestrianReplay
from crowdenv.sim.world import ContactState

JUST_APPEARED_TIME = 1.0  # [s] since the pedestrian's track began
FAULT_SPEED = 0.05  # [m/s] robot velocity towards the pedestrian that makes it the robot's fault
CLASSES = ("robot", "pedestrian", "just_appeared")


def track_age(replay: PedestrianReplay, column: int, time: float) -> float:
    """[s] since the track of ``column`` began, at ``time`` [s]."""
    return time - float(replay.first_steps[column]) * ANNOTATION_DT


def contact_order(contact: ContactState) -> tuple[float, int]:
    """Sort key of the contacts of one step: the earliest first [s], then the lowest replay column.
    pymunk reports contacts that begin in the same substep in the order of its spatial index,
    which depends on the env's history of reused bodies; sorting makes the episode's collision
    kind the same whatever ran before it in the process (a fresh env or a long-lived one)."""
    return (contact.time, contact.column)


def classify(replay: PedestrianReplay, contact: ContactState) -> str:
    """``"just_appeared"``, ``"robot"`` or ``"pedestrian"`` (the rule of this module)."""
    if track_age(replay, contact.column, contact.time) <= JUST_APPEARED_TIME + 1e-9:
        return "just_appeared"
    dx = contact.pedestrian_position[0] - contact.robot_position[0]
    dy = contact.pedestrian_position[1] - contact.robot_position[1]
    d = math.hypot(dx, dy)
    if d == 0.0:
        return "robot"
    towards = (contact.robot_velocity[0] * dx + contact.robot_velocity[1] * dy) / d
    return "robot" if towards > FAULT_SPEED else "pedestrian"


def episode_flags(kind: str | None) -> dict[str, float]:
    """The three 0/1 columns of ``episode_metrics`` for an episode ending with ``kind``."""
    return {
        "collision_robot_fault": float(kind == "robot"),
        "collision_pedestrian_fault": float(kind == "pedestrian"),
        "collision_just_appeared": float(kind == "just_appeared"),
    }
